//! Emission–absorption (seed §8.3.1.3) along the spline, front to back, with three ways to
//! integrate a segment:
//! * [`Pre`]: the 2D pre-integrated table at a reference length, scaled to the segment's
//!   length (what the browser does);
//! * [`Exact`]: self-attenuating substeps ([`integrate_segment`], the accuracy reference);
//! * [`Riemann`]: midpoint samples at a fixed step, for comparison.
//!
//! The walk stops once the transmittance is below 1e-5.

use super::{Accumulator, Rgba};
use crate::spline::Knot;
use crate::tf::preint::{integrate_segment, PreIntegrated2d};
use crate::tf::{RangeMaxTable, TfTable};

const OPAQUE_T: f64 = 1e-5;

#[derive(Default)]
struct Composite {
    c: [f64; 3],
    tr: f64,
}

impl Composite {
    fn new() -> Self {
        Composite { c: [0.0; 3], tr: 1.0 }
    }
    /// Add a segment's premultiplied colour and transmittance behind what is there.
    #[inline]
    fn add(&mut self, c: [f64; 3], tr: f64) -> bool {
        for (acc, x) in self.c.iter_mut().zip(c) {
            *acc += self.tr * x;
        }
        self.tr *= tr;
        self.tr >= OPAQUE_T
    }
    fn rgba(&self) -> Rgba {
        [self.c[0] as f32, self.c[1] as f32, self.c[2] as f32, (1.0 - self.tr) as f32]
    }
}

pub(crate) struct Exact<'a> {
    rm: &'a RangeMaxTable,
    acc: Composite,
}

impl<'a> Exact<'a> {
    pub fn new(rm: &'a RangeMaxTable) -> Self {
        Exact { rm, acc: Composite::new() }
    }
}

impl Accumulator for Exact<'_> {
    fn blank(&self, mm: [f32; 2], knots: &[Knot]) -> Option<Rgba> {
        super::below(mm, knots, 0.0, false, |a, b| self.rm.max_alpha(a, b)).then_some([0.0; 4])
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let l = (b.t - a.t) as f64;
        let table = self.rm.table();
        let kmax = table.density_scale as f64 * self.rm.max_alpha(a.s, b.s) as f64;
        if l <= 0.0 || kmax <= 0.0 {
            return true;
        }
        let (c, tr) = integrate_segment(table, a.s, b.s, l, kmax);
        self.acc.add(c, tr)
    }
    fn finish(&mut self) -> Rgba {
        self.acc.rgba()
    }
}

pub(crate) struct Pre<'a> {
    pre: &'a PreIntegrated2d,
    at_levels: bool,
    rm: &'a RangeMaxTable,
    acc: Composite,
}

impl<'a> Pre<'a> {
    /// `at_levels`: the spline's scalars sit exactly on the table's grid levels.
    pub fn new(pre: &'a PreIntegrated2d, at_levels: bool, rm: &'a RangeMaxTable) -> Self {
        Pre {
            pre,
            at_levels,
            rm,
            acc: Composite::new(),
        }
    }
}

impl Accumulator for Pre<'_> {
    /// Read at the levels, every entry inside a transparent range is exactly clear (a
    /// bilinear read could still blend in a neighbouring level, so not there).
    fn blank(&self, mm: [f32; 2], knots: &[Knot]) -> Option<Rgba> {
        (self.at_levels && super::below(mm, knots, 0.0, false, |a, b| self.rm.max_alpha(a, b))).then_some([0.0; 4])
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let l = (b.t - a.t) as f64;
        if l <= 0.0 {
            return true;
        }
        let v = if self.at_levels {
            self.pre.segment_at_levels(a.s, b.s, l)
        } else {
            self.pre.segment(a.s, b.s, l)
        };
        self.acc.add([v[0], v[1], v[2]], 1.0 - v[3])
    }
    /// On the levels, the table entries of up to 16 segments are fetched before any is
    /// composited: the reads (the table does not stay in cache beside the knots) overlap.
    fn run(&mut self, k: &[Knot]) -> bool {
        let Some(t) = self.pre.level_table().filter(|_| self.at_levels) else {
            return k.windows(2).all(|w| self.segment(w[0], w[1]));
        };
        const BATCH: usize = 16;
        let mut e = [[0.0f32; 4]; BATCH];
        let mut r = [0.0f64; BATCH];
        let Some(first) = k.first() else {
            return true;
        };
        let mut li = t.level(first.s);
        let segments = k.len() - 1;
        for s0 in (0..segments).step_by(BATCH) {
            let nb = (segments - s0).min(BATCH);
            for q in 0..nb {
                let (a, b) = (k[s0 + q], k[s0 + q + 1]);
                let lj = t.level(b.s);
                e[q] = t.entry(li, lj);
                r[q] = (b.t - a.t) as f64 * t.inv_l_ref;
                li = lj;
            }
            for q in 0..nb {
                if r[q] <= 0.0 {
                    continue;
                }
                let v = t.scale(e[q], r[q]);
                if !self.acc.add([v[0], v[1], v[2]], 1.0 - v[3]) {
                    return false;
                }
            }
        }
        true
    }
    fn finish(&mut self) -> Rgba {
        self.acc.rgba()
    }
}

pub(crate) struct Riemann<'a> {
    table: &'a TfTable,
    h: f64,
    acc: Composite,
}

impl<'a> Riemann<'a> {
    pub fn new(table: &'a TfTable, h: f64) -> Self {
        Riemann {
            table,
            h,
            acc: Composite::new(),
        }
    }
}

impl Accumulator for Riemann<'_> {
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let l = (b.t - a.t) as f64;
        if l <= 0.0 {
            return true;
        }
        let n = (l / self.h).round().max(1.0);
        let dl = l / n;
        let d = self.table.density_scale as f64;
        for j in 0..n as usize {
            let s = a.s as f64 + (b.s - a.s) as f64 * ((j as f64 + 0.5) / n);
            let v = self.table.sample(s as f32);
            let alpha = 1.0 - (-(v[3] as f64) * d * dl).exp();
            let c = [v[0] as f64 * alpha, v[1] as f64 * alpha, v[2] as f64 * alpha];
            if !self.acc.add(c, 1.0 - alpha) {
                return false;
            }
        }
        true
    }
    fn finish(&mut self) -> Rgba {
        self.acc.rgba()
    }
}

/// Composite one spline with exact segments; premultiplied RGBA (tests, goldens).
pub fn composite_spline(knots: &[Knot], rm: &RangeMaxTable) -> Rgba {
    let mut e = Exact::new(rm);
    for w in knots.windows(2) {
        if !e.segment(w[0], w[1]) {
            break;
        }
    }
    e.finish()
}
