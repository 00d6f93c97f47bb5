//! MIP from the MM-PRI (seed eq. 9): `max_{s ∈ [f_min, f_max]} T(s)` by one range-max query.

use super::Rgba;
use crate::tf::RangeMaxTable;

#[inline]
pub(crate) fn mip(rm: &RangeMaxTable, lo: f32, hi: f32) -> Rgba {
    let a = rm.max_alpha(lo, hi);
    [a, a, a, 1.0]
}
