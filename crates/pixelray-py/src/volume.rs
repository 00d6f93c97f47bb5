use crate::error::{value_error, IntoPy};
use numpy::{PyReadonlyArray3, PyUntypedArrayMethods};
use pixelray_core::geom::ViewCamera;
use pixelray_core::volume::Volume;
use pyo3::prelude::*;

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
        let inner = py.detach(|| Volume::new(v, dims, spacing)).py_err()?;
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
    /// Fraction of min–max blocks that are constant (skipped exactly by the cast loop).
    #[getter]
    fn constant_block_fraction(&self) -> f64 {
        let g = self.inner.grid();
        g.constant.iter().filter(|&&c| c).count() as f64 / g.constant.len() as f64
    }
    /// The resolved camera of a view: a dict of direction, up, right, pixel_size, depth,
    /// center, radius.
    #[pyo3(signature = (direction, up, image_px))]
    fn camera<'py>(
        &self,
        py: Python<'py>,
        direction: [f64; 3],
        up: Option<[f64; 3]>,
        image_px: usize,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        camera_dict(py, ViewCamera::new(self.inner.vbox, direction, up, image_px).py_err()?)
    }
}

/// The resolved camera of a view of a volume of `dims` (x, y, z) points and `spacing`, with
/// no volume data (a brick-major build knows its views before it reads a voxel).
#[pyfunction]
#[pyo3(signature = (dims, spacing, direction, up, image_px))]
fn camera<'py>(
    py: Python<'py>,
    dims: [usize; 3],
    spacing: [f64; 3],
    direction: [f64; 3],
    up: Option<[f64; 3]>,
    image_px: usize,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let vbox = pixelray_core::geom::VolumeBox::new(dims, spacing).py_err()?;
    camera_dict(py, ViewCamera::new(vbox, direction, up, image_px).py_err()?)
}

fn camera_dict(py: Python<'_>, c: ViewCamera) -> PyResult<Bound<'_, pyo3::types::PyDict>> {
    let image_px = c.image_px;
    {
        let d = pyo3::types::PyDict::new(py);
        d.set_item("direction", c.direction)?;
        d.set_item("up", c.up)?;
        d.set_item("right", c.right)?;
        d.set_item("pixel_size", c.pixel_size())?;
        d.set_item("depth", c.depth())?;
        d.set_item("center", c.vbox.center())?;
        d.set_item("radius", c.vbox.radius())?;
        d.set_item("image_px", image_px)?;
        Ok(d)
    }
}

impl PyVolume {
    pub fn cam(&self, direction: [f64; 3], up: Option<[f64; 3]>, image_px: usize) -> PyResult<ViewCamera> {
        if image_px == 0 {
            return Err(value_error("image size must be positive"));
        }
        ViewCamera::new(self.inner.vbox, direction, up, image_px).py_err()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(camera, m)?)?;
    m.add_class::<PyVolume>()
}
