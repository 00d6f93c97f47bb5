//! The one mapping from core errors to Python exceptions: every core error is a `ValueError`
//! carrying the core's sentence (the Python layer turns it into `pixelray.PixelrayError`).

use pyo3::exceptions::PyValueError;
use pyo3::PyErr;

pub fn to_py(e: pixelray_core::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

pub trait IntoPy<T> {
    fn py_err(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPy<T> for Result<T, pixelray_core::Error> {
    fn py_err(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}

pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}
