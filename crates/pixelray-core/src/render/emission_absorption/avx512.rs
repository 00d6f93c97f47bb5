//! Sixteen lanes of AVX-512 for [`super::lanes`]: [`render16`].

use super::lanes::{arithmetic, render, Batch, Lanes};
use super::{LaneScratch, LevelEntries, LevelPixel, LANE};
use crate::render::Rgba;
use std::arch::x86_64::*;

pub(super) struct Avx512;

/// [`super::lanes::render`] sixteen pixels at a time, compiled for AVX-512.
#[target_feature(enable = "avx512f,avx2")]
pub(super) unsafe fn render16(t: &LevelEntries, px: &[LevelPixel<'_>], scratch: &mut LaneScratch, out: &mut [Rgba]) {
    render::<16, Avx512>(t, px, scratch, out)
}

/// The 16 × 16 floats `r` (row j: lane j's sixteen values) by column: vector `i` holds
/// element `i` of every row.
#[inline(always)]
unsafe fn transpose16(r: [__m512; 16]) -> [__m512; 16] {
    // Within each 128-bit lane: pairs of rows, then groups of four (u[4g + c], lane L:
    // rows 4g .. 4g + 4 at column 4L + c).
    let mut t = [_mm512_setzero_ps(); 16];
    for (i, t) in t.iter_mut().enumerate() {
        let (a, b) = (r[i & !1], r[i | 1]);
        *t = if i % 2 == 0 {
            _mm512_unpacklo_ps(a, b)
        } else {
            _mm512_unpackhi_ps(a, b)
        };
    }
    let mut u = [_mm512_setzero_ps(); 16];
    for (i, u) in u.iter_mut().enumerate() {
        let (g, c) = (i / 4 * 4, i % 4);
        let (a, b) = (t[g + c / 2], t[g + 2 + c / 2]);
        *u = if c % 2 == 0 {
            _mm512_shuffle_ps::<0x44>(a, b)
        } else {
            _mm512_shuffle_ps::<0xee>(a, b)
        };
    }
    // Then across the 128-bit lanes: column 4L + c is lane L of u[c], u[4 + c], u[8 + c]
    // and u[12 + c].
    let mut o = [_mm512_setzero_ps(); 16];
    for c in 0..4 {
        let (v0, v1) = (
            _mm512_shuffle_f32x4::<0x88>(u[c], u[4 + c]),
            _mm512_shuffle_f32x4::<0xdd>(u[c], u[4 + c]),
        );
        let (w0, w1) = (
            _mm512_shuffle_f32x4::<0x88>(u[8 + c], u[12 + c]),
            _mm512_shuffle_f32x4::<0xdd>(u[8 + c], u[12 + c]),
        );
        o[c] = _mm512_shuffle_f32x4::<0x88>(v0, w0);
        o[8 + c] = _mm512_shuffle_f32x4::<0xdd>(v0, w0);
        o[4 + c] = _mm512_shuffle_f32x4::<0x88>(v1, w1);
        o[12 + c] = _mm512_shuffle_f32x4::<0xdd>(v1, w1);
    }
    o
}

impl Lanes<16> for Avx512 {
    type F = __m512;
    type I = __m512i;
    type M = __mmask16;
    arithmetic!(
        __m512,
        _mm512_set1_ps,
        _mm512_add_ps,
        _mm512_sub_ps,
        _mm512_mul_ps,
        _mm512_min_ps,
        _mm512_max_ps,
        _mm512_loadu_ps
    );
    #[inline(always)]
    unsafe fn store(v: __m512, out: &mut [f32; 16]) {
        _mm512_storeu_ps(out.as_mut_ptr(), v)
    }
    #[inline(always)]
    unsafe fn load_counts(c: &[i32; 16]) -> __m512i {
        _mm512_loadu_si512(c.as_ptr() as *const __m512i)
    }
    #[inline(always)]
    unsafe fn above(c: __m512i, s: i32) -> __mmask16 {
        _mm512_cmpgt_epi32_mask(c, _mm512_set1_epi32(s))
    }
    #[inline(always)]
    unsafe fn and_at_least(m: __mmask16, a: __m512, b: __m512) -> __mmask16 {
        _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(m, a, b)
    }
    #[inline(always)]
    unsafe fn bits(m: u32) -> __mmask16 {
        m as __mmask16
    }
    #[inline(always)]
    unsafe fn select(m: __mmask16, a: __m512, b: __m512) -> __m512 {
        _mm512_mask_blend_ps(m, b, a)
    }
    #[inline(always)]
    unsafe fn mul_where(m: __mmask16, a: __m512, b: __m512) -> __m512 {
        _mm512_maskz_mul_ps(m, a, b)
    }
    #[inline(always)]
    unsafe fn neg(a: __m512) -> __m512 {
        _mm512_castsi512_ps(_mm512_xor_si512(_mm512_castps_si512(a), _mm512_set1_epi32(i32::MIN)))
    }
    #[inline(always)]
    unsafe fn floor(a: __m512) -> __m512 {
        _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(a)
    }
    #[inline(always)]
    unsafe fn pow2(n: __m512) -> __m512 {
        let biased = _mm512_and_si512(
            _mm512_castps_si512(_mm512_add_ps(n, _mm512_set1_ps(127.0 + 8_388_608.0))),
            _mm512_set1_epi32(0x7f_ffff),
        );
        _mm512_castsi512_ps(_mm512_slli_epi32::<23>(biased))
    }
    #[inline(always)]
    unsafe fn transpose(r: [__m512; 16]) -> [__m512; 16] {
        transpose16(r)
    }
    #[inline(always)]
    unsafe fn channels(e: [__m128; 16]) -> [__m512; 4] {
        // 128-bit lane k of `a[c]` holds entry 4k + c.
        let mut a = [_mm512_setzero_ps(); 4];
        for (c, a) in a.iter_mut().enumerate() {
            let v = _mm512_castps128_ps512(e[c]);
            let v = _mm512_insertf32x4::<1>(v, e[4 + c]);
            let v = _mm512_insertf32x4::<2>(v, e[8 + c]);
            *a = _mm512_insertf32x4::<3>(v, e[12 + c]);
        }
        let [a0, a1, a2, a3] = a;
        let (t0, t1) = (_mm512_unpacklo_ps(a0, a1), _mm512_unpackhi_ps(a0, a1));
        let (t2, t3) = (_mm512_unpacklo_ps(a2, a3), _mm512_unpackhi_ps(a2, a3));
        [
            _mm512_shuffle_ps::<0b01_00_01_00>(t0, t2),
            _mm512_shuffle_ps::<0b11_10_11_10>(t0, t2),
            _mm512_shuffle_ps::<0b01_00_01_00>(t1, t3),
            _mm512_shuffle_ps::<0b11_10_11_10>(t1, t3),
        ]
    }
    /// All sixteen at once, compressed to the front of a vector each.
    #[inline(always)]
    unsafe fn pack16(lv: &[u8], len: &[u16], i: usize, m: u32, q: usize, out: &mut Batch<'_>, k: f32) -> usize {
        assert!(i >= 1 && i + 16 <= lv.len() && lv.len() == len.len() && q + 16 <= LANE);
        let lp = lv.as_ptr();
        // SAFETY (all reads): levels i − 1 .. i + 16 and lengths i .. i + 16 exist (the assert).
        let code = _mm512_cvtepu16_epi32(_mm256_loadu_si256(len.as_ptr().add(i) as *const __m256i));
        let li = _mm512_cvtepu8_epi32(_mm_loadu_si128(lp.add(i - 1) as *const __m128i));
        let lj = _mm512_cvtepu8_epi32(_mm_loadu_si128(lp.add(i) as *const __m128i));
        let p = _mm512_or_si512(
            _mm512_slli_epi32::<12>(_mm512_and_si512(_mm512_sub_epi32(lj, li), _mm512_set1_epi32(0xff))),
            _mm512_slli_epi32::<4>(li),
        );
        let keep = _mm512_mask_cmpneq_epi32_mask(m as __mmask16, code, _mm512_setzero_si512());
        // `length_bits(code) · k` (`depth_of`).
        let l = _mm512_mul_ps(_mm512_castsi512_ps(_mm512_slli_epi32::<13>(code)), _mm512_set1_ps(k));
        // SAFETY: q + 16 ≤ LANE (the assert).
        _mm512_storeu_si512(out.entry.as_mut_ptr().add(q) as *mut __m512i, _mm512_maskz_compress_epi32(keep, p));
        _mm512_storeu_ps(out.len.as_mut_ptr().add(q), _mm512_maskz_compress_ps(keep, l));
        q + keep.count_ones() as usize
    }
}
