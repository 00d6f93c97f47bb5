//! Local MIP (seed §8.2.3): front to back, the first local maximum of the intensity at or
//! above a threshold; the global maximum (from the MM-PRI) when the intensity never reaches
//! the threshold.
//!
//! Once the intensity reaches the threshold, the walk follows it while it strictly rises and
//! reports the value where it first stops rising (a plateau ends the search too). Along a
//! segment the table is linear between entries, so the points to look at are the entries
//! the segment crosses and its end. With this rule the RLS-PRI gives the same image: every
//! scalar met before has an intensity at most the current peak, so a dropped ray part would
//! have stopped the search at once, which is what a gap between runs does.

use super::{table_points, Accumulator, Rgba};
use crate::spline::Knot;
use crate::tf::RangeMaxTable;

pub(crate) struct Lmip<'a> {
    rm: &'a RangeMaxTable,
    thr: f32,
    above: bool,
    peak: f32,
    done: bool,
    feed_first: bool,
    mm: [f32; 2],
}

impl<'a> Lmip<'a> {
    pub fn new(rm: &'a RangeMaxTable, thr: f32) -> Self {
        Lmip {
            rm,
            thr,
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
            } else {
                self.done = true;
                false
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

impl Accumulator for Lmip<'_> {
    /// Nothing on the knots' range reaches the threshold: the global maximum (of the MM-PRI).
    fn blank(&self, mm: [f32; 2], knots: &[Knot]) -> Option<Rgba> {
        if !super::below(mm, knots, self.thr, true, |a, b| self.rm.max_alpha(a, b)) {
            return None;
        }
        let g = self.rm.max_alpha(mm[0], mm[1]);
        Some([g, g, g, 1.0])
    }
    fn begin(&mut self, mm: [f32; 2], knots: &[Knot]) {
        self.mm = mm;
        if let Some(k) = knots.first() {
            let v = self.rm.table().sample(k.s)[3];
            self.feed(v);
        }
    }
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let mut first = !std::mem::take(&mut self.feed_first);
        if !self.above && self.rm.max_alpha(a.s, b.s) < self.thr {
            return true;
        }
        let table = self.rm.table();
        let mut go = true;
        table_points(table, a, b, |_t, _s, c| {
            if first {
                first = false; // the previous segment's end, already fed
                return true;
            }
            go = self.feed(c[3]);
            go
        });
        go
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
            self.rm.max_alpha(self.mm[0], self.mm[1])
        } else {
            self.peak
        };
        [v, v, v, 1.0]
    }
}
