//! The trilinear samples at a run of uniform steps: the scalar loop and its AVX2 lanes, bit for
//! bit equal.

use super::*;

/// The knots of steps `k0..k1`: at `t = t_in + k·h`, the trilinear value at `ray.at(t)`.
#[inline]
pub(super) fn sample_steps(sm: &Sampler, ray: &Ray, t_in: f64, h: f64, k0: usize, k1: usize, out: &mut Vec<Knot>) {
    #[cfg(target_arch = "x86_64")]
    if sm.avx2() && sm.parts().3[0] == 1 {
        // SAFETY: the CPU has AVX2 (detected at run time, see `Volume`), and x neighbours
        // are adjacent in the data.
        unsafe { simd::sample_steps_avx2(sm, ray, t_in, h, k0, k1, out) };
        return;
    }
    // A range's map has an exact length: `extend` writes without a capacity check per knot.
    // (Through i64, a single conversion: the same value as from usize.)
    out.extend((k0..k1).map(|k| {
        let t = t_in + k as i64 as f64 * h;
        Knot {
            t: t as f32,
            s: sm.at(ray.at(t)),
        }
    }));
}

/// Eight steps at a time with AVX2, bit for bit the scalar loop's values: the same
/// operations in the same order (no fused multiply-adds), lane by lane. The corners are read
/// as x-neighbour pairs, one 64-bit load each, not by gathers: a gather costs about twice
/// its eight loads on CPUs with the Gather Data Sampling mitigation (this one measured
/// 51–55 cycles per 8-lane `vgatherdps`), and the pairs halve the loads.
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{Knot, Ray, Sampler};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn sample_steps_avx2(sm: &Sampler, ray: &Ray, t_in: f64, h: f64, k0: usize, k1: usize, out: &mut Vec<Knot>) {
        let n = k1.saturating_sub(k0);
        // Room for whole groups of eight: the last group's extra lanes are written past the
        // end and not kept.
        out.reserve(n + 8);
        let mut len = out.len();
        let dst = out.as_mut_ptr() as *mut f32;
        let (data, hi, cell, stride) = sm.parts();
        let base = data.as_ptr();
        let vh = _mm256_set1_pd(h);
        let vt = _mm256_set1_pd(t_in);
        let lanes = [_mm256_set_pd(3.0, 2.0, 1.0, 0.0), _mm256_set_pd(7.0, 6.0, 5.0, 4.0)];
        let o = ray.o.map(|v| _mm256_set1_pd(v));
        let d = ray.d.map(|v| _mm256_set1_pd(v));
        let vhi = hi.map(|v| _mm256_set1_ps(v));
        let vcell = cell.map(|v| _mm256_set1_epi32(v));
        let vstride = stride.map(|v| _mm256_set1_epi32(v as i32));
        let [_, sy, sz] = stride;
        let zero = _mm256_setzero_ps();
        let mut k = k0;
        while k < k1 {
            let kf = _mm256_set1_pd(k as f64);
            // t = t_in + k·h per lane, in f64 as the scalar loop, and the position at t.
            let t = lanes.map(|l| _mm256_add_pd(vt, _mm256_mul_pd(_mm256_add_pd(kf, l), vh)));
            let pos = |a: usize| {
                let lo = _mm256_cvtpd_ps(_mm256_add_pd(o[a], _mm256_mul_pd(t[0], d[a])));
                let hi = _mm256_cvtpd_ps(_mm256_add_pd(o[a], _mm256_mul_pd(t[1], d[a])));
                _mm256_set_m128(hi, lo)
            };
            // Per axis the clamped coordinate, its cell and the fraction (maxps/minps pick
            // exactly as the scalar comparisons do, NaN included).
            let axis = |a: usize| {
                let c = _mm256_min_ps(_mm256_max_ps(pos(a), zero), vhi[a]);
                let i = _mm256_min_epi32(_mm256_cvttps_epi32(c), vcell[a]);
                (i, _mm256_sub_ps(c, _mm256_cvtepi32_ps(i)))
            };
            let (ix, fx) = axis(0);
            let (iy, fy) = axis(1);
            let (iz, fz) = axis(2);
            let b = _mm256_add_epi32(
                _mm256_add_epi32(_mm256_mullo_epi32(ix, vstride[0]), _mm256_mullo_epi32(iy, vstride[1])),
                _mm256_mullo_epi32(iz, vstride[2]),
            );
            let mut idx = [0i32; 8];
            _mm256_storeu_si256(idx.as_mut_ptr().cast(), b);
            // Per lane the pair (v[b + o], v[b + o + 1]) in one load; lanes 0, 1, 4, 5 go
            // into one vector and 2, 3, 6, 7 into another, so that one shuffle each gives
            // the near and the far values in lane order.
            // SAFETY: every lane's cell index is at most the last cell's, so its corners
            // (b plus at most the sum of the strides, the x stride being 1) are in the data.
            let row = |o: usize| -> (__m256, __m256) {
                let p = |i: usize| _mm_castsi128_ps(_mm_loadl_epi64(base.add(idx[i] as usize + o).cast()));
                let u = _mm256_set_m128(_mm_movelh_ps(p(4), p(5)), _mm_movelh_ps(p(0), p(1)));
                let v = _mm256_set_m128(_mm_movelh_ps(p(6), p(7)), _mm_movelh_ps(p(2), p(3)));
                (_mm256_shuffle_ps::<0b10_00_10_00>(u, v), _mm256_shuffle_ps::<0b11_01_11_01>(u, v))
            };
            let lerp = |a: __m256, b: __m256, f: __m256| _mm256_add_ps(a, _mm256_mul_ps(_mm256_sub_ps(b, a), f));
            let lerp_row = |o: usize| {
                let (near, far) = row(o);
                lerp(near, far, fx)
            };
            let c00 = lerp_row(0);
            let c10 = lerp_row(sy);
            let c01 = lerp_row(sz);
            let c11 = lerp_row(sz + sy);
            let c0 = lerp(c00, c10, fy);
            let c1 = lerp(c01, c11, fy);
            let s = lerp(c0, c1, fz);
            let tf = _mm256_set_m128(_mm256_cvtpd_ps(t[1]), _mm256_cvtpd_ps(t[0]));
            // Interleave into (t, s) pairs: the layout of `Knot`.
            let lo = _mm256_unpacklo_ps(tf, s);
            let hi = _mm256_unpackhi_ps(tf, s);
            // SAFETY: `reserve` left room for eight more knots at `len`.
            _mm256_storeu_ps(dst.add(2 * len), _mm256_permute2f128_ps::<0x20>(lo, hi));
            _mm256_storeu_ps(dst.add(2 * len + 8), _mm256_permute2f128_ps::<0x31>(lo, hi));
            let m = (k1 - k).min(8);
            len += m;
            k += m;
        }
        // SAFETY: the knots up to `len` were written above (and the old ones before).
        out.set_len(len);
    }
}
