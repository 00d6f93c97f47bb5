//! Absorption only (seed §8.3.1.2, eq. 15): the extinction `a · density` integrated along
//! the spline (eq. 13); the pixel is a black absorber of opacity `1 − exp(−τ)`, so over a
//! white background (`I₀ = 1`) it shows `I₀ · exp(−τ)`.

use super::{Accumulator, Rgba};
use crate::spline::Knot;
use crate::tf::preint::IntegralTable;

pub(crate) struct Absorption<'a> {
    ext: &'a IntegralTable<1>,
    tau: f64,
}

impl<'a> Absorption<'a> {
    pub fn new(ext: &'a IntegralTable<1>) -> Self {
        Absorption { ext, tau: 0.0 }
    }
}

impl Accumulator for Absorption<'_> {
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        self.tau += self.ext.segment(a.s, b.s, (b.t - a.t) as f64)[0];
        true
    }
    fn finish(&mut self) -> Rgba {
        [0.0, 0.0, 0.0, (1.0 - (-self.tau).exp()) as f32]
    }
}
