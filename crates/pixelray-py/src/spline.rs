use crate::convert::{knot_array, knots_from};
use crate::error::{value_error, IntoPy};
use numpy::{PyArray2, PyReadonlyArray2};
use pixelray_core::spline::{check_epsilon, Simplifier};
use pyo3::prelude::*;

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
    knot_array(py, out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simplify, m)?)
}
