//! MinIP from the MM-PRI: `min_{s ∈ [f_min, f_max]} T(s)` by one range-min query (the same
//! tables over negated opacity), as grey.

use super::Rgba;
use crate::tf::RangeMaxTable;

#[inline]
pub(crate) fn minip(rmin: &RangeMaxTable, lo: f32, hi: f32) -> Rgba {
    let a = rmin.max_alpha(lo, hi);
    [a, a, a, 1.0]
}
