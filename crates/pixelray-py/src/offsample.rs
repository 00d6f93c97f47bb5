//! Views between the samples: layered slab images, MM slabs and the three orthogonal LS-PRIs.

use crate::convert::{knot_array, knots_from, options};
use crate::error::{value_error, IntoPy};
use crate::render::PyViewSample;
use crate::tf::PyTransferFunction;
use crate::volume::{volume_cam, PyVolume};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyArray4, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pixelray_core::geom::{ViewCamera, VolumeBox};
use pixelray_core::lsi::{
    compute_lsi, compute_mm_slabs, warp_render as core_warp_render, warp_slabs as core_warp_slabs, SlabSource, Slabs, WarpInput, WarpMethod,
};
use pixelray_core::ortho3::{build_axis, AxisPri, Ortho3, Slicing};
use pixelray_core::pri::CastParams;
use pixelray_core::pri::LsPri;
use pixelray_core::render::Renderer;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

fn ls_of(s: &PyViewSample) -> PyResult<&LsPri> {
    s.inner.ls_pri("slabs").py_err()
}

/// A warp source as Python gives it: `(sample, direction, up, weight)`.
type Source<'py> = (PyRef<'py, PyViewSample>, [f64; 3], [f64; 3], f64);

/// Render camera `(direction, up)` of volume box `(dims, spacing)` from nearby view samples by
/// `method` (`lsi`: warped layered slab images, emission_absorption only; `mm_slabs`: warped
/// MM slabs, mip / mop / minip), with render options; `sources` are `(sample, direction, up,
/// weight)` (`pixelray_core::lsi::warp_render`).
#[pyfunction]
#[pyo3(signature = (sources, *, dims, spacing, direction, up, image_px, method, mode, tf, slabs, **opts))]
fn warp_render<'py>(
    py: Python<'py>, sources: Vec<Source<'py>>, dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3], up: Option<[f64; 3]>,
    image_px: usize, method: &str, mode: &str, tf: &PyTransferFunction, slabs: usize, opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let dst = volume_cam(dims, spacing, direction, up, image_px)?;
    let cams =
        sources.iter().map(|(s, d, u, _)| volume_cam(dims, spacing, *d, Some(*u), s.inner.mm.image_px)).collect::<PyResult<Vec<_>>>()?;
    let method = WarpMethod::parse(method).py_err()?;
    let r = tf.renderer(mode, opts)?;
    let mut inputs = Vec::with_capacity(sources.len());
    for ((s, _, _, weight), camera) in sources.iter().zip(&cams) {
        inputs.push(WarpInput { ls: ls_of(s)?, mm: &s.inner.mm, camera, weight: *weight });
    }
    let img = crate::threads::detach(py, || core_warp_render(&r, method, &inputs, &dst, slabs)).py_err()?;
    img.into_flattened().into_pyarray(py).reshape([image_px, image_px, 4])
}

/// One sample's slabs as a viewer keeps them between frames (`pixelray_core::lsi::Slabs`):
/// layered slab images (`method="lsi"`, integrated with `tf` and the render options) or MM
/// slabs (`"mm_slabs"`, which no TF enters), with the sample's camera.
#[pyclass(name = "Slabs", frozen, module = "pixelray._core")]
pub struct PySlabs {
    inner: Slabs,
    camera: ViewCamera,
    /// The sample's scalar levels: MM slabs are classified on its level tables.
    levels: Option<usize>,
}

#[pymethods]
impl PySlabs {
    #[new]
    #[pyo3(signature = (sample, *, dims, spacing, direction, up, method, mode, tf, slabs, **opts))]
    fn new<'py>(
        py: Python<'py>, sample: PyRef<'py, PyViewSample>, dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3], up: [f64; 3],
        method: &str, mode: &str, tf: &PyTransferFunction, slabs: usize, opts: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Self> {
        let camera = volume_cam(dims, spacing, direction, Some(up), sample.inner.mm.image_px)?;
        let (method, r) = (WarpMethod::parse(method).py_err()?, tf.renderer(mode, opts)?);
        let input = WarpInput { ls: ls_of(&sample)?, mm: &sample.inner.mm, camera: &camera, weight: 1.0 };
        let inner = crate::threads::detach(py, || Slabs::new(&r, method, &input, slabs)).py_err()?;
        Ok(PySlabs { inner, camera, levels: sample.inner.levels })
    }
    /// The bytes its slabs hold.
    #[getter]
    fn nbytes(&self) -> usize {
        self.inner.bytes()
    }
}

/// Render camera `(direction, up)` of volume box `(dims, spacing)` from kept `Slabs`, each
/// with its blend weight (`pixelray_core::lsi::warp_slabs`); MM slabs are classified with
/// `mode` and `tf`.
#[pyfunction]
#[pyo3(signature = (sources, *, dims, spacing, direction, up, image_px, mode, tf, **opts))]
fn warp_slabs<'py>(
    py: Python<'py>, sources: Vec<(PyRef<'py, PySlabs>, f64)>, dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3],
    up: Option<[f64; 3]>, image_px: usize, mode: &str, tf: &PyTransferFunction, opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let dst = volume_cam(dims, spacing, direction, up, image_px)?;
    let mut o = options(opts)?;
    if o.iter().any(|(k, _)| k == "levels") {
        return Err(value_error("levels belong to the view samples the slabs were made of, not to a warp"));
    }
    // The samples' levels where they share them: MM slabs' texels classify on level tables.
    if let Some(l) = sources.first().and_then(|(s, _)| s.levels).filter(|&l| sources.iter().all(|(s, _)| s.levels == Some(l))) {
        o.push(("levels".to_string(), pixelray_core::registry::Value::Int(l as i64)));
    }
    let r = Renderer::with_table(&tf.tf, tf.table.clone(), tf.settings(mode, o)?).py_err()?;
    let src: Vec<SlabSource> = sources.iter().map(|(s, w)| SlabSource { slabs: &s.inner, camera: &s.camera, weight: *w }).collect();
    let img = crate::threads::detach(py, || core_warp_slabs(&r, &src, &dst)).py_err()?;
    img.into_flattened().into_pyarray(py).reshape([image_px, image_px, 4])
}

/// One sample's layered slab images `(k, N, N, 4)` (premultiplied RGBA) and slab edges `(k+1,)`.
#[pyfunction]
#[pyo3(signature = (sample, *, dims, spacing, direction, up, tf, slabs, **opts))]
fn lsi_images<'py>(
    py: Python<'py>, sample: PyRef<'py, PyViewSample>, dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3], up: [f64; 3],
    tf: &PyTransferFunction, slabs: usize, opts: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Bound<'py, PyArray4<f32>>, Vec<f32>)> {
    let n = sample.inner.mm.image_px;
    let cam = volume_cam(dims, spacing, direction, Some(up), n)?;
    let r = tf.renderer("emission_absorption", opts)?;
    let ls = ls_of(&sample)?;
    let l = crate::threads::detach(py, || compute_lsi(&r, ls, &cam, slabs)).py_err()?;
    Ok((l.images.into_flattened().into_pyarray(py).reshape([slabs, n, n, 4])?, l.edges))
}

/// One sample's MM slabs `(k, N, N, 2)` (empty pairs are `(+inf, -inf)`), fitted to its exact
/// MM-PRI, and slab edges.
#[pyfunction]
#[pyo3(signature = (sample, *, dims, spacing, direction, up, slabs))]
fn mm_slab_values<'py>(
    py: Python<'py>, sample: PyRef<'py, PyViewSample>, dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3], up: [f64; 3], slabs: usize,
) -> PyResult<(Bound<'py, PyArray4<f32>>, Vec<f32>)> {
    let n = sample.inner.mm.image_px;
    let cam = volume_cam(dims, spacing, direction, Some(up), n)?;
    let (ls, mm) = (ls_of(&sample)?, &sample.inner.mm);
    let m = crate::threads::detach(py, || compute_mm_slabs(ls, Some(mm), &cam, slabs)).py_err()?;
    Ok((m.values.into_flattened().into_pyarray(py).reshape([slabs, n, n, 2])?, m.edges))
}

/// The three orthogonal LS-PRIs of a volume (seed ch. 9). Axis `a` has an image of the grid
/// points of the other two axes: `counts` `(rows, cols)` and row-major `knots` `(K, 2)` of
/// `(t, s)`, `t` the world coordinate along `a`.
#[pyclass(name = "Ortho3", frozen, module = "pixelray._core")]
pub struct PyOrtho3 {
    inner: Ortho3,
}

/// An axis LS-PRI as arrays: counts `(rows, cols)`, knots `(K, 2)`.
type AxisArrays<'py> = (Bound<'py, PyArray2<u32>>, Bound<'py, PyArray2<f32>>);

fn axis_arrays(py: Python<'_>, a: AxisPri) -> PyResult<AxisArrays<'_>> {
    Ok((a.counts.into_pyarray(py).reshape([a.rows, a.cols])?, knot_array(py, a.knots)?))
}

#[pymethods]
impl PyOrtho3 {
    /// From stored arrays: `axes` is three `(counts, knots)` pairs for x, y, z.
    #[new]
    #[pyo3(signature = (dims, spacing, axes))]
    fn new(dims: [usize; 3], spacing: [f64; 3], axes: Vec<(PyReadonlyArray2<'_, u32>, PyReadonlyArray2<'_, f32>)>) -> PyResult<Self> {
        let mut out = Vec::new();
        for (a, (c, k)) in axes.iter().enumerate() {
            let [rows, cols] = [c.shape()[0], c.shape()[1]];
            out.push(AxisPri::new(a, cols, rows, c.as_array().iter().copied().collect(), knots_from(k)?).py_err()?);
        }
        let axes: [AxisPri; 3] = out.try_into().map_err(|_| value_error("give three (counts, knots) pairs, for the x, y and z axes"))?;
        Ok(PyOrtho3 { inner: Ortho3::new(VolumeBox::new(dims, spacing).py_err()?, axes).py_err()? })
    }
    /// Cast and simplify the three LS-PRIs of `volume`.
    #[staticmethod]
    #[pyo3(signature = (volume, **opts))]
    fn build(py: Python<'_>, volume: &PyVolume, opts: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p = CastParams::from_options(&options(opts)?).py_err()?;
        let inner = crate::threads::detach(py, || Ortho3::build(&volume.inner, p.simplifier, p.epsilon as f64)).py_err()?;
        Ok(PyOrtho3 { inner })
    }
    /// `[(counts (rows, cols) uint32, knots (K, 2) float32)]` for x, y, z.
    fn axes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let l = PyList::empty(py);
        for a in &self.inner.axes {
            l.append(axis_arrays(py, a.clone())?)?;
        }
        Ok(l)
    }
    /// Total knots over the three axes.
    #[getter]
    fn knot_count(&self) -> u64 {
        self.inner.knot_count()
    }
    /// Render camera `(direction, up)` in `mode` with render options by `slicing` (`axis` or
    /// `view`) every `step_vox` voxels: premultiplied RGBA `(N, N, 4)`.
    #[pyo3(signature = (*, direction, up, image_px, slicing, mode, tf, step_vox=0.5, **opts))]
    fn render<'py>(
        &self, py: Python<'py>, direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize, slicing: &str, mode: &str,
        tf: &PyTransferFunction, step_vox: f64, opts: Option<&Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let cam = ViewCamera::new(self.inner.vbox, direction, up, image_px).py_err()?;
        let sl = Slicing::parse(slicing).py_err()?;
        let r = tf.renderer(mode, opts)?;
        let img = crate::threads::detach(py, || self.inner.render(&r, &cam, sl, step_vox)).py_err()?;
        img.into_flattened().into_pyarray(py).reshape([image_px, image_px, 4])
    }
}

/// The LS-PRI along `axis` (0, 1, 2) of `volume` (a whole volume, or a slab of it that holds
/// its rays whole): `(counts (rows, cols) uint32, knots (K, 2) float32)`, as `Ortho3.axes`.
#[pyfunction]
#[pyo3(signature = (volume, axis, **opts))]
fn ortho3_axis<'py>(py: Python<'py>, volume: &PyVolume, axis: usize, opts: Option<&Bound<'py, PyDict>>) -> PyResult<AxisArrays<'py>> {
    let p = CastParams::from_options(&options(opts)?).py_err()?;
    axis_arrays(py, crate::threads::detach(py, || build_axis(&volume.inner, axis, p.simplifier, p.epsilon as f64)).py_err()?)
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
    m.add_class::<PySlabs>()?;
    m.add_function(wrap_pyfunction!(warp_slabs, m)?)?;
    m.add_function(wrap_pyfunction!(ortho3_axis, m)?)?;
    m.add_function(wrap_pyfunction!(nearest_samples, m)?)?;
    m.add_function(wrap_pyfunction!(blend_weights, m)?)?;
    m.add_function(wrap_pyfunction!(warp_render, m)?)?;
    m.add_function(wrap_pyfunction!(lsi_images, m)?)?;
    m.add_function(wrap_pyfunction!(mm_slab_values, m)?)
}
