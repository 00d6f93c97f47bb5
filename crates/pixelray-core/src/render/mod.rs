//! Projections from PRIs on the CPU: the reference the browser shaders are held to.
//!
//! Output images are row-major RGBA `f32`, premultiplied by alpha; pixels whose ray misses
//! the volume are `(0, 0, 0, 0)`.
//!
//! * `mip`: max opacity level of the TF over the pixel's `[min, max]` (MM-PRI), as grey.
//! * `mop`: the TF colour where that maximum is reached (tie rule), times the maximum.
//! * `emission_absorption`: front-to-back emission–absorption along the LS-PRI spline.

mod emission_absorption;
mod mip;
mod mop;

pub use emission_absorption::{composite_spline, emission_absorption};
pub use mip::mip;
pub use mop::mop;

use crate::{Error, Result};

/// Projection modes, with the same strings in Rust, Python, JSON and TypeScript.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    Mip,
    Mop,
    EmissionAbsorption,
}

impl Mode {
    pub const ALL: [Mode; 3] = [Mode::Mip, Mode::Mop, Mode::EmissionAbsorption];
    pub fn name(self) -> &'static str {
        match self {
            Mode::Mip => "mip",
            Mode::Mop => "mop",
            Mode::EmissionAbsorption => "emission_absorption",
        }
    }
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL.iter().copied().find(|m| m.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|m| m.name()).collect();
            Error::InvalidParameter(format!("unknown mode '{s}' (expected one of {})", names.join(", ")))
        })
    }
    /// Whether the mode reads the MM-PRI (otherwise the LS-PRI).
    pub fn uses_mm(self) -> bool {
        matches!(self, Mode::Mip | Mode::Mop)
    }
}

pub type Rgba = [f32; 4];

/// The MM-mode loop: `f(min, max)` for every pixel that hits the volume, transparent black
/// elsewhere.
pub(crate) fn per_mm_pixel(mm: &crate::pri::MmPri, f: impl Fn(f32, f32) -> Rgba + Sync) -> Vec<Rgba> {
    use rayon::prelude::*;
    mm.values
        .par_iter()
        .map(|&v| {
            if crate::pri::MmPri::is_empty_pixel(v) {
                [0.0; 4]
            } else {
                f(v[0], v[1])
            }
        })
        .collect()
}
