//! MOP (seed §7.3.1): the colour of the TF where the maximum opacity on `[f_min, f_max]` is
//! reached, with the user's tie rule, premultiplied by that opacity.

use super::Rgba;
use crate::pri::MmPri;
use crate::tf::RangeMax;
use rayon::prelude::*;

pub fn mop(mm: &MmPri, rm: &RangeMax) -> Vec<Rgba> {
    mm.values
        .par_iter()
        .map(|&v| {
            if MmPri::is_empty_pixel(v) {
                [0.0; 4]
            } else {
                let c = rm.query(v[0], v[1]);
                [c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3]]
            }
        })
        .collect()
}
