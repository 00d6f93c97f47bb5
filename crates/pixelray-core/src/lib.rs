//! pixelray-core: the algorithms of the Pixel Ray Image pipeline.
//!
//! Pure computation: no Python, no file or network I/O. Everything the store, the CLI,
//! the bindings and the browser shaders do is defined here once.
//!
//! * [`sphere`]: geodesic view spheres (view-sample directions, coarse to fine).
//! * [`geom`]: vectors and the orthographic view-sample camera ([`geom::ViewCamera`]).
//! * [`volume`]: a normalised scalar volume with trilinear sampling and a min–max block grid.
//! * [`pri`]: the one ray-cast loop and the representations it feeds (MM-PRI, LS-PRI, RLS-PRI).
//! * [`spline`]: linear-spline knots and the simplifiers ([`spline::Simplifier::ALL`]).
//! * [`tf`]: transfer functions and range-max tables.
//! * [`render`]: projections from PRIs, one file per mode ([`render::Mode::ALL`]).
//! * [`lsi`]: layered slab images and MM slabs, warped to views between the samples.
//! * [`ortho3`]: three orthogonal LS-PRIs as a compressed volume, rendered from any view.
//! * [`quant`]: the store's depth codes.
//! * [`registry`]: every name and default the other languages share.

pub mod error;
pub mod geom;
pub mod lanes;
pub mod lsi;
pub mod ortho3;
pub mod pri;
pub mod quant;
pub mod registry;
pub mod render;
pub mod sphere;
pub mod spline;
pub mod tf;
pub mod volume;

pub use error::{Error, Result};

// The unit tests share the integration tests' proptest strategies, which name the crate.
#[cfg(test)]
extern crate self as pixelray_core;
#[cfg(test)]
#[path = "../tests/it/strategies.rs"]
pub(crate) mod testing;
