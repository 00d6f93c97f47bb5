//! Average intensity along the ray: `∫ a dt / (t_out − t_in)`, from the running integral of
//! the opacity level (exact for linear segments), as grey.

use super::{
    level_max, opacity, Accumulator, AccumulatorUser, FastPaths, KnotRange, LaneScratch, LevelPixel, Opacity, Renderer, Rgba, Settings,
};
use crate::spline::Knot;
use crate::tf::levels::{level_of, level_scalar};
use crate::tf::levels::{ClearMask16, LevelMax};
use crate::tf::pair_sums::PairSums;
use crate::tf::preint::{coded, IntegralTable};
use crate::tf::RangeMaxTable;

pub(crate) struct Average<'a> {
    a: &'a IntegralTable<1>,
    opacity: Opacity<'a>,
    sum: PairSums<1>,
    len: f64,
    /// On the levels: the segments' coded lengths, summed as they come.
    lens: PairSums<1>,
    first: f64,
    at: Option<(f32, [f64; 1])>,
}

impl<'a> Average<'a> {
    pub fn new(a: &'a IntegralTable<1>, opacity: Opacity<'a>) -> Self {
        Average {
            a,
            opacity,
            sum: PairSums::default(),
            len: 0.0,
            lens: PairSums::default(),
            first: 0.0,
            at: None,
        }
    }
    /// The opacity at a ray's only scalar `s` (on the levels, at its level's).
    fn first_value(&self, s: f32) -> f64 {
        let s = match self.a.levels() {
            Some(m) => level_scalar(level_of(s, m) as u8, m),
            None => s,
        };
        self.a.value(s as f64)[0]
    }
    /// The segments' lengths, on the levels as their length codes give them (what the
    /// integrals there are made of).
    #[inline]
    fn add_lengths(&mut self, k: &[Knot]) {
        if self.a.has_levels() {
            for w in k.windows(2) {
                self.lens.push([coded((w[1].t - w[0].t) as f64)]);
            }
        }
    }
}

/// A ray whose scalars the TF leaves clear averages zero (grey, opaque).
const CLEAR_AVERAGE: Rgba = [0.0, 0.0, 0.0, 1.0];

impl Accumulator for Average<'_> {
    /// No opacity on the pixel's range: a mean of zero, exactly.
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        super::below(mm, knots, 0.0, false, &self.opacity).then_some(CLEAR_AVERAGE)
    }
    /// Off the levels the ray's length is its first knot to its last; on the levels the sum
    /// of its segments' coded lengths, added as they are integrated.
    fn begin(&mut self, _mm: [f32; 2], knots: &[Knot]) {
        if let (Some(k), Some(last)) = (knots.first(), knots.last()) {
            self.first = self.first_value(k.s);
            self.len = (last.t - k.t) as f64;
        }
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        self.a.push_along(a.s, b.s, (b.t - a.t) as f64, &mut self.at, &mut self.sum);
        self.add_lengths(&[a, b]);
        true
    }
    fn run(&mut self, k: &[Knot]) -> bool {
        self.a.sum_along(k, &mut self.at, &mut self.sum);
        self.add_lengths(k);
        true
    }
    /// The mean over the ray's length.
    fn finish(&mut self) -> Rgba {
        let len = if self.a.has_levels() { self.lens.total()[0] } else { self.len };
        let v = if len > 0.0 { self.sum.total()[0] / len } else { self.first } as f32;
        [v, v, v, 1.0]
    }
}

impl FastPaths for Average<'_> {
    fn blank_levels(&self, m: usize) -> Option<(ClearMask16, Rgba)> {
        Some((self.opacity.clear_cells(m)?, CLEAR_AVERAGE))
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        if !self.a.sum_levels(k, levels, &mut self.sum) {
            return self.run(k);
        }
        self.add_lengths(k);
        true
    }
    /// One pixel at a time from its levels and length codes, not its knots.
    fn lanes(&self) -> usize {
        self.a.has_levels() as usize
    }
    fn render_lanes(&self, px: &[LevelPixel<'_>], scratch: &mut LaneScratch, out: &mut [Rgba]) {
        let m = self.a.levels().expect("lanes on levels");
        for (p, o) in px.iter().zip(out) {
            let lv = &p.levels[..p.n];
            let mut acc = Average::new(self.a, self.opacity);
            acc.first = self.a.value(level_scalar(lv[0], m) as f64)[0];
            let on = self
                .a
                .sum_codes(p.levels, p.lengths, p.n, &mut acc.sum, Some(&mut acc.lens), &mut scratch.sums);
            assert!(on, "lanes on levels");
            *o = acc.finish();
        }
    }
}

/// What a TF edit builds for `average`: the running integrals of the opacity along the ray
/// (on few levels, at exactly those levels).
pub(crate) struct Tables {
    integral: IntegralTable<1>,
    level_max: Option<LevelMax>,
}

impl Tables {
    pub(super) fn new(rm: &RangeMaxTable, s: &Settings) -> Self {
        let a = IntegralTable::new(rm.table(), |c, _| [c[3] as f64]);
        let integral = match s.table_levels() {
            Some(l) => a.at_levels_clear(l, rm),
            None => a,
        };
        Tables {
            integral,
            level_max: level_max(s, false, |a, b| rm.max_alpha(a, b)),
        }
    }
    pub(super) fn run<U: AccumulatorUser>(&self, r: &Renderer, user: U) -> U::Out {
        let o = opacity(&self.level_max, &r.rm);
        user.run(false, || Average::new(&self.integral, o))
    }
}
