//! The one mapping from core errors to Python exceptions: each kind of core error raises its
//! own class of `pixelray.errors` (all `PixelrayError`s and `ValueError`s), carrying the core's
//! sentence, once. The bindings' own argument checks (array shapes, layouts) are `ValueError`s.

use pyo3::exceptions::PyValueError;
use pyo3::PyErr;

pyo3::import_exception!(pixelray.errors, InvalidVolumeError);
pyo3::import_exception!(pixelray.errors, InvalidCameraError);
pyo3::import_exception!(pixelray.errors, InvalidParameterError);
pyo3::import_exception!(pixelray.errors, InvalidTransferFunctionError);
pyo3::import_exception!(pixelray.errors, InvalidPriError);

pub fn to_py(e: pixelray_core::Error) -> PyErr {
    use pixelray_core::Error as E;
    let msg = e.to_string();
    match e {
        E::InvalidVolume(_) => InvalidVolumeError::new_err(msg),
        E::InvalidCamera(_) => InvalidCameraError::new_err(msg),
        E::InvalidParameter(_) => InvalidParameterError::new_err(msg),
        E::InvalidTransferFunction(_) => InvalidTransferFunctionError::new_err(msg),
        E::InvalidPri(_) => InvalidPriError::new_err(msg),
    }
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
