//! MOP (seed §7.3.1): the colour of the TF where the maximum opacity on `[f_min, f_max]` is
//! reached, with the user's tie rule, premultiplied by that opacity.

use super::Rgba;
use crate::tf::RangeMaxTable;

#[inline]
pub(crate) fn mop(rm: &RangeMaxTable, lo: f32, hi: f32) -> Rgba {
    let c = rm.query(lo, hi);
    [c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3]]
}
