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

/// The smallest and largest scalar of `knots` (`(+inf, −inf)` for none). Four running pairs
/// (one chain of dependent comparisons each, which the CPU overlaps), merged at the end.
pub(crate) fn min_max(knots: &[Knot]) -> [f32; 2] {
    let (mut lo, mut hi) = ([f32::INFINITY; 4], [f32::NEG_INFINITY; 4]);
    let chunks = knots.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for i in 0..4 {
            lo[i] = lo[i].min(c[i].s);
            hi[i] = hi[i].max(c[i].s);
        }
    }
    for (i, k) in rest.iter().enumerate() {
        lo[i] = lo[i].min(k.s);
        hi[i] = hi[i].max(k.s);
    }
    [lo[0].min(lo[1]).min(lo[2].min(lo[3])), hi[0].max(hi[1]).max(hi[2].max(hi[3]))]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_max_of_every_length_equals_a_plain_fold() {
        for n in 0..40usize {
            let k: Vec<Knot> = (0..n)
                .map(|i| Knot {
                    t: i as f32,
                    s: ((i * 37 + n * 11) % 23) as f32 / 22.0,
                })
                .collect();
            let want = k
                .iter()
                .fold([f32::INFINITY, f32::NEG_INFINITY], |[lo, hi], k| [lo.min(k.s), hi.max(k.s)]);
            assert_eq!(min_max(&k), want, "{n} knots");
        }
    }
}
