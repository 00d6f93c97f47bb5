//! The greedy simplifiers the seed compares against (§8.5).

use super::{cone, Knot};

/// Lokovic & Veach: grow a segment from its origin while some line through the origin stays
/// within `ε` of every knot visited (a shrinking slope cone); when the next knot would empty
/// the cone, end the segment at the last knot's depth with the cone's middle slope, so the new
/// knot may sit up to `ε` off the original scalar. That knot is the next origin.
pub fn lokovic_veach(knots: &[Knot], eps: f32, out: &mut Vec<Knot>) {
    lokovic_veach_pinned(knots, eps, &[], out)
}

/// [`lokovic_veach`] where the knots at the indices `pins` (increasing) keep their exact
/// values: a segment ends at a pinned knot on the line through it whenever that line stays
/// within `ε` of the knots it spans, and otherwise one knot before it, so that the next
/// segment (a single step) reaches it exactly.
pub fn lokovic_veach_pinned(knots: &[Knot], eps: f32, pins: &[u32], out: &mut Vec<Knot>) {
    out.clear();
    let n = knots.len();
    if n <= 2 {
        out.extend_from_slice(knots);
        return;
    }
    let eps = eps as f64;
    let avx2 = crate::lanes::avx2();
    let mut origin = knots[0];
    let (mut ot, mut os) = (origin.t as f64, origin.s as f64);
    out.push(origin);
    // The slope cone [lo, hi] of the lines through the origin within ε of the knots so far.
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut j = 1;
    let mut pins = pins.iter().map(|&p| p as usize).skip_while(|&p| p == 0);
    let mut pin = pins.next().unwrap_or(usize::MAX);
    // Every segment ends at knot j − 1 (the last one that fit).
    while j < n {
        if j == pin && j + 1 < n {
            // A pin ends the segment on itself if the line to it stays within the cone.
            let k = knots[j];
            let m = (k.s as f64 - os) / (k.t as f64 - ot).max(1e-30);
            if lo <= m && m <= hi {
                origin = k;
                (ot, os) = (k.t as f64, k.s as f64);
                out.push(origin);
                lo = f64::NEG_INFINITY;
                hi = f64::INFINITY;
                j += 1;
                pin = pins.next().unwrap_or(usize::MAX);
                continue;
            }
        } else {
            // The knots up to the next pin (a pin at the end is a plain knot), in one run.
            let stop = if pin < n - 1 { pin } else { n };
            j += cone_fit(&knots[j..stop], ot, os, eps, &mut lo, &mut hi, avx2);
            if j == stop {
                continue;
            }
        }
        // End the segment at knot j − 1 with the middle slope of the cone (a pin that did
        // not fit is then one step away, which always fits).
        let k = knots[j - 1];
        let m = pick_slope(origin, k.t, lo, hi);
        let s = os + m * (k.t as f64 - ot);
        origin = Knot { t: k.t, s: s as f32 };
        (ot, os) = (origin.t as f64, origin.s as f64);
        out.push(origin);
        lo = f64::NEG_INFINITY;
        hi = f64::INFINITY;
    }
    let k = knots[n - 1];
    let m = if lo.is_finite() && hi.is_finite() {
        pick_slope(origin, k.t, lo, hi)
    } else {
        0.0
    };
    if out.last().map(|o| o.t) != Some(k.t) {
        let s = os + m * (k.t as f64 - ot);
        out.push(Knot { t: k.t, s: s as f32 });
    }
}

/// How many of `kn` (from the first) a segment from the origin `(ot, os)` takes: each knot's
/// own cone `[(ds − ε)/dt, (ds + ε)/dt]` narrows `[lo, hi]` (updated to the cone of those
/// taken) until it would empty it. Four knots at a time with AVX2, bit for bit the loop's
/// cones: the narrowed cones of four knots are prefix maxima and minima, which narrow
/// monotonically, so the knots that fit are the lanes before the first that does not.
#[inline]
fn cone_fit(kn: &[Knot], ot: f64, os: f64, eps: f64, lo: &mut f64, hi: &mut f64, avx2: bool) -> usize {
    let mut i = 0;
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the CPU has AVX2 (the caller detected it).
        i = unsafe { simd::cone_fit_avx2(kn, ot, os, eps, lo, hi) };
        if i < kn.len() & !3 {
            return i;
        }
    }
    let _ = avx2;
    for k in &kn[i..] {
        let dt = (k.t as f64 - ot).max(1e-30);
        let ds = k.s as f64 - os;
        // Written as comparisons (maxsd/minsd, no NaN handling), so that the only branch is
        // whether the cone stays open (taken until the segment ends).
        let inv = 1.0 / dt;
        let (a, b) = ((ds - eps) * inv, (ds + eps) * inv);
        let nlo = if a > *lo { a } else { *lo };
        let nhi = if b < *hi { b } else { *hi };
        if nlo > nhi {
            break;
        }
        *lo = nlo;
        *hi = nhi;
        i += 1;
    }
    i
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use super::Knot;
    use std::arch::x86_64::*;

    /// [`super::cone_fit`] over whole groups of four knots; returns at the first knot that
    /// does not fit, or after the last whole group.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn cone_fit_avx2(kn: &[Knot], ot: f64, os: f64, eps: f64, lo: &mut f64, hi: &mut f64) -> usize {
        let (vot, vos, veps) = (_mm256_set1_pd(ot), _mm256_set1_pd(os), _mm256_set1_pd(eps));
        let (tiny, one) = (_mm256_set1_pd(1e-30), _mm256_set1_pd(1.0));
        let (ninf, pinf) = (_mm256_set1_pd(f64::NEG_INFINITY), _mm256_set1_pd(f64::INFINITY));
        // (t, s) pairs to t in the low half and s in the high half.
        let split = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
        let mut i = 0;
        while i + 4 <= kn.len() {
            // SAFETY: knots i..i + 4 are in the slice; `Knot` is two f32 (t, s).
            let v = _mm256_loadu_ps(kn.as_ptr().add(i).cast());
            let ts = _mm256_permutevar8x32_ps(v, split);
            let t = _mm256_cvtps_pd(_mm256_castps256_ps128(ts));
            let s = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(ts));
            let dt = _mm256_max_pd(_mm256_sub_pd(t, vot), tiny);
            let ds = _mm256_sub_pd(s, vos);
            let inv = _mm256_div_pd(one, dt);
            let mut a = _mm256_mul_pd(_mm256_sub_pd(ds, veps), inv);
            let mut b = _mm256_mul_pd(_mm256_add_pd(ds, veps), inv);
            // Prefix maxima of a and minima of b along the lanes: shifted by one, then two.
            a = _mm256_max_pd(a, _mm256_blend_pd::<0b0001>(_mm256_permute4x64_pd::<0b10_01_00_00>(a), ninf));
            b = _mm256_min_pd(b, _mm256_blend_pd::<0b0001>(_mm256_permute4x64_pd::<0b10_01_00_00>(b), pinf));
            a = _mm256_max_pd(a, _mm256_blend_pd::<0b0011>(_mm256_permute4x64_pd::<0b01_00_00_00>(a), ninf));
            b = _mm256_min_pd(b, _mm256_blend_pd::<0b0011>(_mm256_permute4x64_pd::<0b01_00_00_00>(b), pinf));
            let nlo = _mm256_max_pd(a, _mm256_set1_pd(*lo));
            let nhi = _mm256_min_pd(b, _mm256_set1_pd(*hi));
            let open = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(nlo, nhi)) as u32;
            let fit = (!open).trailing_zeros() as usize;
            if fit > 0 {
                let (mut l, mut h) = ([0f64; 4], [0f64; 4]);
                _mm256_storeu_pd(l.as_mut_ptr(), nlo);
                _mm256_storeu_pd(h.as_mut_ptr(), nhi);
                *lo = l[fit.min(4) - 1];
                *hi = h[fit.min(4) - 1];
            }
            i += fit.min(4);
            if fit < 4 {
                return i;
            }
        }
        i
    }
}

/// The middle of the slope cone `[lo, hi]`, moved (within the cone) so that the segment's
/// end value at `t_end` stays inside the scalar range [0, 1] where the cone allows it.
fn pick_slope(origin: Knot, t_end: f32, lo: f64, hi: f64) -> f64 {
    let dt = (t_end as f64 - origin.t as f64).max(1e-30);
    let mid = 0.5 * (lo + hi);
    // Where the middle slope ends well inside [0, 1] (by far more than the bounds below are
    // rounded), neither clamp moves it: the common case, without two divisions on the
    // chain from one segment to the next.
    let end = origin.s as f64 + mid * dt;
    if end > 1e-9 && end < 1.0 - 1e-9 {
        return mid;
    }
    let (r0, r1) = ((0.0 - origin.s as f64) / dt, (1.0 - origin.s as f64) / dt);
    mid.clamp(r0, r1).clamp(lo, hi)
}

/// Srivastava: like Lokovic–Veach but every knot is an original knot. From an anchor, visit
/// the following knots in order until one cannot be the segment's end (some knot in between
/// would be more than `ε` off); the knot before it ends the segment and anchors the next.
pub fn srivastava(knots: &[Knot], eps: f32, out: &mut Vec<Knot>) {
    out.clear();
    if knots.len() <= 2 {
        out.extend_from_slice(knots);
        return;
    }
    let eps64 = eps as f64 + 1e-6;
    let n = knots.len();
    let mut a = 0usize;
    out.push(knots[0]);
    while a < n - 1 {
        let mut end = a + 1;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut j = a + 2;
        while j < n {
            // Cone of the knots strictly between a and j.
            let (cl, ch) = cone(knots[a], knots[j - 1], eps64);
            lo = lo.max(cl);
            hi = hi.min(ch);
            let dt = (knots[j].t as f64 - knots[a].t as f64).max(1e-30);
            let m = (knots[j].s as f64 - knots[a].s as f64) / dt;
            if m >= lo && m <= hi {
                end = j;
                j += 1;
            } else {
                break;
            }
        }
        out.push(knots[end]);
        a = end;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spline::testing::{random_ray, Rng};

    #[test]
    fn cone_runs_by_lanes_are_the_knot_by_knot_ones() {
        // From every origin of random rays, with cones open and narrowed: the same number of
        // knots taken and the same cone, to the bit.
        let mut rng = Rng(41);
        let mut ends = [0usize; 5];
        for _ in 0..300 {
            let n = 2 + (rng.unit() * 60.0) as usize;
            let kn = random_ray(&mut rng, n);
            let eps = [0.001, 0.005, 0.02, 0.2][(rng.unit() * 4.0) as usize];
            for o in 0..n - 1 {
                let (ot, os) = (kn[o].t as f64 - 0.25 * rng.unit(), kn[o].s as f64);
                let cone = if rng.unit() < 0.5 {
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    let m = rng.unit() - 0.5;
                    (m - 0.02 * rng.unit(), m + 0.02 * rng.unit())
                };
                let ((mut l1, mut h1), (mut l2, mut h2)) = (cone, cone);
                let a = cone_fit(&kn[o + 1..], ot, os, eps, &mut l1, &mut h1, true);
                let b = cone_fit(&kn[o + 1..], ot, os, eps, &mut l2, &mut h2, false);
                assert_eq!((a, l1.to_bits(), h1.to_bits()), (b, l2.to_bits(), h2.to_bits()));
                ends[a.min(4)] += 1;
            }
        }
        // Runs that end in every lane of a group, and after it.
        assert!(ends.iter().all(|&c| c > 20), "{ends:?}");
    }
}
