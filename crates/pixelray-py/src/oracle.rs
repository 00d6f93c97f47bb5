use crate::convert::options;
use crate::error::{value_error, IntoPy};
use numpy::{IntoPyArray, PyArray3, PyArrayMethods, PyReadonlyArray3, PyUntypedArrayMethods};
use pixelray_core::registry::{decimal, Value};
use pixelray_core::render::Settings;
use pixelray_oracle::{Camera, Depth, Mode, Oracle, TfKnot};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Brute-force ground truth (pixelray-oracle) over the original normalised volume
/// `(z, y, x)` along the view sample's rays, with the renderer's options and defaults (the
/// depth function and lmip's); returns premultiplied RGBA `(N, N, 4)` float64.
#[pyfunction]
#[pyo3(signature = (data, spacing, direction, up, *, image_px, mode, tf_points, density_scale, step_vox=0.05, tie="smaller", **opts))]
fn oracle_render<'py>(
    py: Python<'py>, data: PyReadonlyArray3<'_, f32>, spacing: [f64; 3], direction: [f64; 3], up: [f64; 3], image_px: usize, mode: &str,
    tf_points: Vec<(f64, f64, f64, f64, f64)>, density_scale: f64, step_vox: f64, tie: &str, opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let mut o = options(opts)?;
    o.push(("tie".into(), Value::Str(tie.into())));
    let s = Settings::from_options(mode, &o).py_err()?;
    let (kind, params) = s.depth.kind_params();
    let params: Vec<f64> = params.into_iter().map(decimal).collect();
    let depth = Depth::parse(kind, &params).map_err(value_error)?;
    let larger = tie == "larger";
    let m = Mode::parse(mode, larger, depth, decimal(s.lmip_threshold), decimal(s.lmip_prominence)).map_err(value_error)?;
    if tf_points.is_empty() || step_vox.is_nan() || step_vox <= 0.0 || image_px == 0 {
        return Err(value_error("oracle needs TF points, a positive step and image size"));
    }
    let tf: Vec<TfKnot> = tf_points.into_iter().map(|(s, r, g, b, a)| TfKnot { s, rgba: [r, g, b, a] }).collect();
    let sh = data.shape();
    let arr = data.as_array().as_standard_layout().into_owned();
    let camera = Camera { dims: [sh[2], sh[1], sh[0]], spacing, direction, up, image_px };
    let o = Oracle { data: arr.as_slice().expect("standard layout"), camera, tf: &tf, density: density_scale, step_vox };
    let img = crate::threads::detach(py, || o.render(m));
    img.into_flattened().into_pyarray(py).reshape([image_px, image_px, 4])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(oracle_render, m)?)
}
