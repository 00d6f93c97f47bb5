//! Projections from PRIs on the CPU: the reference the browser shaders are held to
//! (seed ch. 7–8). One file per mode; every mode is an [`Accumulator`] fed by the one
//! per-pixel loop ([`Renderer::render`]).
//!
//! Read in this order: `modes` (the modes, what each reads, the settings and their defaults),
//! `view` (one view sample's PRIs as a renderer reads them), `accumulator` (the per-pixel
//! hooks, the loops over stored or generated knots), `pixel_loop` (the one loop of the spline
//! modes, and its lanes), `renderer` (the tables a TF edit rebuilds, and the dispatch to a
//! mode), `blank` (where a pixel's scalar range alone decides it), `table_points`; then the
//! modes.
//!
//! Output images are row-major RGBA `f32`, premultiplied by alpha; pixels whose ray misses
//! the volume are `(0, 0, 0, 0)`. "Intensity" is the TF's opacity level `a` (as MIP shows it,
//! grey); colour modes use the TF's RGB.
//!
//! | mode | reads | result |
//! |---|---|---|
//! | `mip` | MM | max `a` over `[f_min, f_max]` (eq. 9) |
//! | `mop` | MM | TF colour where that max is reached, tie rule, × the max |
//! | `minip` | MM | min `a` over `[f_min, f_max]` |
//! | `dsmip_simple` | LS (RLS if `d` decreases) | `d(t*) · I`, `I` the spline's max intensity, `t*` its location with the largest weight (eq. 11) |
//! | `dsmip` | LS (RLS if `d` decreases) | `max_t d(t)·T(f(t))` (eq. 12) |
//! | `lmip` | MM + LS (RLS at prominence 0) | first local max of `a` at or above a threshold, front to back (ended by a fall of the prominence below the running peak); the global max otherwise |
//! | `emission` | LS | `Σ ∫ rgb·a·density` (eq. 14) |
//! | `absorption` | LS | black absorber, opacity `1 − exp(−Σ ∫ a·density)` (eq. 15) |
//! | `emission_absorption` | LS | front-to-back emission–absorption; pre-integrated 2D table, exact segments, or a Riemann sum |
//! | `average` | LS | `∫ a dt / (t_out − t_in)` |

mod absorption;
mod accumulator;
mod average;
mod blank;
pub mod depth;
mod dsmip;
mod dsmip_simple;
mod emission;
mod emission_absorption;
mod fast_paths;
mod lmip;
mod minip;
mod mip;
mod mm_tables;
mod modes;
mod mop;
mod pixel_loop;
mod renderer;
mod sample;
mod table_points;
#[cfg(test)]
mod tests;
mod view;

pub use depth::{DepthFunction, DepthSpline};
pub use emission_absorption::composite_spline;

use crate::pri::{knot_offsets, LsPri, MmPri, RlsPri};
use crate::spline::Knot;
use crate::tf::levels::{ClearMask16, LevelMax};
use crate::tf::{RangeMaxTable, TableKind, TieRule, TransferFunction};
use crate::{Error, Result};
use rayon::prelude::*;

pub type Rgba = [f32; 4];

pub(crate) use accumulator::*;
pub(crate) use blank::*;
pub(crate) use fast_paths::FastPaths;
use mm_tables::LevelTable;
pub use modes::*;
use pixel_loop::*;
pub use renderer::*;
pub use sample::ViewSample;
pub(crate) use table_points::*;
pub use view::*;
