//! Depth-shaded MIP (seed §8.2.2, eq. 12): `max_t d(t) · T(f(t))` with `d` a linear spline.
//!
//! Each segment is cut at the depth function's knots. On the pieces:
//! * `T_const` ([`Dsmip::table`], §8.2.2.1): the product is evaluated where the piece crosses
//!   table entries and at its ends (*getmax*), from the end with the larger weight, skipping
//!   products whose intensity is not above the largest seen so far;
//! * `T_lin` ([`Dsmip::knots`], §8.2.2.2): the piece is also cut where it crosses TF knots,
//!   so `T` and `d` are both linear and the product is a parabola whose maximum is at an end
//!   or at its vertex (Fig. 15–16). This is exact.
//!
//! A segment whose range-max times the largest weight on it cannot beat the best is skipped;
//! with a decreasing `d` the walk stops once `T_max` of the whole spline times the weight at
//! the current depth cannot beat it.

use super::{
    level_max, table_points, Accumulator, AccumulatorUser, DepthSpline, FastPaths, KnotRange, Opacity, Renderer, Rgba, Settings, TfForm,
};
use crate::spline::Knot;
use crate::tf::levels::{level_range17, set16, ClearMask16, LevelMax};
use crate::tf::{RangeMaxTable, SplineRangeMax, TfPoint, TransferFunction};

enum Tf<'a> {
    Table(&'a RangeMaxTable),
    Knots(&'a SplineRangeMax),
}

pub(crate) struct Dsmip<'a> {
    tf: Tf<'a>,
    /// On the levels: the same range max as `tf`'s, without a query.
    levels: Option<Opacity<'a>>,
    /// `T_lin` on exact levels: the ends' opacities and the TF knots between, per level.
    lin_levels: Option<&'a LinLevels>,
    d: &'a DepthSpline,
    inv_diam: f32,
    global: f32,
    best: f32,
}

impl<'a> Dsmip<'a> {
    pub fn table(rm: &'a RangeMaxTable, levels: Option<Opacity<'a>>, d: &'a DepthSpline, diameter: f64) -> Self {
        Self::with(Tf::Table(rm), levels, None, d, diameter)
    }
    pub fn knots(
        sp: &'a SplineRangeMax,
        levels: Option<Opacity<'a>>,
        lin_levels: Option<&'a LinLevels>,
        d: &'a DepthSpline,
        diameter: f64,
    ) -> Self {
        let lin_levels = lin_levels.filter(|l| matches!(levels, Some(Opacity::Levels(lm)) if lm.levels() == l.m));
        Self::with(Tf::Knots(sp), levels, lin_levels, d, diameter)
    }
    fn with(tf: Tf<'a>, levels: Option<Opacity<'a>>, lin_levels: Option<&'a LinLevels>, d: &'a DepthSpline, diameter: f64) -> Self {
        Dsmip {
            tf,
            levels,
            lin_levels,
            d,
            inv_diam: (1.0 / diameter) as f32,
            global: 0.0,
            best: 0.0,
        }
    }
    #[inline]
    fn tmax(&self, s1: f32, s2: f32) -> f32 {
        if let Some(o) = self.levels {
            return o.max_alpha(s1, s2);
        }
        match self.tf {
            Tf::Table(rm) => rm.max_alpha(s1, s2),
            Tf::Knots(sp) => sp.query(s1, s2)[3],
        }
    }
    /// Largest product on the piece `a→b` (no depth knot strictly inside), whose weights at
    /// its ends are `da` and `db` (the depth function is linear between them) and whose
    /// opacity is at most `i`; `lev`: the ends' levels, where the scalars are exactly on them.
    #[inline(always)]
    fn piece(&self, a: Knot, b: Knot, da: f32, db: f32, i: f32, lev: Option<(u8, u8)>) -> f32 {
        match self.tf {
            Tf::Table(rm) => {
                let k = self.inv_diam;
                // getmax: from the end with the larger weight.
                let mut pts: Vec<(f32, f32)> = Vec::new();
                table_points(rm.table(), a, b, |t, _s, c| {
                    pts.push((t, c[3]));
                    true
                });
                if db > da {
                    pts.reverse();
                }
                let (mut max_i, mut max_p) = (f32::NEG_INFINITY, 0.0f32);
                for (t, i) in pts {
                    if i > max_i {
                        max_i = i;
                        max_p = max_p.max(i * self.d.eval(t * k));
                    }
                }
                max_p
            }
            Tf::Knots(sp) => {
                let p = sp.transfer_function().points();
                let ends = match (lev, self.lin_levels) {
                    (Some((la, lb)), Some(ll)) => ll.ends(la, lb),
                    _ => lin_ends(p, a.s, b.s),
                };
                piece_lin(p, a, b, ends, da, db, i)
            }
        }
    }
}

/// Where a segment from scalar `a` to `b` sits on a `T_lin` TF: the TF knots strictly
/// between the two are `p[i0 .. i1]`, and `ta`, `tb` are the opacities at the ends, each the
/// limit from inside the segment (a TF step at an end counts on the segment's side).
#[derive(Clone, Copy)]
pub(crate) struct LinEnds {
    i0: usize,
    i1: usize,
    ta: f32,
    tb: f32,
}

/// The opacity of the TF `p` (its knots, sorted) at `s` on the TF segment that ends at knot
/// `j` (`j` = 0 or `p.len()`: beyond the first or the last knot).
#[inline]
fn lin_on(p: &[TfPoint], j: usize, s: f32) -> f32 {
    if j == 0 {
        p[0].rgba[3]
    } else if j == p.len() {
        p[p.len() - 1].rgba[3]
    } else {
        let (l, r) = (p[j - 1], p[j]);
        if r.s > l.s {
            l.rgba[3] + (r.rgba[3] - l.rgba[3]) * ((s - l.s) / (r.s - l.s))
        } else {
            r.rgba[3]
        }
    }
}

/// [`LinEnds`] by search.
#[inline]
fn lin_ends(p: &[TfPoint], a: f32, b: f32) -> LinEnds {
    let (s0, s1) = (a.min(b), a.max(b));
    let i0 = p.partition_point(|q| q.s <= s0);
    let i1 = p.partition_point(|q| q.s < s1).max(i0);
    let (ja, jb) = if b > a { (i0, i1) } else { (i1, i0) };
    LinEnds {
        i0,
        i1,
        ta: lin_on(p, ja, a),
        tb: lin_on(p, jb, b),
    }
}

/// [`LinEnds`] of every level of a `T_lin` TF on `m` levels, made once per TF: for a segment
/// whose scalars are exactly on levels, the same as [`lin_ends`], without a search.
pub(crate) struct LinLevels {
    m: usize,
    /// Per level `l`: the knots at or below it, the knots below it, and the opacity there
    /// as the limit from above and from below.
    up: Vec<(u32, f32)>,
    down: Vec<(u32, f32)>,
    /// The smaller of the two limits: an opacity a spline through the level reaches or
    /// approaches from one side or the other.
    low: Vec<f32>,
    /// [`Dsmip::seed`] may weigh eight knots at a time with AVX2 (the same result).
    avx2: bool,
}

impl LinLevels {
    pub fn new(p: &[TfPoint], m: usize) -> Self {
        let level = |l: usize| crate::tf::levels::level_scalar(l as u8, m);
        let up: Vec<(u32, f32)> = (0..m)
            .map(|l| {
                let j = p.partition_point(|q| q.s <= level(l));
                (j as u32, lin_on(p, j, level(l)))
            })
            .collect();
        let down: Vec<(u32, f32)> = (0..m)
            .map(|l| {
                let j = p.partition_point(|q| q.s < level(l));
                (j as u32, lin_on(p, j, level(l)))
            })
            .collect();
        let low = up.iter().zip(&down).map(|(u, d)| u.1.min(d.1)).collect();
        LinLevels {
            m,
            up,
            down,
            low,
            avx2: crate::lanes::avx2(),
        }
    }
    #[inline]
    fn ends(&self, la: u8, lb: u8) -> LinEnds {
        let (a, b) = (la as usize, lb as usize);
        if lb > la {
            let (i0, ta) = self.up[a];
            let (i1, tb) = self.down[b];
            LinEnds {
                i0: i0 as usize,
                i1: (i1 as usize).max(i0 as usize),
                ta,
                tb,
            }
        } else {
            let (i0, tb) = self.up[b];
            let (i1, ta) = self.down[a];
            let (i0, i1) = (i0 as usize, (i1 as usize).max(i0 as usize));
            // Equal levels: both ends on the segment above (as `lin_ends` takes them).
            let ta = if la == lb { tb } else { ta };
            LinEnds { i0, i1, ta, tb }
        }
    }
}

/// `T_lin` (Fig. 15–16): the largest `d · T` on the segment `a→b` (at `e` on the TF) whose
/// weight is linear from `da` to `db`, with `i` the largest `T` on it. The segment is cut
/// where it crosses TF knots; on each part `T` and `d` are linear and the product is a
/// parabola, largest at an end or at its vertex. Where the ends reach `i` times the larger
/// weight, nothing inside can beat them and no cut is made.
#[inline(always)]
fn piece_lin(p: &[TfPoint], a: Knot, b: Knot, e: LinEnds, da: f32, db: f32, i: f32) -> f32 {
    let LinEnds { i0, i1, ta, tb } = e;
    let mut best = (ta * da).max(tb * db);
    if b.s == a.s || best >= i * da.max(db) {
        return best;
    }
    let inv = 1.0 / (b.s - a.s);
    let dd = db - da;
    // Each part from (T, d) = (t0, d0) to (t1, d1): D(x) = qa·x² + qb·x + t0·d0 on x ∈ [0, 1].
    let (mut t0, mut d0) = (ta, da);
    let mut part = |t1: f32, d1: f32, best: &mut f32| {
        *best = best.max(t1 * d1);
        let qa = (t1 - t0) * (d1 - d0);
        if qa < 0.0 {
            let qb = (t1 - t0) * d0 + (d1 - d0) * t0;
            let v = -qb / (2.0 * qa);
            if v > 0.0 && v < 1.0 {
                *best = best.max(qa * v * v + qb * v + t0 * d0);
            }
        }
        (t0, d0) = (t1, d1);
    };
    let at = |q: &TfPoint| (q.rgba[3], da + dd * ((q.s - a.s) * inv));
    if b.s > a.s {
        for q in &p[i0..i1] {
            let (t, d) = at(q);
            part(t, d, &mut best);
        }
    } else {
        for q in p[i0..i1].iter().rev() {
            let (t, d) = at(q);
            part(t, d, &mut best);
        }
    }
    part(tb, db, &mut best);
    best
}

impl Accumulator for Dsmip<'_> {
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        match self.levels {
            Some(o) => super::below(mm, knots, 0.0, false, &o),
            None => super::below(mm, knots, 0.0, false, &|a, b| self.tmax(a, b)),
        }
        .then_some([0.0, 0.0, 0.0, 1.0])
    }
    fn begin(&mut self, _mm: [f32; 2], knots: &[Knot]) {
        let [lo, hi] = crate::pri::mm::min_max(knots);
        if lo <= hi {
            self.global = self.tmax(lo, hi);
        }
        self.seed_first(knots);
    }
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let i = self.tmax(a.s, b.s);
        self.bounded(a, b, i, None)
    }
    fn finish(&mut self) -> Rgba {
        let v = self.best;
        [v, v, v, 1.0]
    }
}

impl FastPaths for Dsmip<'_> {
    /// No intensity on the pixel's range: black.
    fn blank_levels(&self, m: usize) -> Option<(ClearMask16, Rgba)> {
        Some((self.levels.as_ref()?.clear_cells(m)?, [0.0, 0.0, 0.0, 1.0]))
    }
    /// The spline's range max from its level range (what [`Self::begin`] finds on the knots).
    fn begin_levels(&mut self, mm: [f32; 2], knots: &[Knot], range: [u8; 2], m: usize) {
        match self.levels {
            Some(Opacity::Levels(lm)) if lm.levels() == m && range[0] <= range[1] && knots.len() > 1 => {
                self.global = lm.max(range[0], range[1]);
                // The first knot's product is weighed by the walk (`walk_levels`).
            }
            _ => self.begin(mm, knots),
        }
    }
    /// [`Self::segment`] with the range max read at the levels.
    fn segment_levels(&mut self, a: Knot, b: Knot, la: u8, lb: u8) -> bool {
        let Some(Opacity::Levels(lm)) = self.levels else {
            return self.segment(a, b);
        };
        self.bounded(a, b, lm.max(la, lb), None)
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        self.walk_levels(k, None, levels, false)
    }
    fn run_exact_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        self.walk_levels(k, None, levels, true)
    }
    fn runs_levels(&mut self, k: &[Knot], starts: &[u8], levels: &[u8], exact: bool) -> bool {
        self.walk_levels(k, Some(starts), levels, exact)
    }
}

impl Dsmip<'_> {
    /// The segments of `k` (RLS runs where `starts` is given: a gap before knot `i` where
    /// `starts[i] != 0`) on their byte levels, as [`Self::segment_levels`] walks them. With a
    /// decreasing `d` no weight on the spline is above the one at its first knot, so a
    /// segment whose range max times that weight cannot beat the best is passed over on its
    /// levels alone, without a weight. It is not tested for the stop then, which changes
    /// nothing: the stop only ends a walk that cannot raise the result. `exact`: the scalars
    /// are exactly on their levels, so a segment's place on a `T_lin` TF is read per level
    /// ([`LinLevels`], the same as the search).
    #[inline]
    fn walk_levels(&mut self, k: &[Knot], starts: Option<&[u8]>, lv: &[u8], exact: bool) -> bool {
        let lm = match self.levels {
            Some(Opacity::Levels(lm)) if self.d.decreasing && lv.len() == k.len() && !k.is_empty() => lm,
            _ => {
                self.seed_first(k);
                return (1..k.len()).all(|i| match starts {
                    Some(st) if st[i] != 0 => self.gap(),
                    _ => self.segment_levels(k[i - 1], k[i], lv[i - 1], lv[i]),
                });
            }
        };
        let kk = self.inv_diam;
        // Scalars off the levels (16-bit stores) are read on their levels where the TF is
        // `T_lin`: the segments' places on it are then read per level, as on exact levels.
        let snap = !exact && self.lin_levels.is_some();
        let exact = exact || snap;
        if exact && self.lin_levels.is_some() {
            self.seed(k, lv);
        } else {
            self.seed_first(k);
        }
        let n = k.len();
        let Some(st) = starts else {
            let front = self.d.eval(k[0].t * kk);
            let mut i = 1;
            while i < n {
                // Sixteen segments whose scalar range's bound cannot beat the best are
                // passed over at once: each one's bound is at most the range's.
                if i + 16 <= n {
                    let (lo, hi) = level_range17(lv[i - 1..i + 16].try_into().expect("17 levels"));
                    if lm.max(lo, hi) * front <= self.best {
                        i += 16;
                        continue;
                    }
                }
                for i in i..(i + 16).min(n) {
                    let (la, lb) = (lv[i - 1], lv[i]);
                    let m = lm.max(la, lb);
                    if m * front <= self.best {
                        continue;
                    }
                    let (a, b) = (self.on_level(k[i - 1], la, snap), self.on_level(k[i], lb, snap));
                    if !self.bounded(a, b, m, exact.then_some((la, lb))) {
                        return false;
                    }
                }
                i += 16;
            }
            return true;
        };
        // Front to back, run by run: each run's weights are at most the one at its start.
        let mut d0 = self.d.eval(k[0].t * kk);
        if self.global * d0 <= self.best {
            return false;
        }
        // `d0` is the weight at knot `at`; a run that starts at `pending` (behind `at`) has
        // not been weighed yet: its weight is needed only where one of its segments may beat
        // the best, and until then `d0`, which is no smaller, bounds its weights.
        let (mut at, mut pending) = (0, None::<usize>);
        let mut i = 1;
        while i < n {
            // As above, sixteen segments at once: a run that starts among them starts behind
            // the current one, so its weights are at most `d0` too.
            if i + 16 <= n {
                let w: &[u8; 17] = lv[i - 1..i + 16].try_into().expect("17 levels");
                let (lo, hi) = level_range17(w);
                let starts = set16(st[i..i + 16].try_into().expect("16 flags"));
                let skip = lm.max(lo, hi) * d0 <= self.best;
                // Where that fails, each segment on its own range (a start is no segment).
                let beat = if skip {
                    Some(0)
                } else {
                    lm.beats16(w, d0, self.best).map(|b| b & !starts)
                };
                if let Some(mut beat) = beat {
                    while beat != 0 {
                        let j = beat.trailing_zeros() as usize;
                        beat &= beat - 1;
                        // The run of segment `j`: the last start before it.
                        let before = starts & ((1 << j) - 1);
                        let start = if before != 0 {
                            Some(i + 31 - before.leading_zeros() as usize)
                        } else {
                            pending
                        };
                        if let Some(s) = start.filter(|&s| s != at) {
                            (d0, at, pending) = (self.d.eval(k[s].t * kk), s, None);
                            if self.global * d0 <= self.best {
                                return false;
                            }
                        }
                        self.run_segment(lm, k, lv, i + j, d0, exact, snap);
                    }
                    if starts != 0 {
                        pending = Some(i + 31 - starts.leading_zeros() as usize).filter(|&s| s != at);
                    }
                    i += 16;
                    continue;
                }
            }
            if let Some(s) = pending.take() {
                (d0, at) = (self.d.eval(k[s].t * kk), s);
                if self.global * d0 <= self.best {
                    return false;
                }
            }
            for i in i..(i + 16).min(n) {
                if st[i] != 0 {
                    (d0, at) = (self.d.eval(k[i].t * kk), i);
                    if self.global * d0 <= self.best {
                        return false;
                    }
                    continue;
                }
                self.run_segment(lm, k, lv, i, d0, exact, snap);
            }
            i += 16;
        }
        true
    }
    /// The segment from knot `i − 1` to `i` in an RLS run whose largest weight is `d0`: cut
    /// into pieces unless its bound cannot beat the best.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn run_segment(&mut self, lm: &LevelMax, k: &[Knot], lv: &[u8], i: usize, d0: f32, exact: bool, snap: bool) {
        let (la, lb) = (lv[i - 1], lv[i]);
        let m = lm.max(la, lb);
        if m * d0 <= self.best {
            return;
        }
        let (a, b) = (self.on_level(k[i - 1], la, snap), self.on_level(k[i], lb, snap));
        let da = self.d.eval(a.t * self.inv_diam);
        if m * da > self.best {
            self.pieces(a, b, da, m, exact.then_some((la, lb)));
        }
    }
    /// Knot `q` of level `l`, its scalar put on the level where `snap`.
    #[inline(always)]
    fn on_level(&self, q: Knot, l: u8, snap: bool) -> Knot {
        match (snap, self.lin_levels) {
            (true, Some(ll)) => Knot {
                t: q.t,
                s: crate::tf::levels::level_scalar(l, ll.m),
            },
            _ => q,
        }
    }
    /// Start the best at the product at the first knot: the ray reaches it, and on the
    /// RLS-PRI it can stand alone (the segment behind it repeats its scalar and is dropped),
    /// where no segment would weigh it.
    #[inline]
    fn seed_first(&mut self, knots: &[Knot]) {
        if let Some(q) = knots.first() {
            self.best = self.best.max(self.tmax(q.s, q.s) * self.d.eval(q.t * self.inv_diam));
        }
    }
    /// Start the best at the largest product at the knots, where the scalars are exactly
    /// on levels and the TF is `T_lin` ([`LinLevels::low`]): each is one the spline reaches
    /// (or approaches), so the result is the same, and most segments are then passed over on
    /// their bound alone.
    #[inline]
    fn seed(&mut self, k: &[Knot], lv: &[u8]) {
        let Some(ll) = self.lin_levels else {
            return;
        };
        let kk = self.inv_diam;
        let mut best = self.best;
        // No weight behind the first knot is larger (a decreasing `d`).
        let front = k.first().map_or(0.0, |q| self.d.eval(q.t * kk));
        let mut rest = 0;
        #[cfg(target_arch = "x86_64")]
        if let (true, Some(r)) = (ll.avx2 && k.len() >= 8 && lv.len() == k.len(), self.d.unit_ramp()) {
            rest = k.len() - k.len() % 8;
            // SAFETY: the CPU has AVX2 (`LinLevels::avx2`); one level per knot.
            best = unsafe { simd::seed_ramp(&k[..rest], &lv[..rest], &ll.low, r, kk, best) };
        }
        for (q, &l) in k[rest..].iter().zip(&lv[rest..]) {
            let t = ll.low[l as usize];
            if t * front > best {
                best = best.max(t * self.d.eval(q.t * kk));
            }
        }
        self.best = best;
    }
    /// The segment `a→b` whose range max of the opacity is `i` (`lev`: its ends' levels,
    /// where the scalars are exactly on them): passed over where no product on it can beat
    /// the best (`false` where none can on the rest of a ray with a decreasing `d`), else cut
    /// into pieces. A segment with no intensity is passed over first, without a weight: the
    /// stop test then comes at the next segment with some, whose weight is no larger (a
    /// decreasing `d` evaluates non-increasing), so it gives the same result.
    #[inline(always)]
    fn bounded(&mut self, a: Knot, b: Knot, i: f32, lev: Option<(u8, u8)>) -> bool {
        if i == 0.0 {
            return true;
        }
        let k = self.inv_diam;
        let da = self.d.eval(a.t * k);
        if self.d.decreasing {
            if self.global * da <= self.best {
                return false;
            }
            // The largest weight on the segment is at its front (`a.t ≤ b.t`).
            if i * da <= self.best {
                return true;
            }
        } else if i * self.d.max_on(a.t * k, b.t * k) <= self.best {
            return true;
        }
        self.pieces(a, b, da, i, lev);
        true
    }
    /// The largest product on `a→b` (weight `da` at `a`, opacity at most `i`), cut at the
    /// depth function's knots (which cut no level: `lev` holds for the first and last piece
    /// only, so it is dropped where there are cuts).
    #[inline(always)]
    fn pieces(&mut self, a: Knot, b: Knot, da: f32, i: f32, lev: Option<(u8, u8)>) {
        let k = self.inv_diam;
        let d = self.d;
        if d.linear_on(a.t * k, b.t * k) {
            let db = d.eval(b.t * k);
            self.best = self.best.max(self.piece(a, b, da, db, i, lev));
            return;
        }
        let (mut prev, mut dp) = (a, da);
        let mut lev = lev;
        for u in d.knots_inside(a.t * k, b.t * k) {
            lev = None;
            let t = u / k;
            let w = if b.t > a.t { (t - a.t) / (b.t - a.t) } else { 0.0 };
            let m = Knot {
                t,
                s: a.s + (b.s - a.s) * w,
            };
            let dm = d.eval(u);
            self.best = self.best.max(self.piece(prev, m, dp, dm, i, None));
            (prev, dp) = (m, dm);
        }
        let db = d.eval(b.t * k);
        self.best = self.best.max(self.piece(prev, b, dp, db, i, lev));
    }
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use crate::spline::Knot;
    use std::arch::x86_64::*;

    /// The largest of `best` and every knot's `low[level] · d(t · kk)`, eight knots at a
    /// time, for a depth function that is the unit ramp `r` ([`DepthSpline::eval`]'s
    /// operations on each lane). [`super::Dsmip::seed`] passes over a knot whose product
    /// cannot beat the best so far (a decreasing `d`): the largest is the same.
    ///
    /// [`DepthSpline::eval`]: crate::render::DepthSpline::eval
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn seed_ramp(k: &[Knot], lv: &[u8], low: &[f32], r: [(f32, f32); 2], kk: f32, best: f32) -> f32 {
        assert!(k.len() == lv.len() && k.len().is_multiple_of(8) && !low.is_empty() && low.len() <= 256);
        let [(a0, a1), (b0, b1)] = r;
        let (va0, va1, vb0, vb1) = (_mm256_set1_ps(a0), _mm256_set1_ps(a1), _mm256_set1_ps(b0), _mm256_set1_ps(b1));
        let slope = _mm256_set1_ps(b1 - a1);
        let top = _mm256_set1_epi32(low.len() as i32 - 1);
        let mut m = _mm256_set1_ps(best);
        for (q, l) in k.chunks_exact(8).zip(lv.chunks_exact(8)) {
            // SAFETY: eight knots of two floats each, eight levels.
            let v0 = _mm256_loadu_ps(q.as_ptr() as *const f32);
            let v1 = _mm256_loadu_ps((q.as_ptr() as *const f32).add(8));
            // The depths, in knot order.
            let t = _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(_mm256_shuffle_ps::<
                0b10_00_10_00,
            >(v0, v1))));
            let u = _mm256_mul_ps(t, _mm256_set1_ps(kk));
            let inside = _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(u, va0), _mm256_cmp_ps::<_CMP_LT_OQ>(u, vb0));
            let ramp = _mm256_add_ps(va1, _mm256_mul_ps(slope, _mm256_sub_ps(u, va0)));
            // Outside: the far end's weight at or past it, else (before it, or NaN) the near's.
            let ends = _mm256_blendv_ps(va1, vb1, _mm256_cmp_ps::<_CMP_GE_OQ>(u, vb0));
            let d = _mm256_blendv_ps(ends, ramp, inside);
            // The levels (below `low.len()`; clamped, which changes none) and their opacities.
            let idx = _mm256_min_epu32(_mm256_cvtepu8_epi32(_mm_loadl_epi64(l.as_ptr() as *const __m128i)), top);
            let o = _mm256_i32gather_ps::<4>(low.as_ptr(), idx);
            m = _mm256_max_ps(m, _mm256_mul_ps(o, d));
        }
        let mut lanes = [0.0f32; 8];
        _mm256_storeu_ps(lanes.as_mut_ptr(), m);
        lanes.iter().fold(best, |a, &b| a.max(b))
    }
}

/// What a TF edit builds for `dsmip`: with `T_lin` the search over the TF's knots (and on
/// few levels where each level sits among them); on few levels every level pair's largest
/// opacity.
pub(crate) struct Tables {
    spline: Option<SplineRangeMax>,
    level_max: Option<LevelMax>,
    lin_levels: Option<LinLevels>,
}

impl Tables {
    pub(super) fn new(tf: &TransferFunction, rm: &RangeMaxTable, s: &Settings) -> Self {
        let spline = (s.dsmip_tf == TfForm::Knots).then(|| SplineRangeMax::new(tf.clone(), s.tie));
        let level_max = match &spline {
            Some(sp) => level_max(s, true, |a, b| sp.query(a, b)[3]),
            None => level_max(s, true, |a, b| rm.max_alpha(a, b)),
        };
        let lin_levels = spline
            .as_ref()
            .zip(s.table_levels())
            .map(|(sp, l)| LinLevels::new(sp.transfer_function().points(), l));
        Tables {
            spline,
            level_max,
            lin_levels,
        }
    }
    pub(super) fn run<U: AccumulatorUser>(&self, r: &Renderer, diameter: f64, user: U) -> U::Out {
        let o = self.level_max.as_ref().map(Opacity::Levels);
        match &self.spline {
            Some(sp) => user.run(true, || Dsmip::knots(sp, o, self.lin_levels.as_ref(), &r.depth, diameter)),
            None => user.run(true, || Dsmip::table(&r.rm, o, &r.depth, diameter)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spline::testing::Rng;
    use crate::tf::levels::level_scalar;

    fn same(a: LinEnds, b: LinEnds) -> bool {
        (a.i0, a.i1, a.ta.to_bits(), a.tb.to_bits()) == (b.i0, b.i1, b.ta.to_bits(), b.tb.to_bits())
    }

    #[test]
    fn level_ends_equal_the_search_for_every_pair() {
        let mut rng = Rng(0x5eed_d5a1);
        for case in 0..40 {
            let m = [2usize, 17, 256][case % 3];
            // Knots anywhere, some exactly on levels, some doubled (steps), sorted.
            let mut p: Vec<TfPoint> = (0..1 + case % 9)
                .map(|_| {
                    let u = rng.unit() as f32;
                    let s = if rng.unit() < 0.4 {
                        level_scalar((u * (m - 1) as f32) as u8, m)
                    } else {
                        u
                    };
                    TfPoint {
                        s,
                        rgba: [0.0, 0.0, 0.0, rng.unit() as f32],
                    }
                })
                .collect();
            if case % 4 == 1 {
                let q = p[0];
                p.push(TfPoint {
                    rgba: [0.0, 0.0, 0.0, 1.0 - q.rgba[3]],
                    ..q
                });
            }
            p.sort_by(|a, b| a.s.total_cmp(&b.s));
            let ll = LinLevels::new(&p, m);
            for la in 0..m {
                for lb in 0..m {
                    let (a, b) = (level_scalar(la as u8, m), level_scalar(lb as u8, m));
                    assert!(
                        same(ll.ends(la as u8, lb as u8), lin_ends(&p, a, b)),
                        "case {case}: levels {la} → {lb} of {m}"
                    );
                }
            }
        }
    }

    #[test]
    fn seeds_eight_knots_at_a_time_as_one_by_one() {
        use crate::render::DepthFunction;
        if !crate::lanes::avx2() {
            return; // one knot at a time is the only way here
        }
        let mut rng = Rng(0x5eed_0008);
        let (mut vector, mut raised) = (0, 0);
        for case in 0..200 {
            let p: Vec<TfPoint> = {
                let mut p: Vec<TfPoint> = (0..2 + case % 6)
                    .map(|_| TfPoint {
                        s: rng.unit() as f32,
                        rgba: [0.0, 0.0, 0.0, rng.unit() as f32],
                    })
                    .collect();
                p.sort_by(|a, b| a.s.total_cmp(&b.s));
                p
            };
            let m = [256usize, 200, 17][case % 3];
            let on = LinLevels::new(&p, m);
            let off = LinLevels {
                avx2: false,
                ..LinLevels::new(&p, m)
            };
            // Falling ramps, and one that falls past zero weight.
            let near = 0.2 + rng.unit() as f32;
            let d = DepthSpline::new(&DepthFunction::Ramp {
                near,
                far: near * rng.unit() as f32 - (case % 7 == 0) as u8 as f32,
            });
            assert!(d.decreasing && d.unit_ramp().is_some());
            // Depths from before the ramp's start to past its end (the diameter is 100).
            let n = (rng.next_u64() % 40) as usize;
            let mut t = -5.0f32;
            let k: Vec<Knot> = (0..n)
                .map(|_| {
                    t += (rng.unit() * 8.0) as f32;
                    Knot { t, s: 0.0 }
                })
                .collect();
            let lv: Vec<u8> = (0..n).map(|_| (rng.next_u64() % m as u64) as u8).collect();
            let start = rng.unit() as f32 * 0.3;
            let sp = SplineRangeMax::new(
                crate::tf::TransferFunction::new(p.clone(), 1.0).unwrap(),
                crate::tf::TieRule::Smaller,
            );
            let best = |ll: &LinLevels| {
                let mut a = Dsmip::knots(&sp, None, None, &d, 100.0);
                a.lin_levels = Some(ll);
                a.best = start;
                a.seed(&k, &lv);
                a.best
            };
            vector += (n >= 8) as usize;
            raised += (best(&on) > start) as usize;
            assert_eq!(best(&on).to_bits(), best(&off).to_bits(), "case {case}: {n} knots");
        }
        assert!(
            vector > 100 && raised > 100,
            "{vector} rays of eight knots or more, {raised} seeds above the start"
        );
    }

    #[test]
    fn a_knot_alone_on_the_rls_pri_is_weighed() {
        use crate::render::DepthFunction;
        use crate::tf::{TieRule, TransferFunction};
        let pt = |s: f32, a: f32| TfPoint {
            s,
            rgba: [1.0, 1.0, 1.0, a],
        };
        let tf = TransferFunction::new(vec![pt(0.0, 0.0), pt(0.3, 0.1), pt(1.0, 0.9)], 1.0).unwrap();
        let sp = SplineRangeMax::new(tf.clone(), TieRule::Smaller);
        let lm = LevelMax::new(256, |a, b| sp.query(a, b)[3]);
        let ll = LinLevels::new(tf.points(), 256);
        let d = DepthSpline::new(&DepthFunction::default());
        let kn = |t: f32, l: u8| Knot {
            t,
            s: level_scalar(l, 256),
        };
        // A ray that enters at the top level and stays there a while: on the LS-PRI a flat
        // segment, on the RLS-PRI (which drops it) its first knot alone, then a falling run.
        let ls = [kn(10.0, 255), kn(30.0, 255), kn(31.0, 200), kn(33.0, 90)];
        let (rls, starts) = (ls, [1u8, 1, 0, 0]);
        let lv = [255u8, 255, 200, 90];
        let walk = |starts: Option<&[u8]>| {
            let mut a = Dsmip::knots(&sp, Some(Opacity::Levels(&lm)), Some(&ll), &d, 100.0);
            a.begin_levels([0.0, 1.0], &ls, [90, 255], 256);
            match starts {
                Some(st) => a.runs_levels(&rls, st, &lv, true),
                None => a.run_exact_levels(&ls, &lv),
            };
            a.finish()[0]
        };
        let want = 0.9 * d.eval(0.1);
        assert!((walk(None) - want).abs() < 1e-6, "LS-PRI {} vs {want}", walk(None));
        assert!(
            (walk(Some(&starts)) - want).abs() < 1e-6,
            "RLS-PRI {} vs {want}",
            walk(Some(&starts))
        );
    }
}
