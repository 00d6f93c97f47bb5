//! MIP from the MM-PRI (seed eq. 9): `max_{s ∈ [f_min, f_max]} T(s)` by one range-max query.

use super::Rgba;
use crate::pri::MmPri;
use crate::tf::RangeMax;
use rayon::prelude::*;

pub fn mip(mm: &MmPri, rm: &RangeMax) -> Vec<Rgba> {
    mm.values
        .par_iter()
        .map(|&v| {
            if MmPri::is_empty_pixel(v) {
                [0.0; 4]
            } else {
                let a = rm.max_alpha(v[0], v[1]);
                [a, a, a, 1.0]
            }
        })
        .collect()
}
