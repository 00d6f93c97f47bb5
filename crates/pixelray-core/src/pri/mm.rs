//! MM-PRI: per-pixel `(min, max)` over a ray's original knots (seed §7.1). The extrema of a
//! linear spline lie on its knots. A ray that misses the volume is empty: `min > max`
//! (stored as `(+inf, -inf)`).

use crate::spline::Knot;

#[derive(Debug, Clone, PartialEq)]
pub struct MmPri {
    pub image_px: usize,
    /// Row-major `(min, max)` per pixel.
    pub values: Vec<[f32; 2]>,
}

impl MmPri {
    /// Also true for NaN pairs (how the Python API marks empty pixels).
    #[inline]
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    pub fn is_empty_pixel(v: [f32; 2]) -> bool {
        !(v[0] <= v[1])
    }
}

pub(crate) fn min_max(knots: &[Knot]) -> [f32; 2] {
    knots
        .iter()
        .fold([f32::INFINITY, f32::NEG_INFINITY], |[lo, hi], k| [lo.min(k.s), hi.max(k.s)])
}
