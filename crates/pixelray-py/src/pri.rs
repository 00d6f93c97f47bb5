use crate::error::IntoPy;
use crate::volume::PyVolume;
use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pixelray_core::geom::{ViewCamera, VolumeBox};
use pixelray_core::pri::{cast_pixel, cast_view as core_cast_view, CastParams, PartRef, Sampling};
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
    let params = cast_params(
        sampling,
        step_vox,
        simplifier,
        epsilon,
        tile_px,
        [skip_empty, exact_mm, rls, peaks, pin_extrema],
    )?;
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

/// The core's cast parameters from the bindings' keywords (`flags`: skip_empty, exact_mm, rls,
/// peaks, pin_extrema).
fn cast_params(sampling: &str, step_vox: f64, simplifier: &str, epsilon: f64, tile_px: usize, flags: [bool; 5]) -> PyResult<CastParams> {
    let mut p = CastParams::new(
        Sampling::parse(sampling, step_vox).py_err()?,
        Simplifier::parse(simplifier).py_err()?,
        epsilon,
        tile_px,
    )
    .py_err()?;
    [p.skip_empty, p.exact_mm, p.rls, p.peaks, p.pin_extrema] = flags;
    Ok(p)
}

/// The camera of a view of the whole volume (`dims` x, y, z points) a brick belongs to.
fn volume_cam(dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize) -> PyResult<ViewCamera> {
    ViewCamera::new(VolumeBox::new(dims, spacing).py_err()?, direction, up, image_px).py_err()
}

/// `(K, 2)` f32 `(t, s)` rows as knots, without copying.
fn as_knots<'a>(a: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [Knot]> {
    let flat = a
        .as_slice()
        .map_err(|_| crate::error::value_error("knots must be a C-contiguous (K, 2) float32 array"))?;
    if a.shape()[1] != 2 {
        return Err(crate::error::value_error("knots must have two columns (t, s)"));
    }
    // SAFETY: `Knot` is `#[repr(C)] { t: f32, s: f32 }` (asserted above), so 2K f32 are K knots.
    Ok(unsafe { std::slice::from_raw_parts(flat.as_ptr() as *const Knot, flat.len() / 2) })
}

/// `(K, 2)` f32 `(min, max)` rows, without copying.
fn as_pairs<'a>(a: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [[f32; 2]]> {
    let flat = a
        .as_slice()
        .map_err(|_| crate::error::value_error("ranges must be a C-contiguous (P, 2) float32 array"))?;
    if a.shape()[1] != 2 {
        return Err(crate::error::value_error("ranges must have two columns (min, max)"));
    }
    // SAFETY: `[f32; 2]` has the layout of two f32.
    Ok(unsafe { std::slice::from_raw_parts(flat.as_ptr() as *const [f32; 2], flat.len() / 2) })
}

/// Cast the parts of one view's rays inside a brick (`volume`, normalised, whose first grid
/// point is `origin` (x, y, z) in a volume of `dims` points): row-major `pixels`, `counts`,
/// tile-major `knots (K, 2)`, `mm (P, 2)` and `raw_knots`. `presimplify`: each part simplified
/// in the brick with its ends kept.
#[pyfunction]
#[pyo3(signature = (volume, origin, dims, direction, up, *, image_px, sampling="uniform", step_vox=0.5, simplifier="lokovic_veach", epsilon=0.005, tile_px=64, skip_empty=true, exact_mm=false, peaks=true, pin_extrema=true, presimplify=true))]
#[allow(clippy::too_many_arguments)]
fn cast_brick<'py>(
    py: Python<'py>,
    volume: &PyVolume,
    origin: [usize; 3],
    dims: [usize; 3],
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
    peaks: bool,
    pin_extrema: bool,
    presimplify: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let cam = volume_cam(dims, volume.inner.vbox.spacing, direction, up, image_px)?;
    let params = cast_params(
        sampling,
        step_vox,
        simplifier,
        epsilon,
        tile_px,
        [skip_empty, exact_mm, false, peaks, pin_extrema],
    )?;
    let v = py
        .detach(|| pixelray_core::pri::cast_brick(&volume.inner, origin, &cam, &params, presimplify))
        .py_err()?;
    let d = PyDict::new(py);
    let np = v.pixels.len();
    d.set_item("pixels", v.pixels.into_pyarray(py))?;
    d.set_item("counts", v.counts.into_pyarray(py))?;
    let k = v.knots.len();
    d.set_item("knots", knots_flat(v.knots).into_pyarray(py).reshape([k, 2])?)?;
    let mm: Vec<f32> = v.mm.iter().flat_map(|p| *p).collect();
    d.set_item("mm", mm.into_pyarray(py).reshape([np, 2])?)?;
    d.set_item("raw_knots", v.raw_knots)?;
    Ok(d)
}

/// One brick's part of a tile as Python hands it over: pixels, counts, knots, ranges.
type PartArrays<'py> = (
    PyReadonlyArray1<'py, u32>,
    PyReadonlyArray1<'py, u32>,
    PyReadonlyArray2<'py, f32>,
    PyReadonlyArray2<'py, f32>,
);

/// Merge tile `tile` of a view from its bricks' parts, a list of `(pixels, counts, knots, mm)`
/// (each a brick's pixels of this tile): `mm (h, w, 2)`, `ls_counts`/`rls_counts (h, w)`,
/// `ls_knots`/`rls_knots (K, 2)` in the tile's row-major pixel order, `rls_run_start`,
/// `rays_hit`. `presimplified`: the parts are joined as they are.
#[pyfunction]
#[pyo3(signature = (parts, *, image_px, tile, tile_px=64, simplifier="lokovic_veach", epsilon=0.005, pin_extrema=true, rls=true, presimplified=true))]
#[allow(clippy::too_many_arguments)]
fn merge_tile<'py>(
    py: Python<'py>,
    parts: Vec<PartArrays<'py>>,
    image_px: usize,
    tile: usize,
    tile_px: usize,
    simplifier: &str,
    epsilon: f64,
    pin_extrema: bool,
    rls: bool,
    presimplified: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let params = cast_params("uniform", 0.5, simplifier, epsilon, tile_px, [true, false, rls, false, pin_extrema])?;
    let mut refs = Vec::with_capacity(parts.len());
    for (px, c, k, m) in &parts {
        refs.push(PartRef {
            pixels: px.as_slice()?,
            counts: c.as_slice()?,
            knots: as_knots(k)?,
            mm: as_pairs(m)?,
        });
    }
    let t = py
        .detach(|| pixelray_core::pri::merge_tile(&refs, image_px, tile, &params, presimplified))
        .py_err()?;
    let nt = image_px.div_ceil(tile_px);
    let (ty, tx) = (tile / nt, tile % nt);
    let (h, w) = (
        ((ty + 1) * tile_px).min(image_px) - ty * tile_px,
        ((tx + 1) * tile_px).min(image_px) - tx * tile_px,
    );
    let d = PyDict::new(py);
    let mm: Vec<f32> = t.mm.iter().flat_map(|p| *p).collect();
    d.set_item("mm", mm.into_pyarray(py).reshape([h, w, 2])?)?;
    d.set_item("ls_counts", t.ls_counts.into_pyarray(py).reshape([h, w])?)?;
    let kl = t.ls_knots.len();
    d.set_item("ls_knots", knots_flat(t.ls_knots).into_pyarray(py).reshape([kl, 2])?)?;
    d.set_item("rls_counts", t.rls_counts.into_pyarray(py).reshape([h, w])?)?;
    let kr = t.rls_knots.len();
    d.set_item("rls_knots", knots_flat(t.rls_knots).into_pyarray(py).reshape([kr, 2])?)?;
    d.set_item("rls_run_start", t.rls_run_start.into_pyarray(py))?;
    d.set_item("rays_hit", t.rays_hit)?;
    Ok(d)
}

/// How many image tiles of each view each box of grid points `lo..=hi` (x, y, z) of a volume
/// of `dims` points reaches: `(boxes, views)` u32.
#[pyfunction]
#[pyo3(signature = (dims, spacing, directions, ups, boxes, *, image_px, tile_px))]
#[allow(clippy::too_many_arguments)]
fn tiles_reached<'py>(
    py: Python<'py>,
    dims: [usize; 3],
    spacing: [f64; 3],
    directions: Vec<[f64; 3]>,
    ups: Vec<[f64; 3]>,
    boxes: Vec<([usize; 3], [usize; 3])>,
    image_px: usize,
    tile_px: usize,
) -> PyResult<Bound<'py, numpy::PyArray2<u32>>> {
    if directions.len() != ups.len() {
        return Err(crate::error::value_error("one up vector per direction"));
    }
    let cams = directions
        .iter()
        .zip(&ups)
        .map(|(&d, &u)| volume_cam(dims, spacing, d, Some(u), image_px))
        .collect::<PyResult<Vec<_>>>()?;
    let counts = py.detach(|| pixelray_core::pri::tiles_reached(&cams, &boxes, tile_px)).py_err()?;
    counts.into_pyarray(py).reshape([boxes.len(), cams.len()])
}

/// Depth codes of knot depths `t` (pixels' lists of `counts` knots): `uint16`, or `uint32`
/// with `wide` (docs/store-format.md; `pixelray_core::quant`).
#[pyfunction]
#[pyo3(signature = (t, counts, *, quantum, wide))]
fn encode_depths<'py>(
    py: Python<'py>,
    t: PyReadonlyArray1<'py, f32>,
    counts: PyReadonlyArray1<'py, u32>,
    quantum: f64,
    wide: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (t, counts) = (t.as_slice()?, counts.as_slice()?);
    let max = if wide { u32::MAX as u64 } else { u16::MAX as u64 };
    let d = py
        .detach(|| pixelray_core::quant::encode_depths(t, counts, quantum, max))
        .py_err()?;
    Ok(if wide {
        d.into_pyarray(py).into_any()
    } else {
        d.into_iter().map(|v| v as u16).collect::<Vec<u16>>().into_pyarray(py).into_any()
    })
}

/// Knot depths (float32) of depth codes `d` (`uint16` or `uint32`).
#[pyfunction]
#[pyo3(signature = (d, counts, *, quantum))]
fn decode_depths<'py>(
    py: Python<'py>,
    d: &Bound<'py, PyAny>,
    counts: PyReadonlyArray1<'py, u32>,
    quantum: f64,
) -> PyResult<Bound<'py, numpy::PyArray1<f32>>> {
    let counts = counts.as_slice()?;
    let codes: Vec<u32> = if let Ok(a) = d.extract::<PyReadonlyArray1<'py, u16>>() {
        a.as_slice()?.iter().map(|&v| v as u32).collect()
    } else {
        d.extract::<PyReadonlyArray1<'py, u32>>()?.as_slice()?.to_vec()
    };
    let t = py
        .detach(|| pixelray_core::quant::decode_depths(&codes, counts, quantum))
        .py_err()?;
    Ok(t.into_pyarray(py))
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
    m.add_function(wrap_pyfunction!(cast_brick, m)?)?;
    m.add_function(wrap_pyfunction!(merge_tile, m)?)?;
    m.add_function(wrap_pyfunction!(tiles_reached, m)?)?;
    m.add_function(wrap_pyfunction!(encode_depths, m)?)?;
    m.add_function(wrap_pyfunction!(decode_depths, m)?)?;
    Ok(())
}
