//! Emission–absorption (seed §8.3.1.3) along the spline, front to back, with three ways to
//! integrate a segment:
//! * [`Pre`]: the 2D pre-integrated table at a reference length, scaled to the segment's
//!   length (what the browser does);
//! * [`Exact`]: self-attenuating substeps ([`integrate_segment`], the accuracy reference);
//! * [`Riemann`]: midpoint samples at a fixed step, for comparison.
//!
//! The walk stops once the transmittance is below 1e-5.

use super::{Accumulator, KnotRange, RangeFn, Rgba};
use crate::spline::Knot;
use crate::tf::levels::{level_of, pair, ClearRanges};
use crate::tf::preint::{integrate_segment, LevelEntries, PreIntegrated2d};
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
    /// Add a segment with a level table entry (colour per unit opacity) and transmittance.
    #[inline]
    fn add_entry(&mut self, e: [f32; 4], tr: f32) -> bool {
        let w = self.tr * (1.0 - tr as f64);
        for (acc, x) in self.c.iter_mut().zip(e) {
            *acc += w * x as f64;
        }
        self.tr *= tr as f64;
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
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        super::below(mm, knots, 0.0, false, &|a, b| self.rm.max_alpha(a, b)).then_some([0.0; 4])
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
    acc: Composite,
}

impl<'a> Pre<'a> {
    /// `at_levels`: the spline's scalars sit exactly on the table's grid levels.
    pub fn new(pre: &'a PreIntegrated2d, at_levels: bool) -> Self {
        Pre {
            pre,
            at_levels,
            acc: Composite::new(),
        }
    }
}

/// The TF's clear ranges on `m` levels as a range max: 0 on a clear range, 1 elsewhere.
struct ClearOn<'a>(&'a ClearRanges, usize);

impl RangeFn for ClearOn<'_> {
    #[inline]
    fn scalars(&self, a: f32, b: f32) -> f32 {
        let m = self.1;
        if self.0.clear(level_of(a, m), level_of(b, m)) {
            0.0
        } else {
            1.0
        }
    }
    #[inline]
    fn levels(&self, lo: u8, hi: u8, m: usize) -> Option<f32> {
        (m == self.1).then(|| if self.0.clear(lo as usize, hi as usize) { 0.0 } else { 1.0 })
    }
}

impl Accumulator for Pre<'_> {
    /// Read at the levels, every entry inside a transparent range is exactly clear (a
    /// bilinear read could still blend in a neighbouring level, so not there).
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        let f = ClearOn(self.pre.clear_ranges(), self.pre.m);
        (self.at_levels && super::below(mm, knots, 0.0, false, &f)).then_some([0.0; 4])
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let l = b.t - a.t;
        if l <= 0.0 {
            return true;
        }
        if let Some(t) = self.pre.level_table().filter(|_| self.at_levels) {
            let (i, j) = (t.level(a.s), t.level(b.s));
            if t.clear(i, j) {
                return true;
            }
            let e = t.entry(i, j);
            return self.acc.add_entry(e, t.transmittance(e, l));
        }
        let v = if self.at_levels {
            self.pre.segment_at_levels(a.s, b.s, l as f64)
        } else {
            self.pre.segment(a.s, b.s, l as f64)
        };
        self.acc.add([v[0], v[1], v[2]], 1.0 - v[3])
    }
    /// On the levels, see [`Pre::walk`].
    fn run(&mut self, k: &[Knot]) -> bool {
        let Some(t) = self.pre.level_table().filter(|_| self.at_levels) else {
            return k.windows(2).all(|w| self.segment(w[0], w[1]));
        };
        self.walk(&t, k, |i| t.level(k[i].s))
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        let Some(t) = self.pre.level_table().filter(|_| self.at_levels && levels.len() == k.len()) else {
            return self.run(k);
        };
        self.walk_bytes(&t, k, levels)
    }
    fn finish(&mut self) -> Rgba {
        self.acc.rgba()
    }
}

/// Up to [`Batch::N`] segments' level pairs and lengths: their table entries are read
/// together when the batch is composited, so that the reads overlap.
struct Batch {
    pair: [u16; Batch::N],
    x: [f32; Batch::N],
    q: usize,
}

impl Batch {
    const N: usize = 32;
    fn new() -> Self {
        Batch {
            pair: [0; Batch::N],
            x: [0.0; Batch::N],
            q: 0,
        }
    }
}

impl Pre<'_> {
    /// The knots of one run (with `level(i)`, knot `i`'s level), front to back: the segments
    /// the TF leaves clear are passed over on their levels alone (two reads each, the knots'
    /// depths not read); the table entries of the others are batched ([`Batch`]) and their
    /// transmittances computed four to a vector instruction. The same arithmetic as
    /// [`Self::segment`], so the same result.
    #[inline]
    fn walk(&mut self, t: &LevelEntries, k: &[Knot], level: impl Fn(usize) -> u8) -> bool {
        let mut b = Batch::new();
        let Some(mut li) = (!k.is_empty()).then(|| level(0)) else {
            return true;
        };
        for i in 1..k.len() {
            let lj = level(i);
            if !t.clear(li, lj) && !self.push(t, &mut b, k, i, li, lj) {
                return false;
            }
            li = lj;
        }
        self.flush(t, &mut b)
    }
    /// [`Self::walk`] on the knots' byte levels `lv` (one per knot): where the TF's clear
    /// ranges are a few intervals, 16 segments' clear tests at a time, as byte-wise vector
    /// operations ([`crate::tf::levels::ClearIntervals::not_clear16`], tested equal to the pair test).
    #[inline]
    fn walk_bytes(&mut self, t: &LevelEntries, k: &[Knot], lv: &[u8]) -> bool {
        let Some(iv) = t.intervals.filter(|_| k.len() == lv.len()) else {
            return self.walk(t, k, |i| lv[i]);
        };
        let mut b = Batch::new();
        let n = k.len();
        let mut i = 1; // the segment from knot i − 1 to knot i
        while i + 16 <= n {
            let w: &[u8; 17] = lv[i - 1..i + 16].try_into().expect("17 levels");
            let nc = iv.not_clear16(w);
            // The segments not clear, as bits, visited lowest first.
            let mut m = nc.iter().enumerate().fold(0u32, |m, (j, &c)| m | ((c as u32) << j));
            while m != 0 {
                let s = i + m.trailing_zeros() as usize;
                m &= m - 1;
                if !self.push(t, &mut b, k, s, lv[s - 1], lv[s]) {
                    return false;
                }
            }
            i += 16;
        }
        while i < n {
            if !t.clear(lv[i - 1], lv[i]) && !self.push(t, &mut b, k, i, lv[i - 1], lv[i]) {
                return false;
            }
            i += 1;
        }
        self.flush(t, &mut b)
    }
    /// Batch the segment from knot `i − 1` (level `li`) to knot `i` (level `lj`), not clear;
    /// `false` once the composite is opaque.
    #[inline(always)]
    fn push(&mut self, t: &LevelEntries, b: &mut Batch, k: &[Knot], i: usize, li: u8, lj: u8) -> bool {
        let l = k[i].t - k[i - 1].t;
        if l > 0.0 {
            let q = b.q & (Batch::N - 1);
            b.pair[q] = pair(li, lj) as u16;
            b.x[q] = l;
            b.q = q + 1;
            if b.q == Batch::N {
                return self.flush(t, b);
            }
        }
        true
    }
    /// Composite the batch (its lengths overwritten with the transmittances) and empty it;
    /// `false` once the composite is opaque. (Not inlined into the walks, whose loops would
    /// otherwise reload this one's constants at every segment.)
    #[inline(never)]
    fn flush(&mut self, t: &LevelEntries, b: &mut Batch) -> bool {
        let q = std::mem::take(&mut b.q);
        let (p, x) = (&b.pair[..q], &mut b.x[..q]);
        for (xq, &pq) in x.iter_mut().zip(p) {
            *xq = t.transmittance(t.entry_at(pq), *xq);
        }
        p.iter().zip(x.iter()).all(|(&pq, &tr)| self.acc.add_entry(t.entry_at(pq), tr))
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
