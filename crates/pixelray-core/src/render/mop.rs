//! MOP (seed §7.3.1): the colour of the TF where the maximum opacity on `[f_min, f_max]` is
//! reached, with the user's tie rule, premultiplied by that opacity.

use super::{per_mm_pixel, Rgba};
use crate::pri::MmPri;
use crate::tf::RangeMax;

pub fn mop(mm: &MmPri, rm: &RangeMax) -> Vec<Rgba> {
    per_mm_pixel(mm, |lo, hi| {
        let c = rm.query(lo, hi);
        [c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3]]
    })
}
