//! Knots at the true peaks beside the samples' local maxima: the tent screen (in vector
//! lanes) decides which maxima are solved cell by cell.

use super::*;

/// Per interval `[i, i + 1]` of the knots, the top of a "tent" on it whose flanks continue
/// the secants just outside: rising from knot `i` with the slope into it, falling into
/// `i + 1` with the slope out of it (the shape of a trilinear kink, and above a concave
/// bump). Where a local maximum `k` of the knots sits beside an interval whose tent rises
/// more than the tolerance above it, the field may peak there unseen: a cheap screen before
/// the cells are solved. `slope` and `top` are resized (`top[i]` for `i < n - 1`). One
/// pass over all intervals without branches, so that it runs in vector lanes.
pub(super) fn tent_tops(kn: &[Knot], slope: &mut Vec<f32>, top: &mut Vec<f32>, avx2: bool) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller found AVX2 on this CPU.
        unsafe { tent_tops_avx2(kn, slope, top) };
        return;
    }
    let _ = avx2;
    tent_tops_in(kn, slope, top);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn tent_tops_avx2(kn: &[Knot], slope: &mut Vec<f32>, top: &mut Vec<f32>) {
    tent_tops_in(kn, slope, top);
}

#[inline(always)]
pub(super) fn tent_tops_in(kn: &[Knot], slope: &mut Vec<f32>, top: &mut Vec<f32>) {
    let n = kn.len();
    slope.clear();
    top.clear();
    if n < 2 {
        return;
    }
    // slope[j + 1]: the secant of interval j; 0 before the first and after the last (no
    // flank there).
    slope.resize(n + 1, 0.0);
    for (sl, w) in slope[1..n].iter_mut().zip(kn.windows(2)) {
        *sl = (w[1].s - w[0].s) / (w[1].t - w[0].t).max(1e-30);
    }
    top.resize(n - 1, 0.0);
    for (i, (tp, w)) in top.iter_mut().zip(kn.windows(2)).enumerate() {
        let (up, down) = (slope[i], -slope[i + 2]);
        let h = w[1].t - w[0].t;
        let (si, sj) = (w[0].s, w[1].s);
        // Where the flanks meet (used only where both slope the tent's way).
        let x = ((sj - si + down * h) / (up + down)).max(0.0).min(h);
        let meet = si + up * x;
        *tp = if down > 0.0 && up > 0.0 {
            meet
        } else if up > 0.0 {
            si + up * h
        } else if down > 0.0 {
            sj + down * h
        } else {
            si.max(sj)
        };
    }
}

/// Add a knot at the ray's true peak next to each local maximum of the sampled knots, where
/// it rises more than `tol` above the sample: steps of h miss a peak by up to the field's
/// curvature × h²/8, and the MIP-like projections (dsmip, lmip) take their value there. A
/// screen decides which maxima are solved (`tent_tops`), except the highest, solved always.
pub(super) fn refine_peaks(vol: &Volume, ray: &Ray, eps_t: f64, tol: f32, out: &mut Vec<Knot>, scratch: &mut PeakScratch) {
    let n = out.len();
    if n < 2 {
        return;
    }
    let cand = &mut scratch.cand;
    let avx2 = vol.sampler().avx2();
    let m = local_maxima(out, cand, avx2);
    let tops = &mut scratch.top;
    tent_tops(out, &mut scratch.slope, tops, avx2);
    let peaks = &mut scratch.peaks;
    peaks.clear();
    // The highest sampled maximum is searched on both sides whatever the screen says: the
    // ray's largest value (its MIP, which the MM-PRI holds) is most often beside it, and the
    // screen misses a peak that steepens into a kink.
    let top_max = cand[..m].iter().map(|&k| out[k as usize].s).fold(f32::NEG_INFINITY, f32::max);
    for &k in &cand[..m] {
        let k = k as usize;
        let s = out[k].s;
        // Search only the side(s) where the peak may rise above the sample.
        let top = s == top_max;
        let Some((a, b)) = stretch(out, k, || top || tops[k - 1] - s > tol, || top || tops[k] - s > tol) else {
            continue;
        };
        let (ta, tb) = (out[a].t as f64, out[b].t as f64);
        if let Some((t, v)) = peak_between(vol, ray, ta, tb, eps_t, (s + tol) as f64) {
            let t = t as f32;
            if t > out[a].t && t < out[b].t && t != out[k].t {
                // Where it goes among the knots: before k or after it.
                let at = if t < out[k].t { k } else { k + 1 };
                peaks.push((at as u32, Knot { t, s: v as f32 }));
            }
        }
    }
    // Merge the peaks into the knots in place, from the back: two maxima are never
    // neighbours, so the places increase strictly, and the knots from the j-th peak's
    // place on move j + 1 places.
    let len = out.len();
    out.resize(len + peaks.len(), Knot::default());
    let mut end = len;
    for (j, &(at, kn)) in peaks.iter().enumerate().rev() {
        let at = at as usize;
        out.copy_within(at..end, at + j + 1);
        out[at + j] = kn;
        end = at;
    }
}

/// Widen `mm`, the knots' range, to the ray's true extrema beside the sampled extrema that
/// may hide them, without adding knots: steps of h miss a peak or a valley by up to the
/// field's curvature × h²/8, and the peak knots ([`refine_peaks`]) come only where a peak
/// rises more than the build's tolerance (ε/2), which a steep TF still shows (MIP under
/// `ct_vessels` was p99 1.9–2.7/255 on CT). The highest sampled maximum and the lowest sampled
/// minimum are searched on both sides always, another local extremum on a side whose tent (the
/// secants just outside, [`tent_tops`]) reaches beyond the current range. Only cells whose
/// corners reach beyond it are solved ([`walk_cells`]).
pub(super) fn widen_to_extrema(vol: &Volume, ray: &Ray, eps_t: f64, kn: &[Knot], mm: &mut [f32; 2], scratch: &mut PeakScratch) {
    if kn.len() < 2 || mm[0] > mm[1] || mm[0].is_nan() {
        return;
    }
    // Each side with the other end open, so that a cell is solved only where its corners
    // reach beyond that side's current extreme.
    let mut hi = [f32::NEG_INFINITY, mm[1]];
    beside_extrema(vol, ray, eps_t, kn, false, &mut hi, scratch);
    let mut lo = [mm[0], f32::INFINITY];
    beside_extrema(vol, ray, eps_t, kn, true, &mut lo, scratch);
    *mm = [lo[0], hi[1]];
}

/// [`widen_to_extrema`] on one side: the maxima (`mm[1]` raised) or, with `minima`, the
/// minima (`mm[0]` lowered; the screen runs on the negated values).
fn beside_extrema(vol: &Volume, ray: &Ray, eps_t: f64, kn: &[Knot], minima: bool, mm: &mut [f32; 2], scratch: &mut PeakScratch) {
    let sign = if minima { -1.0 } else { 1.0 };
    let v = &mut scratch.neg;
    v.clear();
    v.extend(kn.iter().map(|k| Knot { t: k.t, s: sign * k.s }));
    let avx2 = vol.sampler().avx2();
    let cand = &mut scratch.cand;
    let m = local_maxima(v, cand, avx2);
    let tops = &mut scratch.top;
    tent_tops(v, &mut scratch.slope, tops, avx2);
    // The current extreme, in the screen's (signed) values.
    let extreme = |mm: &[f32; 2]| if minima { -mm[0] } else { mm[1] };
    let first = extreme(mm);
    for &k in &cand[..m] {
        let k = k as usize;
        let top = v[k].s == first;
        let cur = extreme(mm);
        let Some((a, b)) = stretch(v, k, || top || tops[k - 1] > cur, || top || tops[k] > cur) else {
            continue;
        };
        walk_cells(vol, ray, v[a].t as f64, v[b].t as f64, eps_t, mm);
    }
}

/// The knots to search around the local maximum `k` of `v`: from the one before it where
/// `left()` (the peak may rise on that side; asked only where `k` has a knot before it), to
/// the one after it where `right()` (asked only where it has one after it); where a plateau
/// (a constant run) starts at `k`, only before it. None where neither side is searched.
fn stretch(v: &[Knot], k: usize, left: impl FnOnce() -> bool, right: impl FnOnce() -> bool) -> Option<(usize, usize)> {
    let b = if k + 1 < v.len() && v[k + 1].s < v[k].s { k + 1 } else { k };
    let a = k.saturating_sub(1);
    match (a < k && left(), b > k && right()) {
        (false, false) => None,
        (true, false) => Some((a, k)),
        (false, true) => Some((k, b)),
        (true, true) => Some((a, b)),
    }
}

/// The local maxima of the knots' values, written to `cand` (resized to the knots' length),
/// their number returned: rising into `k` (or `k` first) and not rising after it (or `k`
/// last; the interior ones by [`crate::spline::interior_extrema`]).
pub(super) fn local_maxima(kn: &[Knot], cand: &mut Vec<u32>, avx2: bool) -> usize {
    let n = kn.len();
    cand.clear();
    cand.resize(n, 0);
    if n < 2 {
        return n;
    }
    let m = crate::spline::interior_extrema::<false>(kn, cand, (kn[1].s <= kn[0].s) as usize, avx2);
    cand[m] = (n - 1) as u32;
    m + (kn[n - 2].s < kn[n - 1].s) as usize
}

/// Reusable buffers of [`refine_peaks`].
#[derive(Debug, Default)]
pub(crate) struct PeakScratch {
    /// The knots' values, negated for the minima ([`widen_to_extrema`]).
    neg: Vec<Knot>,
    cand: Vec<u32>,
    slope: Vec<f32>,
    top: Vec<f32>,
    peaks: Vec<(u32, Knot)>,
}
