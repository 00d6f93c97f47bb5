//! pixelray._core: thin PyO3 bindings over pixelray-core and pixelray-oracle.
//! One file per core module, each with `register()`; errors map in `error.rs`.
// The functions mirror Python keyword APIs, which take many arguments.
#![allow(clippy::too_many_arguments)]

use pyo3::prelude::*;

mod codec;
mod convert;
mod error;
mod offsample;
mod oracle;
mod pri;
mod registry;
mod render;
mod sphere;
mod spline;
mod tf;
mod threads;
mod volume;

/// The vector instructions the core's loops use here (`scalar`, `avx2` or `avx512`): this
/// CPU's widest, capped by `PIXELRAY_SIMD` when it is set.
#[pyfunction]
fn simd() -> &'static str {
    pixelray_core::lanes::Simd::detect().name()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    threads::init();
    // `PIXELRAY_SIMD=scalar|avx2|avx512` forces a narrower path (every path equals the scalar
    // reference; this runs each on a CPU that has a wider one).
    if let Ok(v) = std::env::var("PIXELRAY_SIMD") {
        let level =
            pixelray_core::lanes::Simd::parse(&v).map_err(|e| pyo3::exceptions::PyImportError::new_err(format!("PIXELRAY_SIMD: {e}")))?;
        pixelray_core::lanes::limit(level);
    }
    m.add_function(wrap_pyfunction!(simd, m)?)?;
    sphere::register(m)?;
    volume::register(m)?;
    pri::register(m)?;
    spline::register(m)?;
    tf::register(m)?;
    render::register(m)?;
    oracle::register(m)?;
    offsample::register(m)?;
    registry::register(m)?;
    codec::register(m)?;
    Ok(())
}
