//! Scalars on a few levels (an 8-bit store's `i / (L − 1)`, `L ≤ 256`): each knot's level as
//! one byte, and the tables that a TF edit fills per level pair so that a segment reads one
//! entry with no arithmetic on its scalars.
//!
//! Level-pair tables have [`PAIRS`] entries at [`pair`]`(i, j) = ((j − i) mod 256)·256 + i`:
//! by (wrapped) diagonals, so that the pairs of neighbouring segments of a smooth ray, whose
//! `j − i` is small and changes slowly, share cache lines (a row-major table puts them a row
//! apart), and the index of two bytes is always in bounds.

use super::RangeMaxTable;
use crate::spline::Knot;
use crate::{Error, Result};
use rayon::prelude::*;

/// The most levels a level-pair table holds.
pub const MAX_LEVELS: usize = 256;

/// The entries of a level-pair table.
pub const PAIRS: usize = MAX_LEVELS * MAX_LEVELS;

/// Where the level pair `(i, j)` (front, back) sits in a level-pair table.
#[inline(always)]
pub fn pair(i: u8, j: u8) -> usize {
    ((j.wrapping_sub(i) as usize) << 8) | i as usize
}

/// The levels a view's level indexes and a renderer's level tables are made on, for scalars
/// on `levels` levels (`None`: floats): their own where they are at most [`MAX_LEVELS`] (the
/// scalars sit exactly on them), else [`MAX_LEVELS`] (each scalar is read as its nearest
/// level, [`level_of`]).
pub fn table_levels(levels: Option<usize>) -> Option<usize> {
    levels.map(|l| l.min(MAX_LEVELS))
}

/// The level (of `m`) a scalar on the levels `i / (m − 1)` sits on.
#[inline]
pub fn level_of(s: f32, m: usize) -> usize {
    ((s.clamp(0.0, 1.0) * (m - 1) as f32 + 0.5) as i32 as usize).min(m - 1)
}

/// Each knot's scalar level among `levels` (2 ..= [`MAX_LEVELS`]): one byte per knot, in the
/// knots' order. It does not depend on the TF, so a viewer computes it once per view sample.
pub fn knot_levels(knots: &[Knot], levels: usize) -> Result<Vec<u8>> {
    if !(2..=MAX_LEVELS).contains(&levels) {
        return Err(Error::InvalidParameter(format!(
            "knot levels need 2..{MAX_LEVELS} levels, not {levels}"
        )));
    }
    let mut out = vec![0u8; knots.len()];
    out.par_chunks_mut(1 << 16).zip(knots.par_chunks(1 << 16)).for_each(|(o, k)| {
        for (o, k) in o.iter_mut().zip(k) {
            *o = level_of(k.s, levels) as u8;
        }
    });
    Ok(out)
}

/// The scalar of level `l` among `m`, `l / (m − 1)`, as the renderers compute it.
#[inline(always)]
pub fn level_scalar(l: u8, m: usize) -> f32 {
    l as f32 / (m - 1) as f32
}

/// Put every knot's scalar exactly on its nearest of `m` levels ([`level_scalar`]): a store's
/// decoding (`code × (1 / (m − 1))`) can sit a float step off it. On snapped knots the
/// renderers may read a knot's scalar from its level alone ([`KnotLevels::exact`]).
pub fn snap_to_levels(knots: &mut [Knot], m: usize) -> Result<()> {
    if !(2..=MAX_LEVELS).contains(&m) {
        return Err(Error::InvalidParameter(format!("knot levels need 2..{MAX_LEVELS} levels, not {m}")));
    }
    knots.par_chunks_mut(1 << 16).for_each(|k| {
        for k in k {
            k.s = level_scalar(level_of(k.s, m) as u8, m);
        }
    });
    Ok(())
}

/// A view's knots on few levels, made once per view sample (it does not depend on the TF):
/// each knot's level as a byte ([`knot_levels`]) and each pixel's smallest and largest level,
/// so a render asks for a pixel's scalar range in O(1).
#[derive(Debug, Clone)]
pub struct KnotLevels {
    pub m: usize,
    pub knots: Vec<u8>,
    /// Per pixel (row-major), `[lo, hi]`; `[255, 0]` for a pixel with no knots.
    pub pixels: Vec<[u8; 2]>,
    /// Whether every knot's scalar is exactly its level's ([`level_scalar`], after
    /// [`snap_to_levels`]): a renderer may then take the scalar from the byte.
    pub exact: bool,
    /// Per knot `x ≥ 1`, the [`length_code`] of `t[x] − t[x − 1]`: the length of the segment
    /// ending at it (at a pixel's first knot a difference to the previous pixel's last, which
    /// no segment has); 0 at knot 0. A render that needs only the segments' lengths and
    /// levels reads these and the bytes, not the knots (two bytes a knot, not four: a view's
    /// lengths are the largest array a TF edit reads).
    pub lengths: Vec<u16>,
}

/// A segment length in 16 bits: 6 exponent bits and the 10 leading fraction bits of the
/// float (11 significant bits, the length rounded half up: relative error at most 2⁻¹¹),
/// for lengths from 2⁻³¹ to under 2³² world units (longer ones get the largest code);
/// 0 for lengths below that (or not above zero). The emission–absorption projection on the
/// level-pair table composites the length the code gives ([`length_of_code`]), however its
/// knots are read.
#[inline]
pub fn length_code(l: f32) -> u16 {
    // Rounded at the 10th fraction bit (a carry moves into the exponent), then the biased
    // exponent less 95: 1 ..= 63 for 2⁻³¹ ..= 2³¹ (code `f << 10` is 2^(f − 32)). Without
    // branches (selects), so that a loop of them vectorises; `r` does not wrap for `l > 0`.
    let r = l.to_bits().wrapping_add(1 << 12);
    let field = (r >> 23) as i32 - 95;
    let code = (((field.clamp(0, 63) as u32) << 10) | ((r >> 13) & 0x3ff)) as u16;
    let code = if field > 63 { u16::MAX } else { code };
    if (field < 1) | l.is_nan() | (l <= 0.0) {
        0
    } else {
        code
    }
}

/// The float of a [`length_code`] times 2⁻⁹⁵: `code << 13` as the bits of an `f32` (exactly
/// zero for code 0). Times [`LENGTH_CODE_SCALE`] it is the length; a render multiplies it
/// once, by that times its own factor (exact: a power of two).
#[inline(always)]
pub fn length_bits(code: u16) -> f32 {
    f32::from_bits((code as u32) << 13)
}

/// 2⁹⁵: [`length_bits`] times this is the length a [`length_code`] stands for.
pub const LENGTH_CODE_SCALE: f32 = 39_614_081_257_132_168_796_771_975_168.0;

/// The length a [`length_code`] stands for.
#[inline]
pub fn length_of_code(code: u16) -> f32 {
    length_bits(code) * LENGTH_CODE_SCALE
}

/// Knots per parallel task of [`level_pass`].
const LEVEL_CHUNK: usize = 1 << 16;

/// In one parallel pass over `knots`: each knot's level among `m` ([`knot_levels`]), the
/// [`length_code`] of the segment ending at it (0 at knot 0), and whether every scalar sits
/// exactly on its level.
fn level_pass(knots: &[Knot], m: usize) -> (Vec<u8>, Vec<u16>, bool) {
    let n = knots.len();
    let (mut lv, mut lengths) = (vec![0u8; n], vec![0u16; n]);
    let exact = knots
        .par_chunks(LEVEL_CHUNK)
        .zip(lv.par_chunks_mut(LEVEL_CHUNK))
        .zip(lengths.par_chunks_mut(LEVEL_CHUNK))
        .enumerate()
        .map(|(c, ((k, l), len))| {
            // The knot before the task's first (none before knot 0: a NaN length codes 0).
            let before = if c == 0 { f32::NAN } else { knots[c * LEVEL_CHUNK - 1].t };
            #[cfg(target_arch = "x86_64")]
            if crate::lanes::avx2() {
                // SAFETY: the CPU has AVX2.
                return unsafe { level_chunk_avx2(k, before, m, l, len) };
            }
            level_chunk(k, before, m, l, len)
        })
        .reduce(|| true, |a, b| a && b);
    (lv, lengths, exact)
}

/// [`level_pass`] over one task's knots `k` (`before`: the knot before the first's depth)
/// into its levels `l` and length codes `len`: whether every scalar is on its level. Knot
/// by knot with nothing carried from one to the next but that conjunction, so that the loop
/// vectorises.
#[inline(always)]
fn level_chunk(k: &[Knot], before: f32, m: usize, l: &mut [u8], len: &mut [u16]) -> bool {
    let (l, len) = (&mut l[..k.len()], &mut len[..k.len()]);
    let mut exact = true;
    for x in 0..k.len() {
        let v = level_of(k[x].s, m) as u8;
        exact &= k[x].s == level_scalar(v, m);
        l[x] = v;
        len[x] = length_code(k[x].t - if x == 0 { before } else { k[x - 1].t });
    }
    exact
}

/// [`level_chunk`] compiled for AVX2: the same operations, eight knots a vector.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn level_chunk_avx2(k: &[Knot], before: f32, m: usize, l: &mut [u8], len: &mut [u16]) -> bool {
    level_chunk(k, before, m, l, len)
}

/// A borrowed [`KnotLevels`], as a [`crate::render::PriView`] holds it.
#[derive(Debug, Clone, Copy)]
pub struct LevelView<'a> {
    pub m: usize,
    pub knots: &'a [u8],
    pub pixels: &'a [[u8; 2]],
    pub exact: bool,
    pub lengths: &'a [u16],
}

impl KnotLevels {
    /// The levels among `m` of `knots`, laid out as `counts` (knots per pixel, row-major) and
    /// `offsets` (each pixel's first knot, [`crate::pri::knot_offsets`]) say.
    pub fn new(knots: &[Knot], counts: &[u32], offsets: &[u64], m: usize) -> Result<Self> {
        if counts.len() != offsets.len() {
            return Err(Error::InvalidParameter(format!(
                "{} knot counts for {} offsets",
                counts.len(),
                offsets.len()
            )));
        }
        if counts.iter().zip(offsets).any(|(&c, &o)| o + c as u64 > knots.len() as u64) {
            return Err(Error::InvalidParameter("a pixel's knots run past the knots given".into()));
        }
        if !(2..=MAX_LEVELS).contains(&m) {
            return Err(Error::InvalidParameter(format!("knot levels need 2..{MAX_LEVELS} levels, not {m}")));
        }
        let (lv, lengths, exact) = level_pass(knots, m);
        let pixels = counts
            .par_iter()
            .zip(offsets.par_iter())
            .map(|(&c, &o)| {
                let l = &lv[o as usize..o as usize + c as usize];
                l.iter().fold([u8::MAX, 0], |[lo, hi], &v| [lo.min(v), hi.max(v)])
            })
            .collect();
        Ok(KnotLevels {
            m,
            knots: lv,
            pixels,
            exact,
            lengths,
        })
    }
    /// Put `knots` (those these levels were made of) exactly on their levels, as
    /// [`snap_to_levels`] does, from the levels found: nothing to do where they already are.
    pub fn snap(&mut self, knots: &mut [Knot]) {
        assert_eq!(knots.len(), self.knots.len(), "the knots of these levels");
        if self.exact {
            return;
        }
        let m = self.m;
        let on: Vec<f32> = (0..m).map(|l| level_scalar(l as u8, m)).collect();
        knots
            .par_chunks_mut(LEVEL_CHUNK)
            .zip(self.knots.par_chunks(LEVEL_CHUNK))
            .for_each(|(k, l)| {
                for (k, &l) in k.iter_mut().zip(l) {
                    k.s = on[l as usize];
                }
            });
        self.exact = true;
    }
    pub fn view(&self) -> LevelView<'_> {
        LevelView {
            m: self.m,
            knots: &self.knots,
            pixels: &self.pixels,
            exact: self.exact,
            lengths: &self.lengths,
        }
    }
}

/// The clear test of the 16 segments ending at knots `i .. i + 16` among a pixel's `n` knots
/// (those past its last knot masked off): bit `j` set where segment `i + j` is not clear. `lv`
/// holds the pixel's levels and may go on past them (other pixels', read and masked off).
#[inline(always)]
pub fn window16(iv: &ClearMask16, lv: &[u8], i: usize, n: usize) -> u32 {
    let past = if n - i >= 16 { 0xffff } else { (1 << (n - i)) - 1 };
    if i + 16 <= lv.len() {
        let w: &[u8; 17] = lv[i - 1..i + 16].try_into().expect("17 levels");
        return iv.not_clear(w) & past;
    }
    // At the end of the levels, from a copy padded with the pixel's last level.
    let r = n - i;
    let mut wb = [lv[n - 1]; 17];
    wb[..=r].copy_from_slice(&lv[i - 1..n]);
    iv.not_clear(&wb) & past
}

/// Which scalar ranges between `m` levels `i / (m − 1)` a TF leaves clear (zero opacity on the
/// whole range): per level, the last level the clear range from it reaches. From `m` point
/// and `m − 1` cell range-max queries; a pair's test is two reads.
#[derive(Debug, Clone)]
pub struct ClearRanges {
    /// `reach[i]`: the largest `j ≥ i` with `[i, j]` clear, or `i − 1` where level `i` is
    /// not; at least [`MAX_LEVELS`] entries (those past `m` are never clear).
    reach: Vec<i32>,
}

impl ClearRanges {
    pub fn new(rm: &RangeMaxTable, m: usize) -> Self {
        let g = |i: usize| i as f32 / (m - 1).max(1) as f32;
        let mut reach: Vec<i32> = (0..m.max(MAX_LEVELS)).map(|i| i as i32 - 1).collect();
        for i in (0..m).rev() {
            if rm.max_alpha(g(i), g(i)) > 0.0 {
                continue;
            }
            reach[i] = if i + 1 < m && rm.max_alpha(g(i), g(i + 1)) <= 0.0 {
                reach[i + 1]
            } else {
                i as i32
            };
        }
        ClearRanges { reach }
    }
    /// Whether the range between levels `i` and `j` (either order) is clear.
    #[inline]
    pub fn clear(&self, i: usize, j: usize) -> bool {
        self.reach[i.min(j)] >= i.max(j) as i32
    }
    /// The clear ranges on the first [`MAX_LEVELS`] levels as at most [`CLEAR_INTERVALS`]
    /// intervals `[a, b]` of levels (a pair is clear exactly when both lie in one), when they
    /// are that few (a TF is clear on a few scalar ranges). Unused slots are `[255, 0]`, which
    /// no pair lies in.
    pub fn intervals(&self) -> Option<ClearIntervals> {
        let mut iv = ClearIntervals {
            lo: [u8::MAX; CLEAR_INTERVALS],
            hi: [0; CLEAR_INTERVALS],
        };
        let mut n = 0;
        for a in 0..MAX_LEVELS {
            let b = self.reach[a];
            if b >= a as i32 && (a == 0 || self.reach[a - 1] < a as i32) {
                if n == CLEAR_INTERVALS {
                    return None;
                }
                iv.lo[n] = a as u8;
                iv.hi[n] = b.min(MAX_LEVELS as i32 - 1) as u8;
                n += 1;
            }
        }
        Some(iv)
    }
    /// The reaches of the first [`MAX_LEVELS`] levels, for loops over byte levels.
    #[inline]
    pub fn bytes(&self) -> &[i32; MAX_LEVELS] {
        self.reach[..MAX_LEVELS].try_into().expect("at least MAX_LEVELS reaches")
    }
}

/// Most intervals [`ClearRanges::intervals`] gives.
pub const CLEAR_INTERVALS: usize = 4;

/// A TF's clear ranges on byte levels as a few intervals ([`ClearRanges::intervals`]), so that
/// the clear test of 16 segments is a few byte-wise vector operations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClearIntervals {
    pub lo: [u8; CLEAR_INTERVALS],
    pub hi: [u8; CLEAR_INTERVALS],
}

impl ClearIntervals {
    /// For the 16 segments between the 17 levels `w`: 1 where the segment is not clear.
    #[inline(always)]
    pub fn not_clear16(&self, w: &[u8; 17]) -> [u8; 16] {
        let mut out = [0u8; 16];
        for j in 0..16 {
            let (a, b) = (w[j], w[j + 1]);
            let (lo, hi) = (a.min(b), a.max(b));
            let mut clear = 0u8;
            for k in 0..CLEAR_INTERVALS {
                clear |= ((lo >= self.lo[k]) & (hi <= self.hi[k])) as u8;
            }
            out[j] = clear ^ 1;
        }
        out
    }
    /// [`Self::not_clear16`] as bits (segment `j` at bit `j`), see [`ClearMask16`].
    #[inline(always)]
    pub fn not_clear_mask16(&self, w: &[u8; 17]) -> u32 {
        self.mask16().not_clear(w)
    }
    /// The intervals prepared for [`ClearMask16::not_clear`] (once per walk, not per test).
    #[inline(always)]
    pub fn mask16(&self) -> ClearMask16 {
        // Unused slots (`[255, 0]`) hold no pair: only the used ones are tested.
        let n = (0..CLEAR_INTERVALS).take_while(|&k| self.lo[k] <= self.hi[k]).count();
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of x86-64.
        unsafe {
            use std::arch::x86_64::*;
            ClearMask16 {
                n,
                lo: self.lo.map(|v| _mm_set1_epi8(v as i8)),
                hi: self.hi.map(|v| _mm_set1_epi8(v as i8)),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        ClearMask16 { n, iv: *self }
    }
}

/// [`ClearIntervals`] ready for the clear test of 16 segments: with SSE2 (every x86-64 CPU
/// has it) a few byte-wise vector instructions per used interval, the intervals' bytes
/// broadcast once.
#[derive(Clone, Copy)]
pub struct ClearMask16 {
    n: usize,
    #[cfg(target_arch = "x86_64")]
    lo: [std::arch::x86_64::__m128i; CLEAR_INTERVALS],
    #[cfg(target_arch = "x86_64")]
    hi: [std::arch::x86_64::__m128i; CLEAR_INTERVALS],
    #[cfg(not(target_arch = "x86_64"))]
    iv: ClearIntervals,
}

impl std::fmt::Debug for ClearMask16 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ClearMask16 {{ {} intervals }}", self.n)
    }
}

impl ClearMask16 {
    /// For the 16 segments between the 17 levels `w`: bit `j` set where segment `j` is not
    /// clear ([`ClearIntervals::not_clear16`]).
    #[inline(always)]
    pub fn not_clear(&self, w: &[u8; 17]) -> u32 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of x86-64; the loads read `w[0..16]` and `w[1..17]`.
        unsafe {
            use std::arch::x86_64::*;
            let a = _mm_loadu_si128(w.as_ptr() as *const __m128i);
            let b = _mm_loadu_si128(w.as_ptr().add(1) as *const __m128i);
            self.not_clear_lo_hi(_mm_min_epu8(a, b), _mm_max_epu8(a, b))
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = self.n;
            self.iv
                .not_clear16(w)
                .iter()
                .enumerate()
                .fold(0u32, |m, (j, &c)| m | ((c as u32) << j))
        }
    }
}

impl ClearMask16 {
    /// For the 16 level ranges of bytes `lo[j] ..= hi[j]`: bit `j` set where range `j` is
    /// not clear (one interval, the common case, without a loop).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn not_clear_lo_hi(&self, lo: std::arch::x86_64::__m128i, hi: std::arch::x86_64::__m128i) -> u32 {
        // SAFETY: SSE2 is part of x86-64.
        unsafe {
            use std::arch::x86_64::*;
            // lo ≥ the interval's low end and hi ≤ its high end, unsigned.
            let inside = |k: usize| {
                let above = _mm_cmpeq_epi8(_mm_max_epu8(lo, self.lo[k]), lo);
                let below = _mm_cmpeq_epi8(_mm_min_epu8(hi, self.hi[k]), hi);
                _mm_and_si128(above, below)
            };
            let clear = match self.n {
                0 => _mm_setzero_si128(),
                1 => inside(0),
                n => (1..n.min(CLEAR_INTERVALS)).fold(inside(0), |c, k| _mm_or_si128(c, inside(k))),
            };
            !(_mm_movemask_epi8(clear) as u32) & 0xffff
        }
    }
    /// For 16 level ranges `[lo, hi]` (lo ≤ hi): bit `j` set where range `j` is not clear.
    #[inline(always)]
    pub fn not_clear_ranges(&self, r: &[[u8; 2]; 16]) -> u32 {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2 is part of x86-64; the loads read the 32 bytes of `r`.
        unsafe {
            use std::arch::x86_64::*;
            let a = _mm_loadu_si128(r.as_ptr() as *const __m128i);
            let b = _mm_loadu_si128(r.as_ptr().add(8) as *const __m128i);
            // The low bytes of the 16-bit pairs, then the high ones.
            let low = _mm_set1_epi16(0xff);
            let lo = _mm_packus_epi16(_mm_and_si128(a, low), _mm_and_si128(b, low));
            let hi = _mm_packus_epi16(_mm_srli_epi16::<8>(a), _mm_srli_epi16::<8>(b));
            self.not_clear_lo_hi(lo, hi)
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = self.n;
            r.iter().enumerate().fold(0u32, |m, (j, &[lo, hi])| {
                let clear = (0..CLEAR_INTERVALS).any(|k| lo >= self.iv.lo[k] && hi <= self.iv.hi[k]);
                m | ((!clear as u32) << j)
            })
        }
    }
}

/// The smallest and largest of 17 byte levels (the ends of 16 segments): with SSE2 (every
/// x86-64 CPU has it) a few vector instructions.
#[inline(always)]
pub fn level_range17(w: &[u8; 17]) -> (u8, u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64; the loads read `w[0..16]` and `w[1..17]`.
    unsafe {
        use std::arch::x86_64::*;
        let a = _mm_loadu_si128(w.as_ptr() as *const __m128i);
        let b = _mm_loadu_si128(w.as_ptr().add(1) as *const __m128i);
        let (mut lo, mut hi) = (_mm_min_epu8(a, b), _mm_max_epu8(a, b));
        lo = _mm_min_epu8(lo, _mm_srli_si128::<8>(lo));
        hi = _mm_max_epu8(hi, _mm_srli_si128::<8>(hi));
        lo = _mm_min_epu8(lo, _mm_srli_si128::<4>(lo));
        hi = _mm_max_epu8(hi, _mm_srli_si128::<4>(hi));
        lo = _mm_min_epu8(lo, _mm_srli_si128::<2>(lo));
        hi = _mm_max_epu8(hi, _mm_srli_si128::<2>(hi));
        lo = _mm_min_epu8(lo, _mm_srli_si128::<1>(lo));
        hi = _mm_max_epu8(hi, _mm_srli_si128::<1>(hi));
        (_mm_cvtsi128_si32(lo) as u8, _mm_cvtsi128_si32(hi) as u8)
    }
    #[cfg(not(target_arch = "x86_64"))]
    w.iter().fold((u8::MAX, 0), |(lo, hi), &l| (lo.min(l), hi.max(l)))
}

/// The bytes of 16 that are not zero, as bits (byte `j` at bit `j`; RLS run starts).
#[inline(always)]
pub fn set16(w: &[u8; 16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64; the load reads `w`.
    unsafe {
        use std::arch::x86_64::*;
        let zero = _mm_cmpeq_epi8(_mm_loadu_si128(w.as_ptr() as *const __m128i), _mm_setzero_si128());
        !(_mm_movemask_epi8(zero) as u32) & 0xffff
    }
    #[cfg(not(target_arch = "x86_64"))]
    w.iter().enumerate().fold(0u32, |m, (j, &b)| m | (((b != 0) as u32) << j))
}

/// [`ClearRanges::clear`] on byte levels.
#[inline(always)]
pub fn clear_bytes(reach: &[i32; MAX_LEVELS], i: u8, j: u8) -> bool {
    reach[i.min(j) as usize] >= i.max(j) as i32
}

/// The largest opacity of a TF on the scalar range between any two of `m` levels
/// `i / (m − 1)`, from `m` point and `m − 1` cell queries of a range-max function: a sparse
/// table over the cells (the range is the union of its cells), so a level pair's query is two
/// reads of a 9 kB table and gives exactly the range-max function's answer.
#[derive(Debug, Clone)]
pub struct LevelMax {
    m: usize,
    point: Box<[f32; MAX_LEVELS]>,
    /// `cells[k][c]`: the largest over the cells `c .. c + 2^k`.
    cells: Box<[[f32; MAX_LEVELS]; 8]>,
    /// Every pair's answer, `pairs[i · 256 + j]`, where [`Self::with_pairs`] made it (from
    /// the cells): one read. Empty otherwise.
    pairs: Box<[f32]>,
    /// [`Self::beats16`] reads the pairs eight at a time (AVX2, with the pairs).
    vector: bool,
    /// [`Self::clear_cells`], found once: a render's every task asks it (a 1024² view's
    /// two thousand tasks, two or three times each).
    clear: std::sync::OnceLock<Option<ClearIntervals>>,
}

impl LevelMax {
    /// `f(a, b)`: the range max on `[a, b]`; `m` ≤ [`MAX_LEVELS`].
    pub fn new(m: usize, f: impl Fn(f32, f32) -> f32) -> Self {
        assert!((2..=MAX_LEVELS).contains(&m), "{m} levels");
        let g = |i: usize| i as f32 / (m - 1) as f32;
        let mut point = Box::new([0.0; MAX_LEVELS]);
        let mut cells = Box::new([[0.0; MAX_LEVELS]; 8]);
        for i in 0..m {
            point[i] = f(g(i), g(i));
        }
        for c in 0..m - 1 {
            cells[0][c] = f(g(c), g(c + 1));
        }
        for k in 1..8 {
            for c in 0..m - 1 {
                let far = (c + (1 << (k - 1))).min(MAX_LEVELS - 1);
                cells[k][c] = cells[k - 1][c].max(cells[k - 1][far]);
            }
        }
        LevelMax {
            m,
            point,
            cells,
            pairs: Box::new([]),
            vector: false,
            clear: std::sync::OnceLock::new(),
        }
    }
    /// Every pair's answer in a table of 256 kB, for renders that ask per segment: a query is
    /// then one read (the same answer).
    pub fn with_pairs(mut self) -> Self {
        // Row i: the point at i, then running maxima of the cells outwards from it, both
        // ways (the largest over the cells between two levels, as the query's two reads
        // give it: a maximum is exact).
        let mut pairs = vec![0.0f32; MAX_LEVELS * MAX_LEVELS];
        let (m, cells, point) = (self.m, &self.cells[0], &self.point);
        pairs.par_chunks_mut(MAX_LEVELS).enumerate().take(m).for_each(|(i, row)| {
            row[i] = point[i];
            let mut run = f32::NEG_INFINITY;
            for j in i + 1..m {
                run = run.max(cells[j - 1]);
                row[j] = run;
            }
            run = f32::NEG_INFINITY;
            for j in (0..i).rev() {
                run = run.max(cells[j]);
                row[j] = run;
            }
        });
        self.pairs = pairs.into_boxed_slice();
        self.vector = crate::lanes::avx2();
        self
    }
    /// Of the 16 segments between the 17 levels `w`, those whose [`Self::max`] times `d`
    /// is above `best` (bit `j` for segment `j`), where that is a few vector instructions
    /// here (AVX2 and the pairs of [`Self::with_pairs`]); `None` elsewhere.
    #[inline]
    pub fn beats16(&self, w: &[u8; 17], d: f32, best: f32) -> Option<u32> {
        #[cfg(target_arch = "x86_64")]
        if self.vector {
            // SAFETY: the CPU has AVX2 and the pairs are there (`vector`).
            return Some(unsafe { self.beats16_avx2(w, d, best) });
        }
        let _ = (w, d, best);
        None
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn beats16_avx2(&self, w: &[u8; 17], d: f32, best: f32) -> u32 {
        use std::arch::x86_64::*;
        assert_eq!(self.pairs.len(), MAX_LEVELS * MAX_LEVELS);
        let (vd, vb) = (_mm256_set1_ps(d), _mm256_set1_ps(best));
        let mut out = 0;
        for h in [0, 8] {
            // SAFETY: bytes h .. h + 9 of the 17; a pair's index is below 256 · 256.
            let a = _mm256_cvtepu8_epi32(_mm_loadl_epi64(w.as_ptr().add(h) as *const __m128i));
            let b = _mm256_cvtepu8_epi32(_mm_loadl_epi64(w.as_ptr().add(h + 1) as *const __m128i));
            let m = _mm256_i32gather_ps::<4>(self.pairs.as_ptr(), _mm256_or_si256(_mm256_slli_epi32::<8>(a), b));
            let above = _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_mul_ps(m, vd), vb);
            out |= (_mm256_movemask_ps(above) as u32) << h;
        }
        out
    }
    /// The number of levels.
    #[inline]
    pub fn levels(&self) -> usize {
        self.m
    }
    /// The largest opacity between levels `i` and `j` (either order).
    #[inline]
    pub fn max(&self, i: u8, j: u8) -> f32 {
        match self.pairs.get((i as usize) << 8 | j as usize) {
            Some(&v) => v,
            None => self.query(i, j),
        }
    }
    /// The level ranges on which [`Self::max`] is at most zero, as intervals `[a, b]` (a pair
    /// `lo < hi` has that answer exactly when both lie in one): the maximal runs of cells the
    /// TF leaves clear, when there are at most [`CLEAR_INTERVALS`] of them and every level in
    /// them is clear too (a range max is never above zero at a point of a clear cell; where a
    /// function was, `None`). A single level outside them may still be clear.
    pub fn clear_cells(&self) -> Option<ClearIntervals> {
        *self.clear.get_or_init(|| self.find_clear_cells())
    }
    fn find_clear_cells(&self) -> Option<ClearIntervals> {
        let mut iv = ClearIntervals {
            lo: [u8::MAX; CLEAR_INTERVALS],
            hi: [0; CLEAR_INTERVALS],
        };
        let (mut n, mut c) = (0, 0);
        while c + 1 < self.m {
            if self.cells[0][c] > 0.0 || self.cells[0][c].is_nan() {
                c += 1;
                continue;
            }
            let a = c;
            while c + 1 < self.m && self.cells[0][c] <= 0.0 {
                c += 1;
            }
            if n == CLEAR_INTERVALS {
                return None;
            }
            // Cells a .. c − 1 are clear: levels a ..= c.
            if self.point[a..=c].iter().any(|&p| p > 0.0 || p.is_nan()) {
                return None;
            }
            iv.lo[n] = a as u8;
            iv.hi[n] = c as u8;
            n += 1;
        }
        Some(iv)
    }
    /// [`Self::max`] from the sparse table.
    #[inline]
    fn query(&self, i: u8, j: u8) -> f32 {
        let (lo, hi) = (i.min(j) as usize, i.max(j) as usize);
        if lo == hi {
            return self.point[lo];
        }
        let n = hi - lo; // cells lo .. hi − 1
        let k = (usize::BITS - 1 - n.leading_zeros()) as usize;
        self.cells[k & 7][lo].max(self.cells[k & 7][hi - (1 << k)])
    }
    /// [`Self::max`] between two scalars on the levels.
    #[inline]
    pub fn max_on(&self, a: f32, b: f32) -> f32 {
        self.max(level_of(a, self.m) as u8, level_of(b, self.m) as u8)
    }
}

/// Which level pairs a [`LevelMax`] puts at or above a limit (lmip's threshold): per level, the
/// first cell from it whose largest opacity reaches the limit, so a pair's test is one read
/// and one comparison, with exactly the answer of `max(i, j) ≥ limit`.
#[derive(Debug, Clone)]
pub struct LevelsReaching {
    /// `first[l]`: the first cell `c ≥ l` (cells `c .. c + 1`) reaching the limit, or
    /// `MAX_LEVELS` for none.
    first: Box<[u16; MAX_LEVELS]>,
    /// Whether level `l` itself reaches it.
    point: Box<[bool; MAX_LEVELS]>,
}

impl LevelsReaching {
    pub fn new(lm: &LevelMax, limit: f32) -> Self {
        let mut first = Box::new([MAX_LEVELS as u16; MAX_LEVELS]);
        let mut point = Box::new([false; MAX_LEVELS]);
        let mut next = MAX_LEVELS as u16;
        for l in (0..lm.m).rev() {
            if l + 1 < lm.m && lm.cells[0][l] >= limit {
                next = l as u16;
            }
            first[l] = next;
            point[l] = lm.point[l] >= limit;
        }
        LevelsReaching { first, point }
    }
    /// Whether the largest opacity between levels `i` and `j` (either order) reaches the limit.
    #[inline(always)]
    pub fn reaches(&self, i: u8, j: u8) -> bool {
        let (lo, hi) = (i.min(j), i.max(j));
        (self.first[lo as usize] < hi as u16) | ((lo == hi) & self.point[lo as usize])
    }
}

/// [`exp_neg`]'s polynomial for `2^f − 1` (over `f`), lowest degree first: degree 5, fitted
/// for the relative error of `2^f` on `|f| ≤ 1/2` (below 1e-7 before rounding; evaluated in
/// single precision within 2e-7, as close as the degree-6 one it replaced). The first is near
/// ln 2 but fitted with the others: ln 2 itself would raise the error to 3e-7.
#[allow(clippy::approx_constant)]
pub const EXP_NEG_POLY: [f32; 5] = [0.693_147, 0.240_222_42, 0.055_507_34, 0.009_671_46, 0.001_326_46];

/// `exp(−x)` for `x ≥ 0` in single precision (relative error below 3e-7 + 1e-7·x, the second
/// term the rounding of `x · log2 e`), without branches, so
/// that a loop over an array of them runs four to a vector instruction: `2^(−x·log2 e)` as a
/// power of two times a degree-5 polynomial for `2^f`, `|f| ≤ 1/2`. Past `x = 87` it is
/// `exp(−87)`, which no image can tell from 0.
#[inline(always)]
pub fn exp_neg(x: f32) -> f32 {
    const C: [f32; 5] = EXP_NEG_POLY;
    let y = -(x.clamp(0.0, 87.0)) * std::f32::consts::LOG2_E;
    let n = (y + 0.5).floor();
    let f = y - n;
    let p = 1.0 + f * (C[0] + f * (C[1] + f * (C[2] + f * (C[3] + f * C[4]))));
    // `2^n` from its exponent bits: `n + 127` is an integer in [2, 127], so `n + 127 + 2^23`
    // holds it exactly in its mantissa bits (no float-to-int conversion, which would not
    // vectorise).
    let biased = (n + (127.0 + 8_388_608.0)).to_bits() & 0x7f_ffff;
    p * f32::from_bits(biased << 23)
}

#[cfg(test)]
mod tests;
