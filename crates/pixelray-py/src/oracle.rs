use crate::error::value_error;
use numpy::{IntoPyArray, PyArray3, PyArrayMethods, PyReadonlyArray3, PyUntypedArrayMethods};
use pixelray_oracle::{Camera, Depth, Mode, Oracle, TfKnot};
use pyo3::prelude::*;

/// Brute-force ground truth (pixelray-oracle) over the original normalised volume
/// `(z, y, x)` along the view sample's rays; returns premultiplied RGBA `(N, N, 4)` float64.
#[pyfunction]
#[pyo3(signature = (data, spacing, direction, up, *, image_px, mode, tf_points, density_scale, step_vox=0.05, tie="smaller",
    depth_kind=None, depth_params=None, lmip_threshold=None, lmip_prominence=None))]
#[allow(clippy::too_many_arguments)]
fn oracle_render<'py>(
    py: Python<'py>,
    data: PyReadonlyArray3<'_, f32>,
    spacing: [f64; 3],
    direction: [f64; 3],
    up: [f64; 3],
    image_px: usize,
    mode: &str,
    tf_points: Vec<(f64, f64, f64, f64, f64)>,
    density_scale: f64,
    step_vox: f64,
    tie: &str,
    depth_kind: Option<String>,
    depth_params: Option<Vec<f64>>,
    lmip_threshold: Option<f64>,
    lmip_prominence: Option<f64>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    // Defaults are the renderer's (the registry's `defaults.render`).
    let core = pixelray_core::render::Settings::new(pixelray_core::render::Mode::Lmip);
    let (kind0, params0) = core.depth.kind_params();
    let depth_kind = depth_kind.as_deref().unwrap_or(kind0);
    let depth_params = depth_params.unwrap_or_else(|| params0.iter().map(|&v| v as f64).collect());
    let lmip_threshold = lmip_threshold.unwrap_or(core.lmip_threshold as f64);
    let lmip_prominence = lmip_prominence.unwrap_or(core.lmip_prominence as f64);
    let s = data.shape();
    let dims = [s[2], s[1], s[0]];
    let p = &depth_params;
    let depth = || -> PyResult<Depth> {
        Ok(match (depth_kind, p.len()) {
            ("ramp", 2) => Depth::Ramp { near: p[0], far: p[1] },
            ("exponential", 1) => Depth::Exponential { density: p[0] },
            ("spline", n) if n >= 2 && n % 2 == 0 => Depth::Spline(p.chunks(2).map(|c| (c[0], c[1])).collect()),
            _ => {
                return Err(value_error(format!(
                    "the oracle has no depth function '{depth_kind}' with {} numbers",
                    p.len()
                )))
            }
        })
    };
    let m = match (mode, tie) {
        ("mip", _) => Mode::Mip,
        ("mop", "smaller") => Mode::Mop { larger: false },
        ("mop", "larger") => Mode::Mop { larger: true },
        ("minip", _) => Mode::Minip,
        ("dsmip_simple", _) => Mode::DsmipSimple(depth()?),
        ("dsmip", _) => Mode::Dsmip(depth()?),
        ("lmip", _) => Mode::Lmip {
            threshold: lmip_threshold,
            prominence: lmip_prominence,
        },
        ("emission", _) => Mode::Emission,
        ("absorption", _) => Mode::Absorption,
        ("average", _) => Mode::Average,
        ("emission_absorption", _) => Mode::EmissionAbsorption,
        _ => return Err(value_error(format!("the oracle has no mode '{mode}' with tie rule '{tie}'"))),
    };
    if tf_points.is_empty() || step_vox.is_nan() || step_vox <= 0.0 || image_px == 0 {
        return Err(value_error("oracle needs TF points, a positive step and image size"));
    }
    let tf: Vec<TfKnot> = tf_points
        .into_iter()
        .map(|(s, r, g, b, a)| TfKnot { s, rgba: [r, g, b, a] })
        .collect();
    let arr = data.as_array().as_standard_layout().into_owned();
    let slice = arr.as_slice().unwrap();
    let o = Oracle {
        data: slice,
        camera: Camera {
            dims,
            spacing,
            direction,
            up,
            image_px,
        },
        tf: &tf,
        density: density_scale,
        step_vox,
    };
    let img = py.detach(|| o.render(m));
    let flat: Vec<f64> = img.into_iter().flatten().collect();
    flat.into_pyarray(py).reshape([image_px, image_px, 4])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(oracle_render, m)?)
}
