//! Average intensity along the ray: `∫ a dt / (t_out − t_in)`, from the running integral of
//! the opacity level (exact for linear segments), as grey.

use super::{Accumulator, Rgba};
use crate::spline::Knot;
use crate::tf::preint::IntegralTable;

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
        if let Some(k) = knots.first() {
            self.first = self.a.value(k.s as f64)[0];
        }
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let l = (b.t - a.t) as f64;
        self.sum += self.a.segment_along(a.s, b.s, l, &mut self.at)[0];
        self.len += l;
        true
    }
    fn run(&mut self, k: &[Knot]) -> bool {
        self.sum += self.a.sum_along(k, &mut self.at)[0];
        // The segments' lengths, summed in the order `segment` sums them.
        self.len += k.windows(2).fold(0.0, |acc, w| acc + (w[1].t - w[0].t) as f64);
        true
    }
    fn finish(&mut self) -> Rgba {
        let v = if self.len > 0.0 { self.sum / self.len } else { self.first } as f32;
        [v, v, v, 1.0]
    }
}
