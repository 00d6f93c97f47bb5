//! Average intensity along the ray: `∫ a dt / (t_out − t_in)`, from the running integral of
//! the opacity level (exact for linear segments), as grey.

use super::{exact_levels, Accumulator, AccumulatorUser, FastPaths, Rgba, Settings};
use crate::spline::Knot;
use crate::tf::preint::IntegralTable;
use crate::tf::RangeMaxTable;

pub(crate) struct Average<'a> {
    a: &'a IntegralTable<1>,
    sum: f64,
    len: f64,
    first: f64,
    at: Option<(f32, [f64; 1])>,
}

impl<'a> Average<'a> {
    pub fn new(a: &'a IntegralTable<1>) -> Self {
        Average {
            a,
            sum: 0.0,
            len: 0.0,
            first: 0.0,
            at: None,
        }
    }
}

impl Accumulator for Average<'_> {
    fn begin(&mut self, _mm: [f32; 2], knots: &[Knot]) {
        if let (Some(k), Some(last)) = (knots.first(), knots.last()) {
            self.first = self.a.value(k.s as f64)[0];
            self.len = (last.t - k.t) as f64;
        }
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        self.sum += self.a.segment_along(a.s, b.s, (b.t - a.t) as f64, &mut self.at)[0];
        true
    }
    fn run(&mut self, k: &[Knot]) -> bool {
        self.sum += self.a.sum_along(k, &mut self.at)[0];
        true
    }
    /// The mean over the ray's length, from its first knot to its last (set in `begin`).
    fn finish(&mut self) -> Rgba {
        let v = if self.len > 0.0 { self.sum / self.len } else { self.first } as f32;
        [v, v, v, 1.0]
    }
}

impl FastPaths for Average<'_> {
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        let Some(v) = self.a.sum_levels(k, levels) else {
            return self.run(k);
        };
        self.sum += v[0];
        true
    }
}

/// What a TF edit builds for `average`: the running integrals of the opacity along the ray
/// (on few levels, at exactly those levels).
pub(crate) struct Tables {
    integral: IntegralTable<1>,
}

impl Tables {
    pub(super) fn new(rm: &RangeMaxTable, s: &Settings) -> Self {
        let a = IntegralTable::new(rm.table(), |c, _| [c[3] as f64]);
        let integral = match exact_levels(s) {
            Some(l) => a.at_levels(l),
            None => a,
        };
        Tables { integral }
    }
    pub(super) fn run<U: AccumulatorUser>(&self, user: U) -> U::Out {
        user.run(false, || Average::new(&self.integral))
    }
}
