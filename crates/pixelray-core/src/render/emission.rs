//! Emission only (seed §8.3.1.1, eq. 14): the glow `rgb · a · density` integrated along the
//! spline with the pre-integrated running integrals (exact for linear segments, eq. 13). The
//! alpha is the largest channel, clamped to 1, so the image composites over black.

use super::{
    level_max, opacity, Accumulator, AccumulatorUser, FastPaths, KnotRange, LaneScratch, LevelPixel, Opacity, Renderer, Rgba, Settings,
};
use crate::spline::Knot;
use crate::tf::levels::{ClearMask16, LevelMax};
use crate::tf::pair_sums::PairSums;
use crate::tf::preint::IntegralTable;
use crate::tf::RangeMaxTable;

pub(crate) struct Emission<'a> {
    glow: &'a IntegralTable<3>,
    opacity: Opacity<'a>,
    sum: PairSums<3>,
    at: Option<(f32, [f64; 3])>,
}

impl<'a> Emission<'a> {
    pub fn new(glow: &'a IntegralTable<3>, opacity: Opacity<'a>) -> Self {
        Emission {
            glow,
            opacity,
            sum: PairSums::default(),
            at: None,
        }
    }
}

impl Accumulator for Emission<'_> {
    /// No opacity on the pixel's range: no glow, exactly.
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        super::below(mm, knots, 0.0, false, &self.opacity).then_some([0.0; 4])
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        self.glow.push_along(a.s, b.s, (b.t - a.t) as f64, &mut self.at, &mut self.sum);
        true
    }
    fn run(&mut self, k: &[Knot]) -> bool {
        self.glow.sum_along(k, &mut self.at, &mut self.sum);
        true
    }
    fn finish(&mut self) -> Rgba {
        let [r, g, b] = self.sum.total().map(|x| x as f32);
        [r, g, b, r.max(g).max(b).clamp(0.0, 1.0)]
    }
}

impl FastPaths for Emission<'_> {
    fn blank_levels(&self, m: usize) -> Option<(ClearMask16, Rgba)> {
        Some((self.opacity.clear_cells(m)?, [0.0; 4]))
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        self.glow.sum_levels(k, levels, &mut self.sum) || self.run(k)
    }
    /// A pixel of under two knots glows nothing, nor does one on a clear range.
    fn clear_levels(&self) -> Option<ClearMask16> {
        self.opacity.clear_cells(self.opacity.levels()?)
    }
    /// One pixel at a time from its levels and length codes, not its knots.
    fn lanes(&self) -> usize {
        self.glow.has_levels() as usize
    }
    fn render_lanes(&self, px: &[LevelPixel<'_>], scratch: &mut LaneScratch, out: &mut [Rgba]) {
        for (p, o) in px.iter().zip(out) {
            let mut acc = Emission::new(self.glow, self.opacity);
            let on = self.glow.sum_codes(p.levels, p.lengths, p.n, &mut acc.sum, None, &mut scratch.sums);
            assert!(on, "lanes on levels");
            *o = acc.finish();
        }
    }
}

/// What a TF edit builds for `emission`: the running integrals of the glow (on few levels,
/// at exactly those levels) and every level pair's largest opacity.
pub(crate) struct Tables {
    glow: IntegralTable<3>,
    level_max: Option<LevelMax>,
}

impl Tables {
    pub(super) fn new(rm: &RangeMaxTable, s: &Settings) -> Self {
        let glow = IntegralTable::new(rm.table(), |c, d| {
            [
                c[0] as f64 * c[3] as f64 * d,
                c[1] as f64 * c[3] as f64 * d,
                c[2] as f64 * c[3] as f64 * d,
            ]
        });
        let glow = match s.table_levels() {
            Some(l) => glow.at_levels_clear(l, rm),
            None => glow,
        };
        Tables {
            glow,
            level_max: level_max(s, false, |a, b| rm.max_alpha(a, b)),
        }
    }
    pub(super) fn run<U: AccumulatorUser>(&self, r: &Renderer, user: U) -> U::Out {
        let o = opacity(&self.level_max, &r.rm);
        user.run(false, || Emission::new(&self.glow, o))
    }
}
