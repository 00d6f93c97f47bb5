//! Eight lanes of AVX2 for [`super::lanes`]: [`render8`].

use super::lanes::{arithmetic, render, Batch, Lanes};
use super::{LaneScratch, LevelEntries, LevelPixel, LANE};
use crate::render::Rgba;
use std::arch::x86_64::*;

pub(super) struct Avx2;

/// [`super::lanes::render`] eight pixels at a time, compiled for AVX2.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn render8(t: &LevelEntries, px: &[LevelPixel<'_>], scratch: &mut LaneScratch, out: &mut [Rgba]) {
    render::<8, Avx2>(t, px, scratch, out)
}

/// The 8 × 8 floats `r` (row j: lane j's eight values) by column: vector `i` holds element
/// `i` of every row.
#[inline(always)]
unsafe fn transpose8(r: [__m256; 8]) -> [__m256; 8] {
    let (t0, t1) = (_mm256_unpacklo_ps(r[0], r[1]), _mm256_unpackhi_ps(r[0], r[1]));
    let (t2, t3) = (_mm256_unpacklo_ps(r[2], r[3]), _mm256_unpackhi_ps(r[2], r[3]));
    let (t4, t5) = (_mm256_unpacklo_ps(r[4], r[5]), _mm256_unpackhi_ps(r[4], r[5]));
    let (t6, t7) = (_mm256_unpacklo_ps(r[6], r[7]), _mm256_unpackhi_ps(r[6], r[7]));
    let (u0, u1) = (_mm256_shuffle_ps::<0x44>(t0, t2), _mm256_shuffle_ps::<0xee>(t0, t2));
    let (u2, u3) = (_mm256_shuffle_ps::<0x44>(t1, t3), _mm256_shuffle_ps::<0xee>(t1, t3));
    let (u4, u5) = (_mm256_shuffle_ps::<0x44>(t4, t6), _mm256_shuffle_ps::<0xee>(t4, t6));
    let (u6, u7) = (_mm256_shuffle_ps::<0x44>(t5, t7), _mm256_shuffle_ps::<0xee>(t5, t7));
    [
        _mm256_permute2f128_ps::<0x20>(u0, u4),
        _mm256_permute2f128_ps::<0x20>(u1, u5),
        _mm256_permute2f128_ps::<0x20>(u2, u6),
        _mm256_permute2f128_ps::<0x20>(u3, u7),
        _mm256_permute2f128_ps::<0x31>(u0, u4),
        _mm256_permute2f128_ps::<0x31>(u1, u5),
        _mm256_permute2f128_ps::<0x31>(u2, u6),
        _mm256_permute2f128_ps::<0x31>(u3, u7),
    ]
}

impl Lanes<8> for Avx2 {
    type F = __m256;
    type I = __m256i;
    /// All bits set in a lane of the mask.
    type M = __m256;
    arithmetic!(
        __m256,
        _mm256_set1_ps,
        _mm256_add_ps,
        _mm256_sub_ps,
        _mm256_mul_ps,
        _mm256_min_ps,
        _mm256_max_ps,
        _mm256_loadu_ps
    );
    #[inline(always)]
    unsafe fn store(v: __m256, out: &mut [f32; 8]) {
        _mm256_storeu_ps(out.as_mut_ptr(), v)
    }
    #[inline(always)]
    unsafe fn load_counts(c: &[i32; 8]) -> __m256i {
        _mm256_loadu_si256(c.as_ptr() as *const __m256i)
    }
    #[inline(always)]
    unsafe fn above(c: __m256i, s: i32) -> __m256 {
        _mm256_castsi256_ps(_mm256_cmpgt_epi32(c, _mm256_set1_epi32(s)))
    }
    #[inline(always)]
    unsafe fn and_at_least(m: __m256, a: __m256, b: __m256) -> __m256 {
        _mm256_and_ps(m, _mm256_cmp_ps::<_CMP_GE_OQ>(a, b))
    }
    #[inline(always)]
    unsafe fn bits(m: u32) -> __m256 {
        let bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(m as i32), bits), bits))
    }
    #[inline(always)]
    unsafe fn select(m: __m256, a: __m256, b: __m256) -> __m256 {
        _mm256_blendv_ps(b, a, m)
    }
    #[inline(always)]
    unsafe fn mul_where(m: __m256, a: __m256, b: __m256) -> __m256 {
        _mm256_and_ps(_mm256_mul_ps(a, b), m)
    }
    #[inline(always)]
    unsafe fn neg(a: __m256) -> __m256 {
        _mm256_xor_ps(a, _mm256_set1_ps(-0.0))
    }
    #[inline(always)]
    unsafe fn floor(a: __m256) -> __m256 {
        _mm256_floor_ps(a)
    }
    #[inline(always)]
    unsafe fn pow2(n: __m256) -> __m256 {
        let biased = _mm256_and_si256(
            _mm256_castps_si256(_mm256_add_ps(n, _mm256_set1_ps(127.0 + 8_388_608.0))),
            _mm256_set1_epi32(0x7f_ffff),
        );
        _mm256_castsi256_ps(_mm256_slli_epi32::<23>(biased))
    }
    #[inline(always)]
    unsafe fn transpose(r: [__m256; 8]) -> [__m256; 8] {
        transpose8(r)
    }
    #[inline(always)]
    unsafe fn channels(e: [__m128; 8]) -> [__m256; 4] {
        let (a0, a1) = (_mm256_set_m128(e[4], e[0]), _mm256_set_m128(e[5], e[1]));
        let (a2, a3) = (_mm256_set_m128(e[6], e[2]), _mm256_set_m128(e[7], e[3]));
        let (t0, t1) = (_mm256_unpacklo_ps(a0, a1), _mm256_unpackhi_ps(a0, a1));
        let (t2, t3) = (_mm256_unpacklo_ps(a2, a3), _mm256_unpackhi_ps(a2, a3));
        [
            _mm256_shuffle_ps::<0b01_00_01_00>(t0, t2),
            _mm256_shuffle_ps::<0b11_10_11_10>(t0, t2),
            _mm256_shuffle_ps::<0b01_00_01_00>(t1, t3),
            _mm256_shuffle_ps::<0b11_10_11_10>(t1, t3),
        ]
    }
    /// Eight segments at a time, left-packed through [`crate::lanes::PACK`].
    #[inline(always)]
    unsafe fn pack16(lv: &[u8], len: &[u16], i: usize, m: u32, mut q: usize, out: &mut Batch<'_>, k: f32) -> usize {
        assert!(i >= 1 && i + 16 <= lv.len() && lv.len() == len.len() && q + 16 <= LANE);
        let lp = lv.as_ptr();
        for h in [0, 8] {
            let j = i + h;
            // SAFETY (all reads): levels i − 1 .. i + 16 and lengths i .. i + 16 exist (the
            // assert).
            let code = _mm256_cvtepu16_epi32(_mm_loadu_si128(len.as_ptr().add(j) as *const __m128i));
            let li = _mm256_cvtepu8_epi32(_mm_loadl_epi64(lp.add(j - 1) as *const __m128i));
            let lj = _mm256_cvtepu8_epi32(_mm_loadl_epi64(lp.add(j) as *const __m128i));
            // `pair(li, lj)` (`(lj − li) mod 256` above `li`) times an entry's 16 bytes.
            let p = _mm256_or_si256(
                _mm256_slli_epi32::<12>(_mm256_and_si256(_mm256_sub_epi32(lj, li), _mm256_set1_epi32(0xff))),
                _mm256_slli_epi32::<4>(li),
            );
            let zero = _mm256_cmpeq_epi32(code, _mm256_setzero_si256());
            let keep = (m >> h) & 0xff & !(_mm256_movemask_ps(_mm256_castsi256_ps(zero)) as u32);
            let idx = _mm256_cvtepu8_epi32(_mm_loadl_epi64(crate::lanes::PACK[keep as usize].as_ptr() as *const __m128i));
            // `length_bits(code) · k` (`depth_of`).
            let l = _mm256_mul_ps(_mm256_castsi256_ps(_mm256_slli_epi32::<13>(code)), _mm256_set1_ps(k));
            // SAFETY: q + 8 ≤ LANE (the assert).
            _mm256_storeu_si256(out.entry.as_mut_ptr().add(q) as *mut __m256i, _mm256_permutevar8x32_epi32(p, idx));
            _mm256_storeu_ps(out.len.as_mut_ptr().add(q), _mm256_permutevar8x32_ps(l, idx));
            q += keep.count_ones() as usize;
        }
        q
    }
}
