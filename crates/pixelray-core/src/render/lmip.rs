//! Local MIP (seed §8.2.3): front to back, the first local maximum of the intensity at or
//! above a threshold; the global maximum (from the MM-PRI) when the intensity never reaches
//! the threshold.
//!
//! Once the intensity reaches the threshold, the walk follows it and keeps its running peak;
//! the search ends where the intensity has fallen by the *prominence* δ below that peak (or
//! the ray ends), and the peak is the result. With δ = 0 this is the seed's literal rule:
//! the first step that does not rise ends it (a plateau too). A δ > 0 makes the mode
//! well-posed on real data: along a trilinear ray every cell may add a wiggle of a fraction
//! of a grey level, which the literal rule takes for "the" local maximum (the oracle at a
//! 0.02-voxel step finds one on a few per cent of CT rays), while no ε-spline can hold such
//! wiggles. Along a segment the table is linear between entries, so the points to look at
//! are the entries the segment crosses and its end. With a prominence, of those only the
//! ones where the opacity turns matter (between them it is monotone: a rise only moves the
//! peak to its end, a fall is deepest at its end), so the walk visits those alone; at
//! prominence 0 a step that rounds to no rise (a segment's end between two entries a float
//! step apart) ends the search, so that walk visits every entry.
//!
//! With δ = 0 the RLS-PRI gives the same image: every scalar met before has an intensity at
//! most the current peak, so a dropped ray part would have stopped the search at once, which
//! is what a gap between runs does. With δ > 0 a dropped part may dip by less than δ and let
//! the search go on, so the renderer reads the LS-PRI then.

use super::{
    alpha_turns, level_max, opacity, table_points_among, Accumulator, AccumulatorUser, FastPaths, KnotRange, Opacity, Renderer, Rgba,
    Settings,
};
use crate::spline::Knot;
use crate::tf::levels::{level_scalar, LevelMax, LevelsReaching};
use crate::tf::RangeMaxTable;

pub(crate) struct Lmip<'a> {
    rm: &'a RangeMaxTable,
    /// The range max of the opacity (on the levels, without a query).
    op: Opacity<'a>,
    /// The table entries where the opacity turns.
    turns: &'a [u32],
    /// On the levels: which level pairs reach the threshold (the same test as `op`'s).
    reach: Option<&'a LevelsReaching>,
    thr: f32,
    prominence: f32,
    above: bool,
    peak: f32,
    done: bool,
    feed_first: bool,
    mm: [f32; 2],
}

impl<'a> Lmip<'a> {
    pub fn new(
        rm: &'a RangeMaxTable,
        op: Opacity<'a>,
        reach: Option<&'a LevelsReaching>,
        turns: &'a [u32],
        thr: f32,
        prominence: f32,
    ) -> Self {
        Lmip {
            rm,
            op,
            turns,
            reach,
            thr,
            prominence,
            above: false,
            peak: 0.0,
            done: false,
            feed_first: false,
            mm: [0.0, 0.0],
        }
    }
    /// Feed one intensity; `false` once the local maximum is found.
    #[inline]
    fn feed(&mut self, v: f32) -> bool {
        if self.above {
            if v > self.peak {
                self.peak = v;
                true
            } else if self.peak - v >= self.prominence {
                self.done = true;
                false
            } else {
                true
            }
        } else {
            if v >= self.thr {
                self.above = true;
                self.peak = v;
            }
            true
        }
    }
}

impl Lmip<'_> {
    /// The segments of one run on its knots' byte levels, `s(i)` knot `i`'s scalar: those
    /// below the threshold are passed over on their levels alone (what [`Self::scalars`]
    /// would do with each: its start is not fed, nothing else changes).
    #[inline]
    fn walk_levels(&mut self, levels: &[u8], s: impl Fn(usize) -> f32) -> bool {
        let Some(r) = self.reach else {
            return (1..levels.len()).all(|i| self.scalars(s(i - 1), s(i)));
        };
        let n = levels.len();
        let mut i = 1;
        while i < n {
            if !self.above {
                match levels[i - 1..n].windows(2).position(|w| r.reaches(w[0], w[1])) {
                    Some(0) => {}
                    Some(skip) => {
                        self.feed_first = false;
                        i += skip;
                    }
                    None => {
                        self.feed_first = false;
                        break;
                    }
                }
            }
            if !self.scalars(s(i - 1), s(i)) {
                return false;
            }
            i += 1;
        }
        true
    }
    /// A segment from scalar `sa` to `sb`, front to back: lmip reads only the intensity along
    /// it, which depends on the scalars alone (the depths do not enter).
    #[inline]
    fn scalars(&mut self, sa: f32, sb: f32) -> bool {
        let mut first = !std::mem::take(&mut self.feed_first);
        if !self.above && self.op.max_alpha(sa, sb) < self.thr {
            return true;
        }
        let (a, b) = (Knot { t: 0.0, s: sa }, Knot { t: 1.0, s: sb });
        let table = self.rm.table();
        let mut go = true;
        // At prominence 0 a step that rounds to no rise ends the search, which a walk over
        // the turns alone would not see: that literal rule visits every entry.
        let among = (self.prominence > 0.0).then_some(self.turns);
        table_points_among(table, among, a, b, |_t, _s, c| {
            if first {
                first = false; // the previous segment's end, already fed
                return true;
            }
            go = self.feed(c[3]);
            go
        });
        go
    }
}

impl Accumulator for Lmip<'_> {
    /// Nothing on the knots' range reaches the threshold: the global maximum (of the MM-PRI).
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        if !super::below(mm, knots, self.thr, true, &self.op) {
            return None;
        }
        let g = self.op.max_alpha(mm[0], mm[1]);
        Some([g, g, g, 1.0])
    }
    /// The first knot's intensity is fed by the first segment that is not passed over (a
    /// passed-over segment's intensities are all below the threshold: feeding them changes
    /// nothing), so the knots are first read there, not here.
    fn begin(&mut self, mm: [f32; 2], knots: &[Knot]) {
        self.mm = mm;
        match knots {
            [k] => {
                let v = self.rm.table().sample(k.s)[3];
                self.feed(v);
            }
            _ => self.feed_first = true,
        }
    }
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        self.scalars(a.s, b.s)
    }
    fn gap(&mut self) -> bool {
        if self.above {
            self.done = true;
            return false;
        }
        self.feed_first = true;
        true
    }
    fn finish(&mut self) -> Rgba {
        let v = if self.above || self.done {
            self.peak
        } else if self.mm[0] <= self.mm[1] {
            self.op.max_alpha(self.mm[0], self.mm[1])
        } else {
            self.peak
        };
        [v, v, v, 1.0]
    }
}

impl FastPaths for Lmip<'_> {
    /// The scalars from the levels, as [`Self::run_exact_levels`]: off the levels (16-bit
    /// stores) the render is that of the spline on its levels, as in every other mode.
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        self.run_exact_levels(k, levels)
    }
    /// The scalars from the levels: the knots are not read at all. Below the threshold, a
    /// segment is passed over on its levels' range max (the value [`Self::segment`] tests).
    fn run_exact_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        let m = self.op.levels().unwrap_or(0);
        if m < 2 || levels.len() != k.len() {
            return self.run(k);
        }
        self.walk_levels(levels, |i| level_scalar(levels[i], m))
    }
    fn segment_levels(&mut self, a: Knot, b: Knot, la: u8, lb: u8) -> bool {
        if let Some(r) = self.reach {
            if !self.above && !r.reaches(la, lb) {
                self.feed_first = false;
                return true;
            }
        }
        match self.op.levels() {
            Some(m) => self.scalars(level_scalar(la, m), level_scalar(lb, m)),
            None => self.segment(a, b),
        }
    }
}

/// What a TF edit builds for `lmip`: the entries where the opacity turns, and on few levels
/// every level pair's largest opacity and which pairs reach the threshold.
pub(crate) struct Tables {
    turns: Vec<u32>,
    level_max: Option<LevelMax>,
    level_reach: Option<LevelsReaching>,
}

impl Tables {
    pub(super) fn new(rm: &RangeMaxTable, s: &Settings) -> Self {
        let level_max = level_max(s, true, |a, b| rm.max_alpha(a, b));
        let level_reach = level_max.as_ref().map(|l| LevelsReaching::new(l, s.lmip_threshold));
        Tables {
            turns: alpha_turns(rm.table()),
            level_max,
            level_reach,
        }
    }
    pub(super) fn run<U: AccumulatorUser>(&self, r: &Renderer, user: U) -> U::Out {
        let (o, s) = (opacity(&self.level_max, &r.rm), &r.settings);
        let reach = self.level_reach.as_ref();
        user.run(true, || {
            Lmip::new(&r.rm, o, reach, &self.turns, s.lmip_threshold, s.lmip_prominence)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::alpha_turns;
    use super::*;
    use crate::tf::{TfPoint, TieRule, TransferFunction};

    /// lmip of one spline (one run) under `rm`, visiting the entries of `among`.
    fn walk(rm: &RangeMaxTable, among: &[u32], k: &[Knot], thr: f32, prominence: f32) -> f32 {
        let lo = k.iter().map(|k| k.s).fold(1.0, f32::min);
        let hi = k.iter().map(|k| k.s).fold(0.0, f32::max);
        let mut acc = Lmip::new(rm, Opacity::Query(rm), None, among, thr, prominence);
        acc.begin([lo, hi], k);
        for w in k.windows(2) {
            if !acc.segment(w[0], w[1]) {
                break;
            }
        }
        acc.finish()[0]
    }

    /// Under a grey ramp (intensity = scalar).
    fn lmip(knots: &[(f32, f32)], thr: f32, prominence: f32) -> f32 {
        let p = |s: f32| TfPoint { s, rgba: [s, s, s, s] };
        let table = TransferFunction::new(vec![p(0.0), p(1.0)], 1.0).unwrap().table(1024).unwrap();
        let rm = RangeMaxTable::sparse(table, TieRule::Smaller);
        let turns = alpha_turns(rm.table());
        let k: Vec<Knot> = knots.iter().map(|&(t, s)| Knot { t, s }).collect();
        walk(&rm, &turns, &k, thr, prominence)
    }

    #[test]
    fn the_prominence_decides_which_local_maximum_ends_the_search() {
        // Up to 0.5, a dip of 0.01, on to 0.8, down by 0.7, up to 0.95.
        let ray = [(0.0, 0.1), (1.0, 0.5), (1.5, 0.49), (2.0, 0.8), (3.0, 0.1), (4.0, 0.95)];
        let near = |a: f32, b: f32| (a - b).abs() < 2e-3;
        // The literal rule stops at the first step that does not rise.
        assert!(near(lmip(&ray, 0.3, 0.0), 0.5));
        // A dip smaller than the prominence does not end it; the fall of 0.7 does.
        assert!(near(lmip(&ray, 0.3, 0.02), 0.8));
        assert!(near(lmip(&ray, 0.3, 0.7), 0.8));
        // A prominence no fall reaches: the running peak at the ray's end.
        assert!(near(lmip(&ray, 0.3, 0.75), 0.95));
        // A threshold above the first peaks: the later one; none reached: the global maximum.
        assert!(near(lmip(&ray, 0.85, 0.02), 0.95));
        assert!(near(lmip(&ray, 0.97, 0.02), 0.95));
    }

    #[test]
    fn visiting_only_the_opacity_turns_gives_the_walk_over_every_entry() {
        crate::testing::check(300, (crate::testing::table(256..257), crate::testing::ray()), |(table, ray)| {
            let rm = RangeMaxTable::sparse(table, TieRule::Smaller);
            let turns = alpha_turns(rm.table());
            let every: Vec<u32> = (1..255).collect();
            for thr in [0.0f32, 0.2, 0.5] {
                for prom in [0.0f32, 0.02, 0.3] {
                    let (a, b) = (walk(&rm, &turns, &ray, thr, prom), walk(&rm, &every, &ray, thr, prom));
                    proptest::prop_assert_eq!(a, b, "thr {} prominence {}", thr, prom);
                }
            }
            Ok(())
        });
    }
}
