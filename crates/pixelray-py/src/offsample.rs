//! Views between the samples: layered slab images, MM slabs and the three orthogonal LS-PRIs.

use crate::error::{value_error, IntoPy};
use crate::render::{settings_from_options, PyViewSample};
use crate::spline::knots_from;
use crate::tf::PyTransferFunction;
use crate::volume::PyVolume;
use numpy::{IntoPyArray, PyArray2, PyArray3, PyArray4, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pixelray_core::geom::{ViewCamera, VolumeBox};
use pixelray_core::lsi::{compute_lsi, compute_mm_slabs, warp_lsi, warp_mm_slabs, MmWarpSource, WarpSource};
use pixelray_core::ortho3::{build_axis, plane_axes, AxisPri, Ortho3, Slicing};
use pixelray_core::pri::{LsPri, MmPri};
use pixelray_core::render::{Mode, Renderer};
use pixelray_core::spline::Simplifier;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

fn camera(dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize) -> PyResult<ViewCamera> {
    ViewCamera::new(VolumeBox::new(dims, spacing).py_err()?, direction, up, image_px).py_err()
}

fn ls_of(s: &PyViewSample) -> PyResult<&LsPri> {
    s.inner.ls_pri("slabs").py_err()
}

/// A warp source as Python gives it: `(sample, direction, up, weight)`.
type Source<'py> = (PyRef<'py, PyViewSample>, [f64; 3], [f64; 3], f64);

/// Render camera `(direction, up)` of volume box `(dims, spacing)` from nearby view samples by
/// `method` (`lsi`: warped layered slab images, emission_absorption only; `mm_slabs`: warped
/// MM slabs, mip / mop / minip); `sources` are `(sample, direction, up, weight)`.
#[pyfunction]
#[pyo3(signature = (sources, *, dims, spacing, direction, up, image_px, method, mode, tf, slabs, **opts))]
#[allow(clippy::too_many_arguments)]
fn warp_render<'py>(
    py: Python<'py>,
    sources: Vec<Source<'py>>,
    dims: [usize; 3],
    spacing: [f64; 3],
    direction: [f64; 3],
    up: Option<[f64; 3]>,
    image_px: usize,
    method: &str,
    mode: &str,
    tf: &PyTransferFunction,
    slabs: usize,
    opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let dst = camera(dims, spacing, direction, up, image_px)?;
    let mut cams = Vec::new();
    for (s, d, u, _) in &sources {
        cams.push(camera(dims, spacing, *d, Some(*u), s.inner.mm.image_px)?);
    }
    let settings = settings_from_options(mode, tf, opts)?;
    let weights: Vec<f64> = sources.iter().map(|s| s.3).collect();
    let lss: Vec<&LsPri> = sources.iter().map(|s| ls_of(&s.0)).collect::<PyResult<_>>()?;
    let mms: Vec<&MmPri> = sources.iter().map(|s| &s.0.inner.mm).collect();
    let img = match method {
        "lsi" => {
            if settings.mode != Mode::EmissionAbsorption {
                return Err(value_error(format!("layered slab images render emission_absorption, not {mode}")));
            }
            let r = Renderer::with_table(&tf.tf, tf.table.clone(), settings).py_err()?;
            py.detach(|| {
                let lsis = lss
                    .iter()
                    .zip(&cams)
                    .map(|(ls, c)| compute_lsi(&r, ls, c, slabs))
                    .collect::<pixelray_core::Result<Vec<_>>>()?;
                let src: Vec<WarpSource> = lsis
                    .iter()
                    .zip(&cams)
                    .zip(&weights)
                    .map(|((l, c), &weight)| WarpSource { lsi: l, camera: c, weight })
                    .collect();
                warp_lsi(&src, &dst)
            })
            .py_err()?
        }
        "mm_slabs" => {
            if !settings.mode.uses_mm() {
                return Err(value_error(format!("MM slabs render mip, mop or minip, not {mode}")));
            }
            let r = Renderer::with_table(&tf.tf, tf.table.clone(), settings).py_err()?;
            py.detach(|| {
                let sl = lss
                    .iter()
                    .zip(&cams)
                    .zip(&mms)
                    .map(|((ls, c), mm)| compute_mm_slabs(ls, Some(mm), c, slabs))
                    .collect::<pixelray_core::Result<Vec<_>>>()?;
                let src: Vec<MmWarpSource> = sl
                    .iter()
                    .zip(&cams)
                    .zip(&weights)
                    .map(|((l, c), &weight)| MmWarpSource {
                        slabs: l,
                        camera: c,
                        weight,
                    })
                    .collect();
                warp_mm_slabs(&r, &src, &dst)
            })
            .py_err()?
        }
        _ => return Err(value_error(format!("unknown warp method '{method}' (expected lsi or mm_slabs)"))),
    };
    img.into_flattened().into_pyarray(py).reshape([image_px, image_px, 4])
}

/// One sample's layered slab images `(k, N, N, 4)` (premultiplied RGBA) and slab edges `(k+1,)`.
#[pyfunction]
#[pyo3(signature = (sample, *, dims, spacing, direction, up, tf, slabs, **opts))]
#[allow(clippy::too_many_arguments)]
fn lsi_images<'py>(
    py: Python<'py>,
    sample: PyRef<'py, PyViewSample>,
    dims: [usize; 3],
    spacing: [f64; 3],
    direction: [f64; 3],
    up: [f64; 3],
    tf: &PyTransferFunction,
    slabs: usize,
    opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Bound<'py, PyArray4<f32>>, Vec<f32>)> {
    let n = sample.inner.mm.image_px;
    let cam = camera(dims, spacing, direction, Some(up), n)?;
    let r = Renderer::with_table(&tf.tf, tf.table.clone(), settings_from_options("emission_absorption", tf, opts)?).py_err()?;
    let ls = ls_of(&sample)?;
    let l = py.detach(|| compute_lsi(&r, ls, &cam, slabs)).py_err()?;
    let flat = l.images.into_flattened();
    Ok((flat.into_pyarray(py).reshape([slabs, n, n, 4])?, l.edges))
}

/// One sample's MM slabs `(k, N, N, 2)` (empty pairs are `(+inf, -inf)`), fitted to its exact
/// MM-PRI, and slab edges.
#[pyfunction]
#[pyo3(signature = (sample, *, dims, spacing, direction, up, slabs))]
fn mm_slab_values<'py>(
    py: Python<'py>,
    sample: PyRef<'py, PyViewSample>,
    dims: [usize; 3],
    spacing: [f64; 3],
    direction: [f64; 3],
    up: [f64; 3],
    slabs: usize,
) -> PyResult<(Bound<'py, PyArray4<f32>>, Vec<f32>)> {
    let n = sample.inner.mm.image_px;
    let cam = camera(dims, spacing, direction, Some(up), n)?;
    let ls = ls_of(&sample)?;
    let mm = &sample.inner.mm;
    let m = py.detach(|| compute_mm_slabs(ls, Some(mm), &cam, slabs)).py_err()?;
    let flat = m.values.into_flattened();
    Ok((flat.into_pyarray(py).reshape([slabs, n, n, 2])?, m.edges))
}

/// The three orthogonal LS-PRIs of a volume (seed ch. 9). Axis `a` has an image of the grid
/// points of the other two axes: `counts` `(rows, cols)` and row-major `knots` `(K, 2)` of
/// `(t, s)`, `t` the world coordinate along `a`.
#[pyclass(name = "Ortho3", frozen, module = "pixelray._core")]
pub struct PyOrtho3 {
    inner: Ortho3,
}

#[pymethods]
impl PyOrtho3 {
    /// From stored arrays: `axes` is three `(counts, knots)` pairs for x, y, z.
    #[new]
    #[pyo3(signature = (dims, spacing, axes))]
    fn new(dims: [usize; 3], spacing: [f64; 3], axes: Vec<(PyReadonlyArray2<'_, u32>, PyReadonlyArray2<'_, f32>)>) -> PyResult<Self> {
        if axes.len() != 3 {
            return Err(value_error("give three (counts, knots) pairs, for the x, y and z axes"));
        }
        let vbox = VolumeBox::new(dims, spacing).py_err()?;
        let mut out = Vec::new();
        for (a, (c, k)) in axes.iter().enumerate() {
            let (ua, va) = plane_axes(a);
            let sh = c.shape();
            if sh[0] != dims[va] || sh[1] != dims[ua] {
                return Err(value_error(format!(
                    "counts of axis {a} must have shape ({}, {})",
                    dims[va], dims[ua]
                )));
            }
            let counts: Vec<u32> = c.as_array().iter().copied().collect();
            out.push(AxisPri::new(a, dims[ua], dims[va], counts, knots_from(k)?).py_err()?);
        }
        let axes: [AxisPri; 3] = out.try_into().map_err(|_| value_error("three axes"))?;
        Ok(PyOrtho3 {
            inner: Ortho3::new(vbox, axes).py_err()?,
        })
    }
    /// Cast and simplify the three LS-PRIs of `volume`.
    #[staticmethod]
    #[pyo3(signature = (volume, *, simplifier="lokovic_veach", epsilon=0.005))]
    fn build(py: Python<'_>, volume: &PyVolume, simplifier: &str, epsilon: f64) -> PyResult<Self> {
        let s = Simplifier::parse(simplifier).py_err()?;
        let inner = py.detach(|| Ortho3::build(&volume.inner, s, epsilon)).py_err()?;
        Ok(PyOrtho3 { inner })
    }
    /// `[(counts (rows, cols) uint32, knots (K, 2) float32)]` for x, y, z.
    fn axes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for a in &self.inner.axes {
            let c = a.counts.clone().into_pyarray(py).reshape([a.rows, a.cols])?;
            let flat: Vec<f32> = a.knots.iter().flat_map(|k| [k.t, k.s]).collect();
            let k: Bound<'py, PyArray2<f32>> = flat.into_pyarray(py).reshape([a.knots.len(), 2])?;
            l.append((c, k))?;
        }
        Ok(l)
    }
    /// Total knots over the three axes.
    #[getter]
    fn knot_count(&self) -> u64 {
        self.inner.knot_count()
    }
    /// The axis (0, 1, 2) a view along `direction` reads.
    #[staticmethod]
    fn axis_for(direction: [f64; 3]) -> usize {
        Ortho3::axis_for(direction)
    }
    /// Render camera `(direction, up)` in `mode` by `slicing` (`axis` or `view`) every
    /// `step_vox` voxels: premultiplied RGBA `(N, N, 4)`.
    #[pyo3(signature = (*, direction, up, image_px, slicing, mode, tf, step_vox=0.5, **opts))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        direction: [f64; 3],
        up: Option<[f64; 3]>,
        image_px: usize,
        slicing: &str,
        mode: &str,
        tf: &PyTransferFunction,
        step_vox: f64,
        opts: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let cam = ViewCamera::new(self.inner.vbox, direction, up, image_px).py_err()?;
        let sl = Slicing::parse(slicing).py_err()?;
        let r = Renderer::with_table(&tf.tf, tf.table.clone(), settings_from_options(mode, tf, opts)?).py_err()?;
        let img = py.detach(|| self.inner.render(&r, &cam, sl, step_vox)).py_err()?;
        img.into_flattened().into_pyarray(py).reshape([image_px, image_px, 4])
    }
}

/// An axis LS-PRI as arrays: counts `(rows, cols)`, knots `(K, 2)`.
type AxisArrays<'py> = (Bound<'py, PyArray2<u32>>, Bound<'py, PyArray2<f32>>);

/// The LS-PRI along `axis` (0, 1, 2) of `volume` (a whole volume, or a slab of it that holds
/// its rays whole): `(counts (rows, cols) uint32, knots (K, 2) float32)`, as `Ortho3.axes`.
#[pyfunction]
#[pyo3(signature = (volume, axis, *, simplifier="lokovic_veach", epsilon=0.005))]
fn ortho3_axis<'py>(py: Python<'py>, volume: &PyVolume, axis: usize, simplifier: &str, epsilon: f64) -> PyResult<AxisArrays<'py>> {
    let s = Simplifier::parse(simplifier).py_err()?;
    let a = py.detach(|| build_axis(&volume.inner, axis, s, epsilon)).py_err()?;
    let c = a.counts.into_pyarray(py).reshape([a.rows, a.cols])?;
    let k = a.knots.len();
    let flat: Vec<f32> = a.knots.iter().flat_map(|k| [k.t, k.s]).collect();
    Ok((c, flat.into_pyarray(py).reshape([k, 2])?))
}

/// The `k` of the unit sample directions `dirs` closest in angle to `direction`, nearest first:
/// `[(index, angle in degrees)]` (`lsi::nearest_samples`).
#[pyfunction]
fn nearest_samples(dirs: Vec<[f64; 3]>, direction: [f64; 3], k: usize) -> Vec<(usize, f64)> {
    pixelray_core::lsi::nearest_samples(&dirs, direction, k)
}

/// The blend weights of samples at `angles_deg` from the view (`lsi::blend_weights`).
#[pyfunction]
fn blend_weights(angles_deg: Vec<f64>) -> Vec<f64> {
    pixelray_core::lsi::blend_weights(&angles_deg)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyOrtho3>()?;
    m.add_function(wrap_pyfunction!(ortho3_axis, m)?)?;
    m.add_function(wrap_pyfunction!(nearest_samples, m)?)?;
    m.add_function(wrap_pyfunction!(blend_weights, m)?)?;
    m.add_function(wrap_pyfunction!(warp_render, m)?)?;
    m.add_function(wrap_pyfunction!(lsi_images, m)?)?;
    m.add_function(wrap_pyfunction!(mm_slab_values, m)?)
}
