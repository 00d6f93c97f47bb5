//! Absorption only (seed §8.3.1.2, eq. 15): the extinction `a · density` integrated along
//! the spline (eq. 13); the pixel is a black absorber of opacity `1 − exp(−τ)`, so over a
//! white background (`I₀ = 1`) it shows `I₀ · exp(−τ)`.

use super::{
    level_max, opacity, Accumulator, AccumulatorUser, FastPaths, KnotRange, LaneScratch, LevelPixel, Opacity, Renderer, Rgba, Settings,
};
use crate::spline::Knot;
use crate::tf::levels::{ClearMask16, LevelMax};
use crate::tf::pair_sums::PairSums;
use crate::tf::preint::IntegralTable;
use crate::tf::RangeMaxTable;

pub(crate) struct Absorption<'a> {
    ext: &'a IntegralTable<1>,
    opacity: Opacity<'a>,
    tau: PairSums<1>,
    at: Option<(f32, [f64; 1])>,
}

impl<'a> Absorption<'a> {
    pub fn new(ext: &'a IntegralTable<1>, opacity: Opacity<'a>) -> Self {
        Absorption {
            ext,
            opacity,
            tau: PairSums::default(),
            at: None,
        }
    }
}

impl Accumulator for Absorption<'_> {
    /// No extinction on the pixel's range: τ = 0 exactly.
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        super::below(mm, knots, 0.0, false, &self.opacity).then_some([0.0; 4])
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        self.ext.push_along(a.s, b.s, (b.t - a.t) as f64, &mut self.at, &mut self.tau);
        true
    }
    fn run(&mut self, k: &[Knot]) -> bool {
        self.ext.sum_along(k, &mut self.at, &mut self.tau);
        true
    }
    fn finish(&mut self) -> Rgba {
        [0.0, 0.0, 0.0, (1.0 - (-self.tau.total()[0]).exp()) as f32]
    }
}

impl FastPaths for Absorption<'_> {
    fn blank_levels(&self, m: usize) -> Option<(ClearMask16, Rgba)> {
        Some((self.opacity.clear_cells(m)?, [0.0; 4]))
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        self.ext.sum_levels(k, levels, &mut self.tau) || self.run(k)
    }
    /// A pixel of under two knots absorbs nothing, nor does one on a clear range.
    fn clear_levels(&self) -> Option<ClearMask16> {
        self.opacity.clear_cells(self.opacity.levels()?)
    }
    /// One pixel at a time from its levels and length codes, not its knots.
    fn lanes(&self) -> usize {
        self.ext.has_levels() as usize
    }
    fn render_lanes(&self, px: &[LevelPixel<'_>], scratch: &mut LaneScratch, out: &mut [Rgba]) {
        for (p, o) in px.iter().zip(out) {
            let mut acc = Absorption::new(self.ext, self.opacity);
            let on = self.ext.sum_codes(p.levels, p.lengths, p.n, &mut acc.tau, None, &mut scratch.sums);
            assert!(on, "lanes on levels");
            *o = acc.finish();
        }
    }
}

/// What a TF edit builds for `absorption`: the running integrals of the extinction (on few
/// levels, at exactly those levels) and every level pair's largest opacity.
pub(crate) struct Tables {
    extinction: IntegralTable<1>,
    level_max: Option<LevelMax>,
}

impl Tables {
    pub(super) fn new(rm: &RangeMaxTable, s: &Settings) -> Self {
        let ext = IntegralTable::new(rm.table(), |c, d| [c[3] as f64 * d]);
        let extinction = match s.table_levels() {
            Some(l) => ext.at_levels_clear(l, rm),
            None => ext,
        };
        Tables {
            extinction,
            level_max: level_max(s, false, |a, b| rm.max_alpha(a, b)),
        }
    }
    pub(super) fn run<U: AccumulatorUser>(&self, r: &Renderer, user: U) -> U::Out {
        let o = opacity(&self.level_max, &r.rm);
        user.run(false, || Absorption::new(&self.extinction, o))
    }
}
