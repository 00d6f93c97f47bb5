//! Conversions between Python values and core types: keyword options to
//! [`pixelray_core::registry::Value`]s (the core parses them by name), knot and pair arrays to
//! slices (without copying where the layout allows), results to arrays.

use crate::error::value_error;
use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pixelray_core::registry::Value;
use pixelray_core::spline::Knot;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};

const _: () = assert!(std::mem::size_of::<Knot>() == 8 && std::mem::align_of::<Knot>() == 4);

/// Keyword options as named values; a `None` is left out (the core's default).
pub fn options(kw: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<(String, Value)>> {
    let mut out = Vec::new();
    for (k, v) in kw.into_iter().flat_map(|d| d.iter()) {
        let key: String = k.extract()?;
        if v.is_none() {
            continue;
        }
        let value = if let Ok(b) = v.cast::<PyBool>() {
            Value::Bool(b.is_true())
        } else if let Ok(i) = v.extract::<i64>() {
            Value::Int(i)
        } else if let Ok(f) = v.extract::<f64>() {
            Value::Float(f)
        } else if let Ok(s) = v.extract::<String>() {
            Value::Str(s)
        } else if let Ok(f) = v.extract::<Vec<f64>>() {
            Value::Floats(f)
        } else {
            return Err(value_error(format!("option '{key}' must be a bool, number, string or list of numbers")));
        };
        out.push((key, value));
    }
    Ok(out)
}

/// `(K, 2)` f32 rows of two columns, without copying: knots `(t, s)` or pairs `(min, max)`.
fn rows<'a, T>(a: &'a PyReadonlyArray2<'_, f32>, what: &str) -> PyResult<&'a [T]> {
    debug_assert_eq!(std::mem::size_of::<T>(), 8);
    let flat = a.as_slice().map_err(|_| value_error(format!("{what} must be a C-contiguous (K, 2) float32 array")))?;
    if a.shape()[1] != 2 {
        return Err(value_error(format!("{what} must have two columns")));
    }
    // SAFETY: `T` is `Knot` (`#[repr(C)] { t: f32, s: f32 }`, asserted above) or `[f32; 2]`:
    // the layout of two f32, so 2K f32 are K of them.
    Ok(unsafe { std::slice::from_raw_parts(flat.as_ptr() as *const T, flat.len() / 2) })
}

pub fn as_knots<'a>(a: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [Knot]> {
    rows(a, "knots")
}

pub fn as_pairs<'a>(a: &'a PyReadonlyArray2<'_, f32>) -> PyResult<&'a [[f32; 2]]> {
    rows(a, "ranges")
}

/// Knots `(K, 2)` of `(t, s)` as an owned vector: one copy of a C-contiguous array (a view's
/// millions of knots), row by row for any other layout.
pub fn knots_from(a: &PyReadonlyArray2<'_, f32>) -> PyResult<Vec<Knot>> {
    if a.shape()[1] != 2 {
        return Err(value_error("knots must be an array of shape (K, 2) holding (t, s)"));
    }
    if a.is_c_contiguous() {
        return Ok(as_knots(a)?.to_vec());
    }
    Ok(a.as_array().rows().into_iter().map(|r| Knot { t: r[0], s: r[1] }).collect())
}

/// Knots as a `(K, 2)` array, without copying (views hold millions of knots).
pub fn knot_array(py: Python<'_>, v: Vec<Knot>) -> PyResult<Bound<'_, PyArray2<f32>>> {
    let k = v.len();
    let mut v = std::mem::ManuallyDrop::new(v);
    let (ptr, len, cap) = (v.as_mut_ptr(), v.len(), v.capacity());
    // SAFETY: `Knot` is `#[repr(C)] { t: f32, s: f32 }` (asserted above): its buffer has the
    // size and alignment of an f32 buffer twice as long, so ownership passes unchanged.
    let flat = unsafe { Vec::from_raw_parts(ptr as *mut f32, len * 2, cap * 2) };
    flat.into_pyarray(py).reshape([k, 2])
}

/// `[a, b]` pairs as an array of shape `shape` (its last axis 2).
pub fn pair_array<'py>(py: Python<'py>, v: &[[f32; 2]], shape: &[usize]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f32> = v.as_flattened().to_vec();
    Ok(flat.into_pyarray(py).reshape(shape)?.into_any())
}

/// Knots from a store's codes (`pixelray_core::quant::decode_knots`): depth codes `d`
/// (`uint16` or `uint32`) and scalar codes `s` (`uint8` or `uint16`), contiguous, in the order
/// of `counts`; decoded without the GIL.
pub fn knots_of_codes<'py>(
    py: Python<'py>, d: &Bound<'py, PyAny>, s: &Bound<'py, PyAny>, counts: &[u32], quantum: f64, scalar_bits: u32,
) -> PyResult<Vec<Knot>> {
    use crate::error::IntoPy;
    use numpy::PyReadonlyArray1;
    use pixelray_core::quant::decode_knots as dk;
    let (d16, d32) = (d.extract::<PyReadonlyArray1<'py, u16>>(), d.extract::<PyReadonlyArray1<'py, u32>>());
    let (s8, s16) = (s.extract::<PyReadonlyArray1<'py, u8>>(), s.extract::<PyReadonlyArray1<'py, u16>>());
    let bad = || value_error("depth codes must be uint16 or uint32 and scalar codes uint8 or uint16, contiguous");
    let r = match (&d16, &d32, &s8, &s16) {
        (Ok(d), _, Ok(s), _) => {
            let (d, s) = (d.as_slice().map_err(|_| bad())?, s.as_slice().map_err(|_| bad())?);
            crate::threads::detach(py, || dk(d, s, counts, quantum, scalar_bits))
        }
        (Ok(d), _, _, Ok(s)) => {
            let (d, s) = (d.as_slice().map_err(|_| bad())?, s.as_slice().map_err(|_| bad())?);
            crate::threads::detach(py, || dk(d, s, counts, quantum, scalar_bits))
        }
        (_, Ok(d), Ok(s), _) => {
            let (d, s) = (d.as_slice().map_err(|_| bad())?, s.as_slice().map_err(|_| bad())?);
            crate::threads::detach(py, || dk(d, s, counts, quantum, scalar_bits))
        }
        (_, Ok(d), _, Ok(s)) => {
            let (d, s) = (d.as_slice().map_err(|_| bad())?, s.as_slice().map_err(|_| bad())?);
            crate::threads::detach(py, || dk(d, s, counts, quantum, scalar_bits))
        }
        _ => return Err(bad()),
    };
    r.py_err()
}
