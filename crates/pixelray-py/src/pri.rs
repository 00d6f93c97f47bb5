use crate::convert::{as_knots, as_pairs, knot_array, knots_of_codes, options, pair_array};
use crate::error::{value_error, IntoPy};
use crate::volume::{volume_cam, windowed, PyVolume};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pixelray_core::geom::ViewCamera;
use pixelray_core::pri::{cast_pixel, CastParams, PartRef};
use pixelray_core::spline::Knot;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Cast one view sample with cast options (`registry()`'s `defaults.build`, `skip_empty`,
/// `exact_mm`, `rls`, `peaks`, `pin_extrema`): MM-PRI `(N, N, 2)` (empty pixels have
/// min > max), LS-PRI and RLS-PRI counts `(N, N)` with tile-major knots `(K, 2)` of `(t, s)`.
/// `window` `(full_px, x0, y0)`: the image is pixels `x0 ..`, rows `y0 ..` of the view at
/// `full_px` pixels.
#[pyfunction]
#[pyo3(signature = (volume, direction, up, *, image_px, window=None, **opts))]
fn cast_view<'py>(
    py: Python<'py>, volume: &PyVolume, direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize, window: Option<(usize, usize, usize)>,
    opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let cam = windowed(ViewCamera::new(volume.inner.vbox, direction, up, image_px).py_err()?, window)?;
    let params = CastParams::from_options(&options(opts)?).py_err()?;
    let v = crate::threads::detach(py, || pixelray_core::pri::cast_view(&volume.inner, &cam, &params)).py_err()?;
    let n = v.image_px;
    let (ls, rls) = ((v.ls.counts, v.ls.knots), (v.rls.counts, v.rls.knots, v.rls.run_start));
    let d = pri_dict(py, [n, n], &v.mm.values, ls, rls, v.rays_hit)?;
    d.set_item("raw_knots", v.raw_knots)?;
    d.set_item("up", cam.up)?;
    d.set_item("direction", cam.direction)?;
    Ok(d)
}

/// Cast the parts of one view's rays inside a brick (`volume`, normalised, whose first grid
/// point is `origin` (x, y, z) in a volume of `dims` points), with cast options: row-major
/// `pixels`, `counts`, tile-major `knots (K, 2)`, `mm (P, 2)` and `raw_knots`. `presimplify`:
/// each part simplified in the brick with its ends kept. `window`: as `cast_view`'s.
#[pyfunction]
#[pyo3(signature = (volume, origin, dims, direction, up, *, image_px, presimplify=true, window=None, **opts))]
#[allow(clippy::too_many_arguments)]
fn cast_brick<'py>(
    py: Python<'py>, volume: &PyVolume, origin: [usize; 3], dims: [usize; 3], direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize,
    presimplify: bool, window: Option<(usize, usize, usize)>, opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let cam = windowed(volume_cam(dims, volume.inner.vbox.spacing, direction, up, image_px)?, window)?;
    let mut params = CastParams::from_options(&options(opts)?).py_err()?;
    params.rls = false;
    let v = crate::threads::detach(py, || pixelray_core::pri::cast_brick(&volume.inner, origin, &cam, &params, presimplify)).py_err()?;
    let d = PyDict::new(py);
    d.set_item("mm", pair_array(py, &v.mm, &[v.pixels.len(), 2])?)?;
    d.set_item("pixels", v.pixels.into_pyarray(py))?;
    d.set_item("counts", v.counts.into_pyarray(py))?;
    d.set_item("knots", knot_array(py, v.knots)?)?;
    d.set_item("raw_knots", v.raw_knots)?;
    Ok(d)
}

/// One brick's part of a tile as Python hands it over: pixels, counts, knots, ranges.
type PartArrays<'py> = (PyReadonlyArray1<'py, u32>, PyReadonlyArray1<'py, u32>, PyReadonlyArray2<'py, f32>, PyReadonlyArray2<'py, f32>);

/// Merge tile `tile` of a view from its bricks' parts, a list of `(pixels, counts, knots, mm)`
/// (each a brick's pixels of this tile), with cast options: `mm (h, w, 2)`,
/// `ls_counts`/`rls_counts (h, w)`, `ls_knots`/`rls_knots (K, 2)` in the tile's row-major
/// pixel order, `rls_run_start`, `rays_hit`. `presimplified`: the parts are joined as they are.
#[pyfunction]
#[pyo3(signature = (parts, *, image_px, tile, presimplified=true, **opts))]
fn merge_tile<'py>(
    py: Python<'py>, parts: Vec<PartArrays<'py>>, image_px: usize, tile: usize, presimplified: bool, opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let params = CastParams::from_options(&options(opts)?).py_err()?;
    let mut refs = Vec::with_capacity(parts.len());
    for (px, c, k, m) in &parts {
        refs.push(PartRef { pixels: px.as_slice()?, counts: c.as_slice()?, knots: as_knots(k)?, mm: as_pairs(m)? });
    }
    let t = crate::threads::detach(py, || pixelray_core::pri::merge_tile(&refs, image_px, tile, &params, presimplified)).py_err()?;
    pri_dict(py, t.shape, &t.mm, (t.ls_counts, t.ls_knots), (t.rls_counts, t.rls_knots, t.rls_run_start), t.rays_hit)
}

/// A view's or a tile's PRIs of `[h, w]` pixels as `cast_view` and `merge_tile` return them.
fn pri_dict<'py>(
    py: Python<'py>, [h, w]: [usize; 2], mm: &[[f32; 2]], ls: (Vec<u32>, Vec<Knot>), rls: (Vec<u32>, Vec<Knot>, Vec<u8>), rays_hit: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mm", pair_array(py, mm, &[h, w, 2])?)?;
    d.set_item("ls_counts", ls.0.into_pyarray(py).reshape([h, w])?)?;
    d.set_item("ls_knots", knot_array(py, ls.1)?)?;
    d.set_item("rls_counts", rls.0.into_pyarray(py).reshape([h, w])?)?;
    d.set_item("rls_knots", knot_array(py, rls.1)?)?;
    d.set_item("rls_run_start", rls.2.into_pyarray(py))?;
    d.set_item("rays_hit", rays_hit)?;
    Ok(d)
}

/// How many image tiles of each view each box of grid points `lo..=hi` (x, y, z) of a volume
/// of `dims` points reaches: `(boxes, views)` u32. `windows`: one per view (`cast_view`'s
/// `window`, or None for the whole view).
#[pyfunction]
#[pyo3(signature = (dims, spacing, directions, ups, boxes, *, image_px, tile_px, windows=None))]
#[allow(clippy::too_many_arguments)]
fn tiles_reached<'py>(
    py: Python<'py>, dims: [usize; 3], spacing: [f64; 3], directions: Vec<[f64; 3]>, ups: Vec<[f64; 3]>,
    boxes: Vec<([usize; 3], [usize; 3])>, image_px: usize, tile_px: usize, windows: Option<Vec<Option<(usize, usize, usize)>>>,
) -> PyResult<Bound<'py, PyArray2<u32>>> {
    if directions.len() != ups.len() || windows.as_ref().is_some_and(|w| w.len() != ups.len()) {
        return Err(value_error("one up vector (and window) per direction"));
    }
    let cams = (0..directions.len())
        .map(|i| windowed(volume_cam(dims, spacing, directions[i], Some(ups[i]), image_px)?, windows.as_ref().and_then(|w| w[i])))
        .collect::<PyResult<Vec<_>>>()?;
    let counts = crate::threads::detach(py, || pixelray_core::pri::tiles_reached(&cams, &boxes, tile_px)).py_err()?;
    counts.into_pyarray(py).reshape([boxes.len(), cams.len()])
}

/// Depth codes of knot depths `t` (pixels' lists of `counts` knots): `uint16`, or `uint32`
/// with `wide` (docs/store-format.md; `pixelray_core::quant`).
#[pyfunction]
#[pyo3(signature = (t, counts, *, quantum, wide))]
fn encode_depths<'py>(
    py: Python<'py>, t: PyReadonlyArray1<'py, f32>, counts: PyReadonlyArray1<'py, u32>, quantum: f64, wide: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let (t, counts) = (t.as_slice()?, counts.as_slice()?);
    let max = if wide { u32::MAX as u64 } else { u16::MAX as u64 };
    let d = crate::threads::detach(py, || pixelray_core::quant::encode_depths(t, counts, quantum, max)).py_err()?;
    Ok(if wide { d.into_pyarray(py).into_any() } else { d.into_iter().map(|v| v as u16).collect::<Vec<u16>>().into_pyarray(py).into_any() })
}

/// Knots `(K, 2)` float32 of `(t, s)` from a store's codes: depth codes `d` (`uint16` or
/// `uint32`) and scalar codes `s` (`uint8` or `uint16`, each
/// `code / (2^scalar_bits − 1)`), in one parallel pass.
#[pyfunction]
#[pyo3(signature = (d, s, counts, *, quantum, scalar_bits))]
fn decode_knots<'py>(
    py: Python<'py>, d: &Bound<'py, PyAny>, s: &Bound<'py, PyAny>, counts: PyReadonlyArray1<'py, u32>, quantum: f64, scalar_bits: u32,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    knot_array(py, knots_of_codes(py, d, s, counts.as_slice()?, quantum, scalar_bits)?)
}

/// The original (unsimplified) knots of one pixel's ray, `(K, 2)` of `(t, s)`, with cast
/// options (`sampling`, `step_vox`, `skip_empty`).
#[pyfunction]
#[pyo3(signature = (volume, direction, up, *, image_px, ix, iy, peak_tol=None, **opts))]
fn cast_ray<'py>(
    py: Python<'py>, volume: &PyVolume, direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize, ix: usize, iy: usize,
    peak_tol: Option<f32>, opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let cam = ViewCamera::new(volume.inner.vbox, direction, up, image_px).py_err()?;
    if ix >= image_px || iy >= image_px {
        return Err(value_error(format!("pixel ({ix}, {iy}) is outside a {image_px}² image")));
    }
    let p = CastParams::from_options(&options(opts)?).py_err()?;
    let mut out = Vec::new();
    cast_pixel(&volume.inner, &cam, p.ray_cast().with_peaks(peak_tol), ix, iy, &mut out);
    knot_array(py, out)
}

/// Pixel indices (row-major) in the tile-major order knot arrays are stored in.
#[pyfunction]
fn tile_order(py: Python<'_>, image_px: usize, tile_px: usize) -> PyResult<Bound<'_, PyArray1<u32>>> {
    if image_px == 0 || tile_px == 0 {
        return Err(value_error("image and tile sizes must be positive"));
    }
    Ok(pixelray_core::pri::tile_order(image_px, tile_px).into_pyarray(py))
}

/// The RLS-PRI of an LS-PRI (`counts (N, N)`, tile-major `knots (K, 2)` on tiles of
/// `tile_px`): `(counts, knots, run_start)` as `cast_view` gives them (a format-2 store holds
/// no RLS-PRI; `pixelray_core::pri::RlsPri::of_ls`).
#[pyfunction]
#[pyo3(signature = (counts, knots, *, tile_px))]
fn rls_of_ls<'py>(
    py: Python<'py>, counts: PyReadonlyArray2<'py, u32>, knots: PyReadonlyArray2<'py, f32>, tile_px: usize,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let n = counts.shape()[0];
    if counts.shape()[1] != n {
        return Err(value_error("counts must be square (N, N)"));
    }
    let ls = pixelray_core::pri::LsPri::new(n, tile_px, counts.as_slice()?.to_vec(), as_knots(&knots)?.to_vec()).py_err()?;
    let r = crate::threads::detach(py, || pixelray_core::pri::RlsPri::of_ls(&ls));
    Ok((
        r.counts.into_pyarray(py).reshape([n, n])?.into_any(),
        knot_array(py, r.knots)?.into_any(),
        r.run_start.into_pyarray(py).into_any(),
    ))
}

/// The LS-PRI of the antipodal view (`pixelray_core::pri::antipode_ls`): counts mirrored left
/// to right, each pixel's knots reversed at `depth − t` (a format-3 store holds one view of
/// each antipodal pair).
#[pyfunction]
#[pyo3(signature = (counts, knots, *, tile_px, depth))]
fn antipode_ls<'py>(
    py: Python<'py>, counts: PyReadonlyArray2<'py, u32>, knots: PyReadonlyArray2<'py, f32>, tile_px: usize, depth: f64,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let n = counts.shape()[0];
    if counts.shape()[1] != n {
        return Err(value_error("counts must be square (N, N)"));
    }
    let ls = pixelray_core::pri::LsPri::new(n, tile_px, counts.as_slice()?.to_vec(), as_knots(&knots)?.to_vec()).py_err()?;
    let a = crate::threads::detach(py, || pixelray_core::pri::antipode_ls(&ls, depth as f32));
    Ok((a.counts.into_pyarray(py).reshape([n, n])?.into_any(), knot_array(py, a.knots)?.into_any()))
}

/// The base and refinement layers of spline lists (docs/store-format.md, "Layers";
/// `pixelray_core::pri::layers`): `knots (K, 2)` in `counts` per pixel (in the order they are
/// stored), their depth codes `t` (`uint32`, differences along each list) and scalar codes `s`
/// (`uint8` or `uint16`). The base is each list's bottom-up simplification at `epsilon` with
/// the turning points of swings of `pin_swing` or more kept. Returns `(base, refine)`, each
/// `(counts, t, s)` in the same pixel order, `t` as `uint32`, `s` of the dtype given.
#[pyfunction]
#[pyo3(signature = (knots, counts, t, s, *, epsilon, pin_swing=None))]
fn split_layers<'py>(
    py: Python<'py>, knots: PyReadonlyArray2<'py, f32>, counts: PyReadonlyArray1<'py, u32>, t: PyReadonlyArray1<'py, u32>,
    s: &Bound<'py, PyAny>, epsilon: f32, pin_swing: Option<f32>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    use pixelray_core::pri::layers::{base_layer, split_codes, LayerCodes};
    let (k, c, t) = (as_knots(&knots)?, counts.as_slice()?, t.as_slice()?);
    let base = crate::threads::detach(py, || base_layer(k, c, t, epsilon, pin_swing)).py_err()?;
    fn out<'py, S: numpy::Element + Copy>(py: Python<'py>, l: LayerCodes<S>) -> PyResult<Bound<'py, PyAny>> {
        Ok((l.counts.into_pyarray(py), l.t.into_pyarray(py), l.s.into_pyarray(py)).into_pyobject(py)?.into_any())
    }
    if let Ok(s8) = s.extract::<PyReadonlyArray1<'py, u8>>() {
        let (b, r) = split_codes(t, s8.as_slice()?, c, &base).py_err()?;
        return Ok((out(py, b)?, out(py, r)?));
    }
    let s16 = s.extract::<PyReadonlyArray1<'py, u16>>().map_err(|_| value_error("scalar codes must be uint8 or uint16"))?;
    let (b, r) = split_codes(t, s16.as_slice()?, c, &base).py_err()?;
    Ok((out(py, b)?, out(py, r)?))
}

/// The spline lists from the two layers' knots (`base (Kb, 2)` of `base_counts` per pixel,
/// `refine (Kr, 2)` of `refine_counts`, pixels in the same order): each pixel's lists merged by
/// depth, a base knot first at equal depths (`pixelray_core::pri::layers::merge_layers`).
#[pyfunction]
fn merge_layers<'py>(
    py: Python<'py>, base: PyReadonlyArray2<'py, f32>, base_counts: PyReadonlyArray1<'py, u32>, refine: PyReadonlyArray2<'py, f32>,
    refine_counts: PyReadonlyArray1<'py, u32>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let (b, bc, r, rc) = (as_knots(&base)?, base_counts.as_slice()?, as_knots(&refine)?, refine_counts.as_slice()?);
    let k = crate::threads::detach(py, || pixelray_core::pri::layers::merge_layers(b, bc, r, rc)).py_err()?;
    knot_array(py, k)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(antipode_ls, m)?)?;
    m.add_function(wrap_pyfunction!(split_layers, m)?)?;
    m.add_function(wrap_pyfunction!(merge_layers, m)?)?;
    m.add_function(wrap_pyfunction!(rls_of_ls, m)?)?;
    m.add_function(wrap_pyfunction!(tile_order, m)?)?;
    m.add_function(wrap_pyfunction!(cast_view, m)?)?;
    m.add_function(wrap_pyfunction!(cast_ray, m)?)?;
    m.add_function(wrap_pyfunction!(cast_brick, m)?)?;
    m.add_function(wrap_pyfunction!(merge_tile, m)?)?;
    m.add_function(wrap_pyfunction!(tiles_reached, m)?)?;
    m.add_function(wrap_pyfunction!(encode_depths, m)?)?;
    m.add_function(wrap_pyfunction!(decode_knots, m)?)
}
