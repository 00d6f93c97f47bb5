//! Simple depth-shaded MIP (seed §8.2.1, eq. 11): `d(t*) · I`, with `I` the largest intensity
//! on the spline and `t*` the place where it is reached that has the largest weight.
//!
//! Two passes: the first takes `I = T_max(min, max)` over the spline's own scalar range (the
//! seed reads the MM-PRI here; with an ε-simplified spline the MM-PRI's exact extrema need not
//! lie on the spline, so the spline's range is the consistent one). The second walks the
//! segments; a segment whose range-max is below `I` is skipped, otherwise every place on it
//! where the table reaches `I` (entries, ends, and plateaus between them) is weighted. With a
//! decreasing `d` the first such segment decides and the walk stops. Only the entries where
//! the opacity turns are visited: an entry that reaches `I` (the largest value) is one, or
//! lies inside a plateau at `I` whose ends are, and between two visited entries at `I` the
//! opacity is monotone, so constant: the plateau is weighted whole.

use super::{
    alpha_turns, level_max, opacity, table_points_among, Accumulator, AccumulatorUser, DepthSpline, FastPaths, KnotRange, Opacity,
    Renderer, Rgba, Settings,
};
use crate::spline::Knot;
use crate::tf::levels::{level_range17, ClearMask16, LevelMax};
use crate::tf::RangeMaxTable;

pub(crate) struct DsmipSimple<'a> {
    rm: &'a RangeMaxTable,
    /// The range max of the opacity (on the levels, without a query).
    op: Opacity<'a>,
    /// The table entries where the opacity turns.
    turns: &'a [u32],
    d: &'a DepthSpline,
    inv_diam: f32,
    global: f32,
    best_w: f32,
    found: bool,
}

impl<'a> DsmipSimple<'a> {
    pub fn new(rm: &'a RangeMaxTable, op: Opacity<'a>, turns: &'a [u32], d: &'a DepthSpline, diameter: f64) -> Self {
        DsmipSimple {
            rm,
            op,
            turns,
            d,
            inv_diam: (1.0 / diameter) as f32,
            global: 0.0,
            best_w: 0.0,
            found: false,
        }
    }
}

impl Accumulator for DsmipSimple<'_> {
    /// No intensity on the pixel's range: black.
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        super::below(mm, knots, 0.0, false, &self.op).then_some([0.0, 0.0, 0.0, 1.0])
    }
    fn begin(&mut self, _mm: [f32; 2], knots: &[Knot]) {
        let [lo, hi] = crate::pri::mm::min_max(knots);
        if lo <= hi {
            self.global = self.op.max_alpha(lo, hi);
        }
        if knots.len() == 1 {
            self.best_w = self.d.eval(knots[0].t * self.inv_diam);
            self.found = true;
        }
        self.first_knot(knots);
    }
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        if self.found && self.d.decreasing {
            return false;
        }
        if self.global <= 0.0 || self.op.max_alpha(a.s, b.s) < self.global {
            return true;
        }
        let (g, d, k) = (self.global, self.d, self.inv_diam);
        let mut prev_hit: Option<f32> = None;
        let mut w = f32::NEG_INFINITY;
        table_points_among(self.rm.table(), Some(self.turns), a, b, |t, _s, c| {
            if c[3] >= g {
                w = w.max(d.eval(t * k));
                if let Some(tp) = prev_hit {
                    w = w.max(d.max_on(tp * k, t * k));
                }
                prev_hit = Some(t);
            } else {
                prev_hit = None;
            }
            true
        });
        if w > f32::NEG_INFINITY {
            self.best_w = if self.found { self.best_w.max(w) } else { w };
            self.found = true;
            if d.decreasing {
                return false;
            }
        }
        true
    }
    fn finish(&mut self) -> Rgba {
        let v = if self.found { self.global * self.best_w } else { 0.0 };
        [v, v, v, 1.0]
    }
}

impl FastPaths for DsmipSimple<'_> {
    fn blank_levels(&self, m: usize) -> Option<(ClearMask16, Rgba)> {
        Some((self.op.clear_cells(m)?, [0.0, 0.0, 0.0, 1.0]))
    }
    /// The spline's range max from its level range (what [`Self::begin`] finds on the knots).
    fn begin_levels(&mut self, mm: [f32; 2], knots: &[Knot], range: [u8; 2], m: usize) {
        match self.op {
            Opacity::Levels(lm) if lm.levels() == m && range[0] <= range[1] && knots.len() > 1 => {
                self.global = lm.max(range[0], range[1]);
                // The global maximum is the snapped spline's: so is where it is reached.
                self.first_knot(&[snap(knots[0], m)]);
            }
            _ => self.begin(mm, knots),
        }
    }
    fn segment_levels(&mut self, a: Knot, b: Knot, la: u8, lb: u8) -> bool {
        if self.found && self.d.decreasing {
            return false;
        }
        if let Opacity::Levels(lm) = self.op {
            if self.global <= 0.0 || lm.max(la, lb) < self.global {
                return true;
            }
            return self.segment(on_level(a, la, lm.levels()), on_level(b, lb, lm.levels()));
        }
        self.segment(a, b)
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        k.windows(2)
            .zip(levels.windows(2))
            .all(|(w, l)| self.segment_levels(w[0], w[1], l[0], l[1]))
    }
    /// On the RLS runs: [`Self::segment_levels`] on each segment (a gap changes nothing), in
    /// a loop over the bytes that reads a segment's knots only where its range max reaches
    /// the spline's largest intensity.
    fn runs_levels(&mut self, knots: &[Knot], starts: &[u8], levels: &[u8], _exact: bool) -> bool {
        let Opacity::Levels(lm) = self.op else {
            return (1..knots.len()).all(|i| starts[i] != 0 || self.segment_levels(knots[i - 1], knots[i], levels[i - 1], levels[i]));
        };
        if self.found && self.d.decreasing {
            return false;
        }
        let g = self.global;
        if g <= 0.0 {
            return true;
        }
        let n = knots.len().min(starts.len()).min(levels.len());
        let mut i = 1;
        while i < n {
            // Sixteen segments whose levels' range max is below it are passed over at once:
            // each one's range max is at most that.
            if i + 16 <= n {
                let (lo, hi) = level_range17(levels[i - 1..i + 16].try_into().expect("17 levels"));
                if lm.max(lo, hi) < g {
                    i += 16;
                    continue;
                }
            }
            for i in i..(i + 16).min(n) {
                let (la, lb) = (levels[i - 1], levels[i]);
                let m = lm.levels();
                if starts[i] == 0 && lm.max(la, lb) >= g && !self.segment(on_level(knots[i - 1], la, m), on_level(knots[i], lb, m)) {
                    return false;
                }
            }
            i += 16;
        }
        true
    }
}

/// Knot `q` with its scalar on its level `l` of `m` (the same knot where it is exactly on
/// it): on the levels the global maximum is the snapped spline's (16-bit stores), and the
/// search for where it is reached must read the same scalars.
#[inline(always)]
fn on_level(q: Knot, l: u8, m: usize) -> Knot {
    Knot {
        t: q.t,
        s: crate::tf::levels::level_scalar(l, m),
    }
}

/// [`on_level`] at the knot's nearest level.
#[inline]
fn snap(q: Knot, m: usize) -> Knot {
    on_level(q, crate::tf::levels::level_of(q.s, m) as u8, m)
}

impl DsmipSimple<'_> {
    /// Where the first knot reaches the spline's largest intensity, it is a place of the
    /// result (with a decreasing `d`, the place): on the RLS-PRI it can stand alone (the
    /// segment behind it repeats its scalar and is dropped), where no segment would weigh it.
    fn first_knot(&mut self, knots: &[Knot]) {
        if let Some(q) = knots.first() {
            if self.global > 0.0 && self.rm.table().sample(q.s)[3] >= self.global {
                let w = self.d.eval(q.t * self.inv_diam);
                self.best_w = if self.found { self.best_w.max(w) } else { w };
                self.found = true;
            }
        }
    }
}

/// What a TF edit builds for `dsmip_simple`: the entries where the opacity turns, and on few
/// levels every level pair's largest opacity.
pub(crate) struct Tables {
    turns: Vec<u32>,
    level_max: Option<LevelMax>,
}

impl Tables {
    pub(super) fn new(rm: &RangeMaxTable, s: &Settings) -> Self {
        let level_max = level_max(s, true, |a, b| rm.max_alpha(a, b));
        Tables {
            turns: alpha_turns(rm.table()),
            level_max,
        }
    }
    pub(super) fn run<U: AccumulatorUser>(&self, r: &Renderer, diameter: f64, user: U) -> U::Out {
        let o = opacity(&self.level_max, &r.rm);
        user.run(true, || DsmipSimple::new(&r.rm, o, &self.turns, &r.depth, diameter))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{alpha_turns, DepthFunction};
    use super::*;
    use crate::tf::TieRule;

    fn walk(rm: &RangeMaxTable, among: &[u32], d: &DepthSpline, k: &[Knot]) -> f32 {
        let mut acc = DsmipSimple::new(rm, Opacity::Query(rm), among, d, 250.0);
        acc.begin([0.0, 1.0], k);
        for w in k.windows(2) {
            if !acc.segment(w[0], w[1]) {
                break;
            }
        }
        acc.finish()[0]
    }

    #[test]
    fn visiting_only_the_opacity_turns_gives_the_walk_over_every_entry() {
        let depths = [
            DepthFunction::Ramp { near: 1.0, far: 0.2 },
            DepthFunction::Spline(vec![(0.0, 0.3), (0.3, 1.0), (0.5, 0.2), (1.0, 0.9)]),
        ];
        crate::testing::check(300, (crate::testing::table(256..257), crate::testing::ray()), |(table, ray)| {
            let rm = RangeMaxTable::sparse(table, TieRule::Smaller);
            let turns = alpha_turns(rm.table());
            let every: Vec<u32> = (1..255).collect();
            for dep in &depths {
                let d = DepthSpline::new(dep);
                let (a, b) = (walk(&rm, &turns, &d, &ray), walk(&rm, &every, &d, &ray));
                proptest::prop_assert!((a - b).abs() <= 1e-6, "{:?}: {} vs {}", dep, a, b);
            }
            Ok(())
        });
    }

    #[test]
    fn a_first_knot_alone_on_the_rls_pri_is_weighed() {
        use crate::tf::{TfPoint, TransferFunction};
        let pt = |s: f32, a: f32| TfPoint {
            s,
            rgba: [1.0, 1.0, 1.0, a],
        };
        let tf = TransferFunction::new(vec![pt(0.0, 0.0), pt(1.0, 0.9)], 1.0).unwrap();
        let rm = RangeMaxTable::sparse(tf.table(256).unwrap(), TieRule::Smaller);
        let turns = alpha_turns(rm.table());
        let d = DepthSpline::new(&DepthFunction::default());
        let kn = |t: f32, s: f32| Knot { t, s };
        // Entering at the top scalar on a flat stretch: the LS-PRI's first segment is flat,
        // the RLS-PRI keeps the first knot alone and drops the stretch.
        let ls = [kn(10.0, 1.0), kn(30.0, 1.0), kn(31.0, 0.8), kn(33.0, 0.4)];
        let rls_tail = &ls[1..];
        let mut acc = DsmipSimple::new(&rm, Opacity::Query(&rm), &turns, &d, 250.0);
        acc.begin([0.4, 1.0], &ls);
        // The runs after the gap: the segments from the second knot on.
        for w in rls_tail.windows(2) {
            if !acc.segment(w[0], w[1]) {
                break;
            }
        }
        let want = 0.9 * d.eval(10.0 / 250.0);
        let (rls, ls_walk) = (acc.finish()[0], walk(&rm, &turns, &d, &ls));
        assert!((ls_walk - want).abs() < 1e-6, "LS-PRI {ls_walk} vs {want}");
        assert!((rls - want).abs() < 1e-6, "RLS-PRI {rls} vs {want}");
    }
}
