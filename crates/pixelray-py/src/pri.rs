use crate::error::IntoPy;
use crate::volume::PyVolume;
use numpy::{IntoPyArray, PyArrayMethods};
use pixelray_core::pri::{cast_pixel, cast_view as core_cast_view, CastParams, Sampling};
use pixelray_core::spline::Simplifier;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use pixelray_core::spline::Knot;

const _: () = assert!(std::mem::size_of::<Knot>() == 8 && std::mem::align_of::<Knot>() == 4);

/// `(t, s)` pairs as a flat f32 buffer, without copying (views hold millions of knots).
fn knots_flat(v: Vec<Knot>) -> Vec<f32> {
    let mut v = std::mem::ManuallyDrop::new(v);
    let (ptr, len, cap) = (v.as_mut_ptr(), v.len(), v.capacity());
    // SAFETY: `Knot` is `#[repr(C)] { t: f32, s: f32 }` (asserted above): its buffer has the
    // size and alignment of an f32 buffer twice as long, so ownership passes unchanged.
    unsafe { Vec::from_raw_parts(ptr as *mut f32, len * 2, cap * 2) }
}

/// Cast one view sample: MM-PRI `(N, N, 2)` (empty pixels have min > max), LS-PRI and
/// RLS-PRI counts `(N, N)` with tile-major knots `(K, 2)` of `(t, s)` (empty with `rls=False`).
#[pyfunction]
#[pyo3(signature = (volume, direction, up, *, image_px, sampling="uniform", step_vox=0.5, simplifier="lokovic_veach", epsilon=0.005, tile_px=64, skip_empty=true, exact_mm=false, rls=true, peaks=true, pin_extrema=true))]
#[allow(clippy::too_many_arguments)]
fn cast_view<'py>(
    py: Python<'py>,
    volume: &PyVolume,
    direction: [f64; 3],
    up: Option<[f64; 3]>,
    image_px: usize,
    sampling: &str,
    step_vox: f64,
    simplifier: &str,
    epsilon: f64,
    tile_px: usize,
    skip_empty: bool,
    exact_mm: bool,
    rls: bool,
    peaks: bool,
    pin_extrema: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let cam = volume.cam(direction, up, image_px)?;
    let mut params = CastParams::new(
        Sampling::parse(sampling, step_vox).py_err()?,
        Simplifier::parse(simplifier).py_err()?,
        epsilon,
        tile_px,
    )
    .py_err()?;
    params.skip_empty = skip_empty;
    params.exact_mm = exact_mm;
    params.rls = rls;
    params.peaks = peaks;
    params.pin_extrema = pin_extrema;
    let v = py.detach(|| core_cast_view(&volume.inner, &cam, &params)).py_err()?;
    let n = v.image_px;
    let d = PyDict::new(py);
    let mm: Vec<f32> = v.mm.values.iter().flat_map(|p| *p).collect();
    d.set_item("mm", mm.into_pyarray(py).reshape([n, n, 2])?)?;
    d.set_item("ls_counts", v.ls.counts.into_pyarray(py).reshape([n, n])?)?;
    let kl = v.ls.knots.len();
    d.set_item("ls_knots", knots_flat(v.ls.knots).into_pyarray(py).reshape([kl, 2])?)?;
    d.set_item("rls_counts", v.rls.counts.into_pyarray(py).reshape([n, n])?)?;
    let kr = v.rls.knots.len();
    d.set_item("rls_knots", knots_flat(v.rls.knots).into_pyarray(py).reshape([kr, 2])?)?;
    d.set_item("rls_run_start", v.rls.run_start.into_pyarray(py))?;
    d.set_item("raw_knots", v.raw_knots)?;
    d.set_item("rays_hit", v.rays_hit)?;
    d.set_item("up", cam.up)?;
    d.set_item("direction", cam.direction)?;
    Ok(d)
}

/// The original (unsimplified) knots of one pixel's ray, `(K, 2)` of `(t, s)`.
#[pyfunction]
#[pyo3(signature = (volume, direction, up, *, image_px, ix, iy, sampling="uniform", step_vox=0.5, skip_empty=true, peak_tol=None))]
#[allow(clippy::too_many_arguments)]
fn cast_ray<'py>(
    py: Python<'py>,
    volume: &PyVolume,
    direction: [f64; 3],
    up: Option<[f64; 3]>,
    image_px: usize,
    ix: usize,
    iy: usize,
    sampling: &str,
    step_vox: f64,
    skip_empty: bool,
    peak_tol: Option<f32>,
) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
    let cam = volume.cam(direction, up, image_px)?;
    if ix >= image_px || iy >= image_px {
        return Err(crate::error::value_error(format!(
            "pixel ({ix}, {iy}) is outside a {image_px}² image"
        )));
    }
    let s = Sampling::parse(sampling, step_vox).py_err()?;
    let mut out = Vec::new();
    cast_pixel(&volume.inner, &cam, s, skip_empty, peak_tol, ix, iy, &mut out);
    let n = out.len();
    knots_flat(out).into_pyarray(py).reshape([n, 2])
}

/// Pixel indices (row-major) in the tile-major order knot arrays are stored in.
#[pyfunction]
fn tile_order<'py>(py: Python<'py>, image_px: usize, tile_px: usize) -> PyResult<Bound<'py, numpy::PyArray1<u32>>> {
    if image_px == 0 || tile_px == 0 {
        return Err(crate::error::value_error("image and tile sizes must be positive"));
    }
    Ok(pixelray_core::pri::tile_order(image_px, tile_px).into_pyarray(py))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(tile_order, m)?)?;
    m.add_function(wrap_pyfunction!(cast_view, m)?)?;
    m.add_function(wrap_pyfunction!(cast_ray, m)?)?;
    Ok(())
}
