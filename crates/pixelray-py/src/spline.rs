use crate::error::{value_error, IntoPy};
use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pixelray_core::spline::{check_epsilon, Knot, Simplifier};
use pyo3::prelude::*;

pub fn knots_from(a: &PyReadonlyArray2<'_, f32>) -> PyResult<Vec<Knot>> {
    if a.shape()[1] != 2 {
        return Err(value_error("knots must be an array of shape (K, 2) holding (t, s)"));
    }
    Ok(a.as_array().rows().into_iter().map(|r| Knot { t: r[0], s: r[1] }).collect())
}

/// Simplify one spline `(K, 2)` with a named method and threshold.
#[pyfunction]
#[pyo3(signature = (knots, *, method, epsilon))]
fn simplify<'py>(py: Python<'py>, knots: PyReadonlyArray2<'_, f32>, method: &str, epsilon: f64) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let k = knots_from(&knots)?;
    if k.windows(2).any(|w| w[0].t.is_nan() || w[1].t.is_nan() || w[0].t >= w[1].t) {
        return Err(value_error("knot depths t must be strictly increasing"));
    }
    let m = Simplifier::parse(method).py_err()?;
    let eps = check_epsilon(epsilon).py_err()?;
    let mut out = Vec::new();
    m.apply(&k, eps, &mut out);
    let n = out.len();
    let flat: Vec<f32> = out.iter().flat_map(|k| [k.t, k.s]).collect();
    flat.into_pyarray(py).reshape([n, 2])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simplify, m)?)
}
