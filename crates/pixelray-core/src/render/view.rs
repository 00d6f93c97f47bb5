//! One view sample's PRIs as a renderer reads them, and the scalar levels and level pairs
//! of its fast paths.

use super::*;

/// One view sample's PRIs as a renderer reads them.
#[derive(Debug, Clone, Copy)]
pub struct PriView<'a> {
    pub mm: &'a MmPri,
    pub ls: Option<&'a LsPri>,
    pub rls: Option<&'a RlsPri>,
    /// Bounding-sphere diameter (world units): depth `u = t / diameter`.
    pub diameter: f64,
    /// Precomputed knot offsets ([`knot_offsets`]) of the LS- and RLS-PRI, if kept.
    pub ls_offsets: Option<&'a [u64]>,
    pub rls_offsets: Option<&'a [u64]>,
    /// The view's [`median_segment_length`], if kept (it does not change with the TF).
    pub segment_length: Option<f64>,
    /// The MM-PRI's [`level_pairs`] and their number of levels, if kept: MM modes with a
    /// level table at that many levels then read it once per pixel with no arithmetic.
    pub level_pairs: Option<(usize, &'a [u32])>,
    /// The LS- and RLS-PRI knots' [`KnotLevels`], if kept: spline modes with tables at that
    /// many levels then read a byte per knot, not its scalar, and a pixel's level range at once.
    pub ls_levels: Option<LevelView<'a>>,
    pub rls_levels: Option<LevelView<'a>>,
}

/// The scalar level of `v` among `l` levels, as the level tables index it.
#[inline]
pub(super) fn level_index(v: f32, l: usize) -> usize {
    ((v * (l - 1) as f32 + 0.5) as usize).min(l - 1)
}

/// One channel of a premultiplied float image in 8 bits: `round(clamp(v, 0, 1) · 255)`.
#[inline]
pub fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// [`to_u8`] on the four channels (on x86-64, as one SSE2 vector: the same operations, and
/// a NaN gives 0 alike).
#[inline]
pub(super) fn rgba8(c: Rgba) -> [u8; 4] {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64.
    unsafe {
        use std::arch::x86_64::*;
        // `max` gives its second operand where the first is NaN: 0, as `clamp` then `as u8`.
        let v = _mm_min_ps(_mm_max_ps(_mm_loadu_ps(c.as_ptr()), _mm_setzero_ps()), _mm_set1_ps(1.0));
        let i = _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(v, _mm_set1_ps(255.0)), _mm_set1_ps(0.5)));
        let b = _mm_packus_epi16(_mm_packs_epi32(i, i), _mm_setzero_si128());
        (_mm_cvtsi128_si32(b) as u32).to_le_bytes()
    }
    #[cfg(not(target_arch = "x86_64"))]
    c.map(to_u8)
}

/// Level pairs `i ≤ j` of `l` levels: the upper triangle.
#[inline]
pub(super) fn pair_count(l: usize) -> usize {
    l * (l + 1) / 2
}

/// Where the level pair `i ≤ j` of `l` levels sits: row by row through the upper triangle.
#[inline]
pub(super) fn pair_index(i: usize, j: usize, l: usize) -> usize {
    i * l - i * i.saturating_sub(1) / 2 + (j - i)
}

/// A pixel that misses the volume in [`level_pairs`].
pub const NO_PAIR: u32 = u32::MAX;

/// Per pixel of `mm`, the index of its (min, max) pair of scalar levels among `levels`
/// (≤ [`MAX_LEVELS`]) in the MM modes' level tables (the upper triangle, row by row), or
/// [`NO_PAIR`]. It does not depend on the TF, so a viewer
/// computes it once per view sample.
pub fn level_pairs(mm: &MmPri, levels: usize) -> Result<Vec<u32>> {
    if !(2..=MAX_LEVELS).contains(&levels) {
        return Err(Error::InvalidParameter(format!(
            "level pairs need 2..{MAX_LEVELS} levels, not {levels}"
        )));
    }
    Ok(mm
        .values
        .par_iter()
        .map(|&m| {
            if MmPri::is_empty_pixel(m) {
                NO_PAIR
            } else {
                let (i, j) = (level_index(m[0], levels), level_index(m[1], levels));
                pair_index(i.min(j), i.max(j), levels) as u32
            }
        })
        .collect())
}

impl<'a> PriView<'a> {
    pub fn new(mm: &'a MmPri, ls: Option<&'a LsPri>, rls: Option<&'a RlsPri>, diameter: f64) -> Self {
        PriView {
            mm,
            ls,
            rls,
            diameter,
            ls_offsets: None,
            rls_offsets: None,
            segment_length: None,
            level_pairs: None,
            ls_levels: None,
            rls_levels: None,
        }
    }
}

/// One pixel as [`Accumulator::render_lanes`] reads it: its `n` knots' byte levels and the
/// lengths of the segments ending at them ([`KnotLevels::lengths`]), the first `n` of
/// `levels` and `lengths`, which may go on with other pixels' (a walk may read past its
/// pixel's knots there, and ignore what it reads).
#[derive(Clone, Copy)]
pub(crate) struct LevelPixel<'a> {
    pub levels: &'a [u8],
    pub lengths: &'a [u16],
    pub n: usize,
}

/// The most pixels [`Accumulator::render_lanes`] renders together.
pub(crate) const MAX_LANES: usize = 16;

/// A thread's buffers for [`Accumulator::render_lanes`], kept from one call to the next:
/// per lane, a batch of its segments' table entries (byte offsets) and scaled lengths, and
/// where its pixels end in the batch (per position, a bit per lane, and the pixels). Only the
/// accumulator that renders with them writes them.
#[derive(Default)]
pub(crate) struct LaneScratch {
    /// Byte offsets of entries in the level-pair table, every one below `PAIRS · 16` (zero,
    /// or a level pair's times 16: the lanes read the table at them without a check).
    pub entry: Vec<u32>,
    pub len: Vec<f32>,
    pub ev_at: Vec<u32>,
    pub ev_px: Vec<u32>,
    /// For the running sums' walk ([`crate::tf::pair_sums::sum_codes`]).
    pub sums: crate::tf::pair_sums::SumScratch,
}

impl LaneScratch {
    /// Room for `n` segments' entries and lengths and `events` events (all cleared when
    /// the room changes).
    #[inline]
    pub fn fit(&mut self, n: usize, events: usize) {
        if self.entry.len() != n || self.ev_px.len() != events {
            self.entry = vec![0; n];
            self.len = vec![0.0; n];
            self.ev_at = vec![0; events];
            self.ev_px = vec![0; events];
        }
    }
}
