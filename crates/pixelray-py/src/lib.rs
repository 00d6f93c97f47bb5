//! pixelray._core: thin PyO3 bindings over pixelray-core and pixelray-oracle.
//! One file per core module, each with `register()`; errors map in `error.rs`.

use pyo3::prelude::*;

mod error;
mod offsample;
mod oracle;
mod pri;
mod registry;
mod render;
mod sphere;
mod spline;
mod tf;
mod volume;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    sphere::register(m)?;
    volume::register(m)?;
    pri::register(m)?;
    spline::register(m)?;
    tf::register(m)?;
    render::register(m)?;
    oracle::register(m)?;
    offsample::register(m)?;
    registry::register(m)?;
    Ok(())
}
