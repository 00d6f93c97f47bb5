use crate::error::IntoPy;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pixelray_core::sphere::{BaseSolid, ViewSphere};
use pyo3::prelude::*;

/// Directions `(n, 3)`, first-appearance levels `(n,)` and per-level (min, mean, max) edge
/// angles in degrees of a geodesic sphere.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn view_sphere<'py>(
    py: Python<'py>, base: &str, level: u32,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<u8>>, Vec<(f64, f64, f64)>)> {
    let s = ViewSphere::new(BaseSolid::parse(base).py_err()?, level).py_err()?;
    let n = s.vertices.len();
    let dirs: Vec<f64> = s.vertices.iter().flat_map(|v| v.iter().copied()).collect();
    let levels: Vec<u8> = (0..n).map(|i| s.level_of(i) as u8).collect();
    let spacing = (0..=level)
        .map(|l| s.spacing(l).map(|(a, b, c)| (a.to_degrees(), b.to_degrees(), c.to_degrees())))
        .collect::<Result<Vec<_>, _>>()
        .py_err()?;
    Ok((dirs.into_pyarray(py).reshape([n, 3])?, levels.into_pyarray(py), spacing))
}

/// The `k` view ids of `level` nearest to `direction` by angle, as (id, degrees).
#[pyfunction]
fn nearest_views(base: &str, level: u32, direction: [f64; 3], k: usize) -> PyResult<Vec<(usize, f64)>> {
    let s = ViewSphere::new(BaseSolid::parse(base).py_err()?, level).py_err()?;
    Ok(s.nearest(direction, k, level).py_err()?.into_iter().map(|(i, a)| (i, a.to_degrees())).collect())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(view_sphere, m)?)?;
    m.add_function(wrap_pyfunction!(nearest_views, m)?)?;
    Ok(())
}
