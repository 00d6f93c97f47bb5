use crate::error::IntoPy;
use numpy::{PyReadonlyArray3, PyUntypedArrayMethods};
use pixelray_core::geom::{ViewCamera, VolumeBox};
use pixelray_core::volume::Volume;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A normalised volume held by the core: `data` is float32 `(z, y, x)`, values in [0, 1],
/// `spacing` is `(x, y, z)`.
#[pyclass(name = "Volume", frozen, module = "pixelray._core")]
pub struct PyVolume {
    pub inner: Volume,
}

#[pymethods]
impl PyVolume {
    #[new]
    fn new(py: Python<'_>, data: PyReadonlyArray3<'_, f32>, spacing: [f64; 3]) -> PyResult<Self> {
        let shape = data.shape();
        let dims = [shape[2], shape[1], shape[0]];
        let v: Vec<f32> = match data.as_slice() {
            Ok(s) => s.to_vec(),
            Err(_) => data.as_array().iter().copied().collect(),
        };
        let inner = crate::threads::detach(py, || Volume::new(v, dims, spacing)).py_err()?;
        Ok(PyVolume { inner })
    }
    /// `(x, y, z)` grid points.
    #[getter]
    fn dims(&self) -> [usize; 3] {
        self.inner.dims()
    }
    #[getter]
    fn spacing(&self) -> [f64; 3] {
        self.inner.vbox.spacing
    }
    /// The resolved camera of a view: a dict of direction, up, right, pixel_size, depth,
    /// center, radius.
    #[pyo3(signature = (direction, up, image_px))]
    fn camera<'py>(&self, py: Python<'py>, direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize) -> PyResult<Bound<'py, PyDict>> {
        camera_dict(py, ViewCamera::new(self.inner.vbox, direction, up, image_px).py_err()?)
    }
}

/// The resolved camera of a view of a volume of `dims` (x, y, z) points and `spacing`, with
/// no volume data (a brick-major build knows its views before it reads a voxel).
#[pyfunction]
#[pyo3(signature = (dims, spacing, direction, up, image_px))]
fn camera<'py>(
    py: Python<'py>, dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize,
) -> PyResult<Bound<'py, PyDict>> {
    camera_dict(py, volume_cam(dims, spacing, direction, up, image_px)?)
}

/// The camera of a view of a volume of `dims` (x, y, z) points and `spacing`.
pub fn volume_cam(dims: [usize; 3], spacing: [f64; 3], direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize) -> PyResult<ViewCamera> {
    ViewCamera::new(VolumeBox::new(dims, spacing).py_err()?, direction, up, image_px).py_err()
}

/// `cam`, or its `window` `(full_px, x0, y0)`: pixels `x0 ..`, rows `y0 ..` of the view at
/// `full_px` pixels (a closer sample of a region, `pixelray_core::geom::Window`).
pub fn windowed(cam: ViewCamera, window: Option<(usize, usize, usize)>) -> PyResult<ViewCamera> {
    match window {
        Some((full, x0, y0)) => cam.windowed(full, x0, y0).py_err(),
        None => Ok(cam),
    }
}

fn camera_dict(py: Python<'_>, c: ViewCamera) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("direction", c.direction)?;
    d.set_item("up", c.up)?;
    d.set_item("right", c.right)?;
    d.set_item("pixel_size", c.pixel_size())?;
    d.set_item("depth", c.depth())?;
    d.set_item("center", c.vbox.center())?;
    d.set_item("radius", c.vbox.radius())?;
    d.set_item("image_px", c.image_px)?;
    Ok(d)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(camera, m)?)?;
    m.add_class::<PyVolume>()
}
