use super::{emit, opaque_lanes, window16, LaneScratch, LevelEntries, LevelPixel, EVENTS, IDLE, LANE, OPAQUE_T, ROUND};
use crate::render::Rgba;
use crate::tf::levels::{pair, ClearMask16};
use std::arch::x86_64::*;

/// [`crate::tf::levels::exp_neg`] on sixteen lanes: the same operations (inputs are not
/// NaN).
#[inline]
#[target_feature(enable = "avx512f,avx2")]
unsafe fn exp_neg16(x: __m512) -> __m512 {
    const C: [f32; 6] = crate::tf::levels::EXP_NEG_POLY;
    let c = _mm512_min_ps(_mm512_max_ps(x, _mm512_setzero_ps()), _mm512_set1_ps(87.0));
    let y = _mm512_mul_ps(
        _mm512_castsi512_ps(_mm512_xor_si512(_mm512_castps_si512(c), _mm512_set1_epi32(i32::MIN))),
        _mm512_set1_ps(std::f32::consts::LOG2_E),
    );
    let n = _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(_mm512_add_ps(y, _mm512_set1_ps(0.5)));
    let f = _mm512_sub_ps(y, n);
    let mut p = _mm512_mul_ps(f, _mm512_set1_ps(C[5]));
    for k in (0..5).rev() {
        p = _mm512_mul_ps(f, _mm512_add_ps(_mm512_set1_ps(C[k]), p));
    }
    let biased = _mm512_and_si512(
        _mm512_castps_si512(_mm512_add_ps(n, _mm512_set1_ps(127.0 + 8_388_608.0))),
        _mm512_set1_epi32(0x7f_ffff),
    );
    _mm512_mul_ps(
        _mm512_add_ps(_mm512_set1_ps(1.0), p),
        _mm512_castsi512_ps(_mm512_slli_epi32::<23>(biased)),
    )
}

/// The 16 × 16 floats `r` (row j: lane j's sixteen values) by column: vector `i` holds
/// element `i` of every row.
#[inline]
#[target_feature(enable = "avx512f,avx2")]
fn transpose16(r: [__m512; 16]) -> [__m512; 16] {
    // Within each 128-bit lane: pairs of rows, then groups of four (u[4g + c], lane L:
    // rows 4g .. 4g + 4 at column 4L + c).
    let t: [__m512; 16] = std::array::from_fn(|i| {
        let (a, b) = (r[i & !1], r[i | 1]);
        if i % 2 == 0 {
            _mm512_unpacklo_ps(a, b)
        } else {
            _mm512_unpackhi_ps(a, b)
        }
    });
    let u: [__m512; 16] = std::array::from_fn(|i| {
        let (g, c) = (i / 4 * 4, i % 4);
        let (a, b) = (t[g + c / 2], t[g + 2 + c / 2]);
        if c % 2 == 0 {
            _mm512_shuffle_ps::<0x44>(a, b)
        } else {
            _mm512_shuffle_ps::<0xee>(a, b)
        }
    });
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

gather_fn!("avx512f,avx2");

/// [`super::simd`]'s `pack16` at once: the sixteen segments' entries and scaled lengths
/// compressed to the front of a vector each.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn pack16(
    lv: &[u8],
    len: &[u16],
    i: usize,
    m: u32,
    q: usize,
    entry_out: &mut [u32; LANE],
    len_out: &mut [f32; LANE],
    k: f32,
) -> usize {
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
    _mm512_storeu_si512(entry_out.as_mut_ptr().add(q) as *mut __m512i, _mm512_maskz_compress_epi32(keep, p));
    _mm512_storeu_ps(len_out.as_mut_ptr().add(q), _mm512_maskz_compress_ps(keep, l));
    q + keep.count_ones() as usize
}

/// [`super::simd::render8`] sixteen at a time: the same walk and, on each lane, the same
/// operations (bit for bit the pixel alone).
#[target_feature(enable = "avx512f,avx2")]
pub(super) unsafe fn render16(t: &LevelEntries, px: &[LevelPixel<'_>], scratch: &mut LaneScratch, out: &mut [Rgba]) {
    assert!(out.len() >= px.len());
    scratch.fit(16 * LANE, 16 * EVENTS);
    let iv = t.intervals.map(|iv| iv.mask16());
    let table = t.entries().as_ptr() as *const u8;
    let one = _mm512_set1_ps(1.0);
    let opaque = _mm512_set1_ps(OPAQUE_T as f32);
    let (mut tr_front, mut cr, mut cg, mut cb) = (one, _mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps());
    let (mut cur, mut next, mut k) = ([IDLE; 16], [1usize; 16], 0);
    let state = |tr_front, cr, cg, cb| {
        let mut c = [[0.0f32; 16]; 4];
        for (o, v) in c.iter_mut().zip([cr, cg, cb, tr_front]) {
            _mm512_storeu_ps(o.as_mut_ptr(), v);
        }
        c
    };
    // The composites of lanes `m` started anew (a lane's pixel ended and handed it over).
    let restart = |m: u32, tr_front, cr, cg, cb| {
        let m = m as __mmask16;
        (
            _mm512_mask_mov_ps(tr_front, m, one),
            _mm512_maskz_mov_ps(!m, cr),
            _mm512_maskz_mov_ps(!m, cg),
            _mm512_maskz_mov_ps(!m, cb),
        )
    };
    loop {
        let count: [i32; 16] = fill_batch!(t, iv, px, out, 16, cur, next, k, scratch, gather);
        let steps = *count.iter().max().expect("sixteen lanes") as usize;
        let counts = _mm512_loadu_si512(count.as_ptr() as *const __m512i);
        let entries = scratch.entry.as_ptr();
        let lens = scratch.len.as_ptr();
        // The lengths of sixteen steps at a time, one vector per step (lane j: its segment's).
        let mut by_step = [_mm512_setzero_ps(); 16];
        for s in 0..=steps {
            let m = scratch.ev_at[s];
            if m != 0 {
                scratch.ev_at[s] = 0;
                emit(&state(tr_front, cr, cg, cb), m, s, &scratch.ev_px, out);
                (tr_front, cr, cg, cb) = restart(m, tr_front, cr, cg, cb);
            }
            if s == steps {
                break;
            }
            if s % 16 == 0 {
                // SAFETY: s + 16 ≤ LANE (a batch is under ROUND + 16 segments).
                by_step = transpose16(std::array::from_fn(|j| _mm512_loadu_ps(lens.add(j * LANE + s))));
            }
            let has = _mm512_cmpgt_epi32_mask(counts, _mm512_set1_epi32(s as i32));
            let on = _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(has, tr_front, opaque);
            // SAFETY (the reads): s < LANE, so every lane's index is inside the scratch;
            // every offset in it is an entry's in the table (`LaneScratch::entry`).
            let e = |j: usize| table.add(*entries.add(j * LANE + s) as usize) as *const f32;
            let len = by_step[s % 16];
            // The entries as four vectors of one channel each (lane j: entry j): 128-bit
            // lane k of `a[c]` holds entry 4k + c.
            let four = |c: usize| {
                let v = _mm512_castps128_ps512(_mm_loadu_ps(e(c)));
                let v = _mm512_insertf32x4::<1>(v, _mm_loadu_ps(e(4 + c)));
                let v = _mm512_insertf32x4::<2>(v, _mm_loadu_ps(e(8 + c)));
                _mm512_insertf32x4::<3>(v, _mm_loadu_ps(e(12 + c)))
            };
            let (a0, a1, a2, a3) = (four(0), four(1), four(2), four(3));
            let (t0, t1) = (_mm512_unpacklo_ps(a0, a1), _mm512_unpackhi_ps(a0, a1));
            let (t2, t3) = (_mm512_unpacklo_ps(a2, a3), _mm512_unpackhi_ps(a2, a3));
            let r = _mm512_shuffle_ps::<0b01_00_01_00>(t0, t2);
            let g = _mm512_shuffle_ps::<0b11_10_11_10>(t0, t2);
            let b = _mm512_shuffle_ps::<0b01_00_01_00>(t1, t3);
            let tau = _mm512_shuffle_ps::<0b11_10_11_10>(t1, t3);
            // As in `render8`: lanes without a segment or opaque change nothing.
            let x = _mm512_maskz_mul_ps(has, tau, len);
            let tr = _mm512_mask_blend_ps(on, one, exp_neg16(x));
            let w = _mm512_maskz_mul_ps(on, tr_front, _mm512_sub_ps(one, tr));
            cr = _mm512_add_ps(cr, _mm512_mul_ps(w, r));
            cg = _mm512_add_ps(cg, _mm512_mul_ps(w, g));
            cb = _mm512_add_ps(cb, _mm512_mul_ps(w, b));
            tr_front = _mm512_mul_ps(tr_front, tr);
        }
        let c = state(tr_front, cr, cg, cb);
        let m = opaque_lanes(&mut cur, &c[3], &mut scratch.ev_px);
        if m != 0 {
            emit(&c, m, 0, &scratch.ev_px, out);
            (tr_front, cr, cg, cb) = restart(m, tr_front, cr, cg, cb);
        }
        if k == px.len() && cur.iter().all(|&c| c == IDLE) {
            break;
        }
    }
}
