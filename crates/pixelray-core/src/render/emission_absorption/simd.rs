use super::{emit, opaque_lanes, window16, LaneScratch, LevelEntries, LevelPixel, EVENTS, IDLE, LANE, OPAQUE_T, ROUND};
use crate::render::Rgba;
use crate::tf::levels::{pair, ClearMask16};
use std::arch::x86_64::*;

/// [`crate::tf::levels::exp_neg`] on eight lanes: the same operations (inputs are not NaN).
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn exp_neg8(x: __m256) -> __m256 {
    const C: [f32; 6] = crate::tf::levels::EXP_NEG_POLY;
    let c = _mm256_min_ps(_mm256_max_ps(x, _mm256_setzero_ps()), _mm256_set1_ps(87.0));
    let y = _mm256_mul_ps(_mm256_xor_ps(c, _mm256_set1_ps(-0.0)), _mm256_set1_ps(std::f32::consts::LOG2_E));
    let n = _mm256_floor_ps(_mm256_add_ps(y, _mm256_set1_ps(0.5)));
    let f = _mm256_sub_ps(y, n);
    let mut p = _mm256_mul_ps(f, _mm256_set1_ps(C[5]));
    for k in (0..5).rev() {
        p = _mm256_mul_ps(f, _mm256_add_ps(_mm256_set1_ps(C[k]), p));
    }
    let biased = _mm256_and_si256(
        _mm256_castps_si256(_mm256_add_ps(n, _mm256_set1_ps(127.0 + 8_388_608.0))),
        _mm256_set1_epi32(0x7f_ffff),
    );
    _mm256_mul_ps(
        _mm256_add_ps(_mm256_set1_ps(1.0), p),
        _mm256_castsi256_ps(_mm256_slli_epi32::<23>(biased)),
    )
}

/// The 8 × 8 floats `r` (row j: lane j's eight values) by column: vector `i` holds
/// element `i` of every row.
#[inline]
#[target_feature(enable = "avx2")]
pub(super) fn transpose8(r: [__m256; 8]) -> [__m256; 8] {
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

gather_fn!("avx2");

/// Store the segments ending at knots `i .. i + 16` (levels `lv`, length codes `len`)
/// whose bits are set in `m` and whose length code is not zero at `q ..` of `entry_out`
/// (their entries' byte offsets) and `len_out` (their codes' bits times `k`), eight at a
/// time (left-packed vectors); the new count.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn pack16(
    lv: &[u8],
    len: &[u16],
    i: usize,
    m: u32,
    mut q: usize,
    entry_out: &mut [u32; LANE],
    len_out: &mut [f32; LANE],
    k: f32,
) -> usize {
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
        _mm256_storeu_si256(entry_out.as_mut_ptr().add(q) as *mut __m256i, _mm256_permutevar8x32_epi32(p, idx));
        _mm256_storeu_ps(len_out.as_mut_ptr().add(q), _mm256_permutevar8x32_ps(l, idx));
        q += keep.count_ones() as usize;
    }
    q
}

/// The pixels `px` (none blank, one level per knot), eight at a time, one per lane: in
/// each batch every lane gathers at least [`ROUND`] of its segments that are not clear
/// ([`fill_batch`]: its pixel's, then the next pixels'), then the lanes composite theirs
/// step by step together ([`super::composite_step`] on each lane: the same result as the
/// pixel alone, bit for bit). A lane whose pixel ends hands its result to `out` and starts
/// the next pixel where the last one's segments end; batches repeat while pixels are left.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn render8(t: &LevelEntries, px: &[LevelPixel<'_>], scratch: &mut LaneScratch, out: &mut [Rgba]) {
    assert!(out.len() >= px.len());
    scratch.fit(8 * LANE, 8 * EVENTS);
    let iv = t.intervals.map(|iv| iv.mask16());
    let table = t.entries().as_ptr() as *const u8;
    let one = _mm256_set1_ps(1.0);
    let opaque = _mm256_set1_ps(OPAQUE_T as f32);
    let bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    let (mut tr_front, mut cr, mut cg, mut cb) = (one, _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
    let (mut cur, mut next, mut k) = ([IDLE; 8], [1usize; 8], 0);
    // The lanes' composites as arrays, and those of `m` started anew.
    let state = |tr_front, cr, cg, cb| {
        let mut c = [[0.0f32; 8]; 4];
        for (o, v) in c.iter_mut().zip([cr, cg, cb, tr_front]) {
            _mm256_storeu_ps(o.as_mut_ptr(), v);
        }
        c
    };
    let lanes = |m: u32| _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(m as i32), bits), bits));
    // The composites of lanes `m` started anew (a lane's pixel ended and handed it over).
    let restart = |m: u32, tr_front, cr, cg, cb| {
        let v = lanes(m);
        (
            _mm256_blendv_ps(tr_front, one, v),
            _mm256_andnot_ps(v, cr),
            _mm256_andnot_ps(v, cg),
            _mm256_andnot_ps(v, cb),
        )
    };
    loop {
        let count: [i32; 8] = fill_batch!(t, iv, px, out, 8, cur, next, k, scratch, gather);
        let steps = *count.iter().max().expect("eight lanes") as usize;
        let counts = _mm256_loadu_si256(count.as_ptr() as *const __m256i);
        let entries = scratch.entry.as_ptr();
        let lens = scratch.len.as_ptr();
        // The lengths of eight steps at a time, one vector per step (lane j: its segment's).
        let mut by_step = [_mm256_setzero_ps(); 8];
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
            if s % 8 == 0 {
                // SAFETY: s + 8 ≤ LANE (a batch is under ROUND + 16 segments).
                let row = |j: usize| _mm256_loadu_ps(lens.add(j * LANE + s));
                by_step = transpose8([row(0), row(1), row(2), row(3), row(4), row(5), row(6), row(7)]);
            }
            // The lanes with a segment here, and those of them not yet opaque.
            let has = _mm256_castsi256_ps(_mm256_cmpgt_epi32(counts, _mm256_set1_epi32(s as i32)));
            let on = _mm256_and_ps(has, _mm256_cmp_ps::<_CMP_GE_OQ>(tr_front, opaque));
            // SAFETY (the reads): s < LANE; every offset in the scratch is an entry's in the
            // table (`LaneScratch::entry`).
            let e: [__m128; 8] = std::array::from_fn(|j| _mm_loadu_ps(table.add(*entries.add(j * LANE + s) as usize) as *const f32));
            let len = by_step[s % 8];
            // The entries as four vectors of one channel each (lane j: entry j).
            let two = |a: usize| _mm256_set_m128(e[a + 4], e[a]);
            let (a0, a1, a2, a3) = (two(0), two(1), two(2), two(3));
            let (t0, t1) = (_mm256_unpacklo_ps(a0, a1), _mm256_unpackhi_ps(a0, a1));
            let (t2, t3) = (_mm256_unpacklo_ps(a2, a3), _mm256_unpackhi_ps(a2, a3));
            let r = _mm256_shuffle_ps::<0b01_00_01_00>(t0, t2);
            let g = _mm256_shuffle_ps::<0b11_10_11_10>(t0, t2);
            let b = _mm256_shuffle_ps::<0b01_00_01_00>(t1, t3);
            let tau = _mm256_shuffle_ps::<0b11_10_11_10>(t1, t3);
            // A lane without a segment here gets an optical depth of zero, a lane that is
            // opaque a transmittance of one; and both a weight of zero: they change
            // nothing. (The opacity test is not made before the exponential, which would
            // then wait for the previous step.)
            let x = _mm256_and_ps(_mm256_mul_ps(tau, len), has);
            let tr = _mm256_blendv_ps(one, exp_neg8(x), on);
            let w = _mm256_and_ps(_mm256_mul_ps(tr_front, _mm256_sub_ps(one, tr)), on);
            cr = _mm256_add_ps(cr, _mm256_mul_ps(w, r));
            cg = _mm256_add_ps(cg, _mm256_mul_ps(w, g));
            cb = _mm256_add_ps(cb, _mm256_mul_ps(w, b));
            tr_front = _mm256_mul_ps(tr_front, tr);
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
