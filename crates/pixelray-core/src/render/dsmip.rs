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

use super::{table_points, Accumulator, DepthSpline, KnotRange, Opacity, Rgba};
use crate::spline::Knot;
use crate::tf::{RangeMaxTable, SplineRangeMax};

enum Tf<'a> {
    Table(&'a RangeMaxTable),
    Knots(&'a SplineRangeMax),
}

pub(crate) struct Dsmip<'a> {
    tf: Tf<'a>,
    /// On the levels: the same range max as `tf`'s, without a query.
    levels: Option<Opacity<'a>>,
    d: &'a DepthSpline,
    inv_diam: f32,
    global: f32,
    best: f32,
}

impl<'a> Dsmip<'a> {
    pub fn table(rm: &'a RangeMaxTable, levels: Option<Opacity<'a>>, d: &'a DepthSpline, diameter: f64) -> Self {
        Self::with(Tf::Table(rm), levels, d, diameter)
    }
    pub fn knots(sp: &'a SplineRangeMax, levels: Option<Opacity<'a>>, d: &'a DepthSpline, diameter: f64) -> Self {
        Self::with(Tf::Knots(sp), levels, d, diameter)
    }
    fn with(tf: Tf<'a>, levels: Option<Opacity<'a>>, d: &'a DepthSpline, diameter: f64) -> Self {
        Dsmip {
            tf,
            levels,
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
    /// Largest product on the piece `a→b` (no depth knot strictly inside).
    fn piece(&self, a: Knot, b: Knot) -> f32 {
        let k = self.inv_diam;
        match self.tf {
            Tf::Table(rm) => {
                let (da, db) = (self.d.eval(a.t * k), self.d.eval(b.t * k));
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
                let (s0, s1) = (a.s.min(b.s), a.s.max(b.s));
                // The cuts where the segment crosses a TF knot, from `a` towards `b` (the TF's
                // knots in the order of the scalar from `a.s` to `b.s`, so `t` rises): each
                // piece between two of them at once, with no list.
                let inside = if b.s != a.s {
                    let (i0, i1) = (p.partition_point(|q| q.s <= s0), p.partition_point(|q| q.s < s1));
                    i0..i1.max(i0)
                } else {
                    0..0
                };
                let cut = |q: &crate::tf::TfPoint| a.t + (b.t - a.t) * ((q.s - a.s) / (b.s - a.s));
                let rising = b.s > a.s;
                let mut order = inside.clone().map(|i| if rising { i } else { inside.end - 1 - (i - inside.start) });
                let mut cuts = std::iter::once(a.t)
                    .chain(std::iter::from_fn(|| order.next().map(|i| cut(&p[i]))))
                    .chain(std::iter::once(b.t));
                let mut best = 0.0f32;
                let seg_s = |t: f32| {
                    if b.t > a.t {
                        a.s + (b.s - a.s) * ((t - a.t) / (b.t - a.t))
                    } else {
                        a.s
                    }
                };
                let mut t0 = cuts.next().expect("the segment's front");
                // The weight at each cut, once (a piece's front is the last one's back).
                let mut d1 = self.d.eval(t0 * k);
                for t1 in cuts {
                    // T is linear on the open piece: the TF segment holding its middle.
                    let (sa, sb) = (seg_s(t0), seg_s(t1));
                    let sm = 0.5 * (sa + sb);
                    let j = p.partition_point(|q| q.s <= sm);
                    let lin = |s: f32| -> f32 {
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
                    };
                    let (i1, i2) = (lin(sa), lin(sb));
                    let d2 = self.d.eval(t1 * k);
                    best = best.max(i1 * d1).max(i2 * d2);
                    // D(x) = ax² + bx + c on x ∈ [0, 1].
                    let qa = (i2 - i1) * (d2 - d1);
                    let qb = (i2 - i1) * d1 + (d2 - d1) * i1;
                    if qa < 0.0 {
                        let v = -qb / (2.0 * qa);
                        if v > 0.0 && v < 1.0 {
                            best = best.max(qa * v * v + qb * v + i1 * d1);
                        }
                    }
                    t0 = t1;
                    d1 = d2;
                }
                best
            }
        }
    }
}

impl Accumulator for Dsmip<'_> {
    /// No intensity on the pixel's range: black.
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
        if knots.len() == 1 {
            self.best = self.tmax(knots[0].s, knots[0].s) * self.d.eval(knots[0].t * self.inv_diam);
        }
    }
    /// The spline's range max from its level range (what [`Self::begin`] finds on the knots).
    fn begin_levels(&mut self, mm: [f32; 2], knots: &[Knot], range: [u8; 2], m: usize) {
        match self.levels {
            Some(Opacity::Levels(lm)) if lm.levels() == m && range[0] <= range[1] && knots.len() > 1 => {
                self.global = lm.max(range[0], range[1]);
            }
            _ => self.begin(mm, knots),
        }
    }
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let i = self.tmax(a.s, b.s);
        self.bounded(a, b, i)
    }
    /// [`Self::segment`] with the range max read at the levels.
    fn segment_levels(&mut self, a: Knot, b: Knot, la: u8, lb: u8) -> bool {
        let Some(Opacity::Levels(lm)) = self.levels else {
            return self.segment(a, b);
        };
        self.bounded(a, b, lm.max(la, lb))
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        k.windows(2)
            .zip(levels.windows(2))
            .all(|(w, l)| self.segment_levels(w[0], w[1], l[0], l[1]))
    }
    fn finish(&mut self) -> Rgba {
        let v = self.best;
        [v, v, v, 1.0]
    }
}

impl Dsmip<'_> {
    /// The segment `a→b` whose range max of the opacity is `i`: passed over where no product
    /// on it can beat the best (`false` where none can on the rest of a ray with a decreasing
    /// `d`), else cut into pieces. A segment with no intensity is passed over first, without
    /// a weight: the stop test then comes at the next segment with some, whose weight is no
    /// larger (a decreasing `d` evaluates non-increasing), so it gives the same result.
    #[inline]
    fn bounded(&mut self, a: Knot, b: Knot, i: f32) -> bool {
        if i == 0.0 {
            return true;
        }
        let k = self.inv_diam;
        if self.d.decreasing && self.global * self.d.eval(a.t * k) <= self.best {
            return false;
        }
        if i * self.d.max_on(a.t * k, b.t * k) <= self.best {
            return true;
        }
        self.pieces(a, b);
        true
    }
    /// The largest product on `a→b`, cut at the depth function's knots.
    fn pieces(&mut self, a: Knot, b: Knot) {
        let k = self.inv_diam;
        // Cut at depth knots.
        let mut prev = a;
        let d = self.d;
        for u in d.knots_inside(a.t * k, b.t * k) {
            let t = u / k;
            let w = if b.t > a.t { (t - a.t) / (b.t - a.t) } else { 0.0 };
            let m = Knot {
                t,
                s: a.s + (b.s - a.s) * w,
            };
            self.best = self.best.max(self.piece(prev, m));
            prev = m;
        }
        self.best = self.best.max(self.piece(prev, b));
    }
}
