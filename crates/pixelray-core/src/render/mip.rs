//! MIP from the MM-PRI (seed eq. 9): `max_{s ∈ [f_min, f_max]} T(s)` by one range-max query.

use super::{per_mm_pixel, Rgba};
use crate::pri::MmPri;
use crate::tf::RangeMax;

pub fn mip(mm: &MmPri, rm: &RangeMax) -> Vec<Rgba> {
    per_mm_pixel(mm, |lo, hi| {
        let a = rm.max_alpha(lo, hi);
        [a, a, a, 1.0]
    })
}
