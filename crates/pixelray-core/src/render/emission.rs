//! Emission only (seed §8.3.1.1, eq. 14): the glow `rgb · a · density` integrated along the
//! spline with the pre-integrated running integrals (exact for linear segments, eq. 13). The
//! alpha is the largest channel, clamped to 1, so the image composites over black.

use super::{Accumulator, Rgba};
use crate::spline::Knot;
use crate::tf::preint::IntegralTable;

pub(crate) struct Emission<'a> {
    glow: &'a IntegralTable<3>,
    sum: [f64; 3],
}

impl<'a> Emission<'a> {
    pub fn new(glow: &'a IntegralTable<3>) -> Self {
        Emission { glow, sum: [0.0; 3] }
    }
}

impl Accumulator for Emission<'_> {
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let v = self.glow.segment(a.s, b.s, (b.t - a.t) as f64);
        for (acc, x) in self.sum.iter_mut().zip(v) {
            *acc += x;
        }
        true
    }
    fn finish(&mut self) -> Rgba {
        let [r, g, b] = self.sum.map(|x| x as f32);
        [r, g, b, r.max(g).max(b).clamp(0.0, 1.0)]
    }
}
