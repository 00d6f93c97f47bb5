//! Linear splines along a pixel ray (seed §8.1) and their simplification (§8.5).
//!
//! A spline is a knot list `(t, s)` with increasing `t`; the scalar is linear between knots.
//! Every simplifier takes the original knots and a vertical-distance threshold `ε` (normalised
//! scalar units) and writes a spline with every original knot within `ε` of it.

mod bottom_up;
mod colinear;
mod greedy;
mod min_knots;

pub use bottom_up::{bottom_up, bottom_up_ordered};
pub use colinear::colinear;
pub use greedy::{lokovic_veach, lokovic_veach_pinned, srivastava};
pub use min_knots::min_knots;

use crate::{Error, Result};

/// One knot of a per-pixel linear spline: depth `t` (world units from the image plane) and
/// normalised scalar `s`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct Knot {
    pub t: f32,
    pub s: f32,
}

/// The simplification methods. `BottomUp` is the seed's; the others are for comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Simplifier {
    /// Seed §8.5: pairwise merges in passes until no pair merges. Endpoints on original knots.
    BottomUp,
    /// The same merges, cheapest first: knot count monotone in ε.
    BottomUpOrdered,
    /// Lokovic & Veach (deep shadow maps): greedy with free (offset) endpoints.
    LokovicVeach,
    /// Srivastava: greedy with endpoints on original knots.
    Srivastava,
    /// Exact removal of colinear runs (ε is ignored and taken as 0).
    Colinear,
    /// Fewest knots under the same constraint (endpoints on original knots): the lower bound.
    MinKnots,
}

impl Simplifier {
    pub const ALL: [Simplifier; 6] = [
        Simplifier::BottomUp,
        Simplifier::BottomUpOrdered,
        Simplifier::LokovicVeach,
        Simplifier::Srivastava,
        Simplifier::Colinear,
        Simplifier::MinKnots,
    ];
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL.iter().copied().find(|m| m.name() == name).ok_or_else(|| {
            Error::InvalidParameter(format!(
                "unknown simplifier '{name}' (expected one of bottom_up, bottom_up_ordered, lokovic_veach, srivastava, colinear, min_knots)"
            ))
        })
    }
    pub fn name(self) -> &'static str {
        match self {
            Simplifier::BottomUp => "bottom_up",
            Simplifier::BottomUpOrdered => "bottom_up_ordered",
            Simplifier::LokovicVeach => "lokovic_veach",
            Simplifier::Srivastava => "srivastava",
            Simplifier::Colinear => "colinear",
            Simplifier::MinKnots => "min_knots",
        }
    }
    /// [`Simplifier::apply`] keeping the knots at the indices `pins` (increasing, from
    /// [`turning_points`]) at their exact values. Lokovic–Veach does so in its own walk; the
    /// others keep their end knots exactly, so they simplify the pieces between pins
    /// (`piece` is scratch).
    pub fn apply_pinned(self, knots: &[Knot], eps: f32, pins: &[u32], out: &mut Vec<Knot>, piece: &mut Vec<Knot>) {
        if pins.is_empty() {
            return self.apply(knots, eps, out);
        }
        if self == Simplifier::LokovicVeach {
            return lokovic_veach_pinned(knots, eps, pins, out);
        }
        out.clear();
        let mut a = 0usize;
        let ends = pins.iter().map(|&p| p as usize).chain(std::iter::once(knots.len() - 1));
        for b in ends {
            if b <= a {
                continue;
            }
            self.apply(&knots[a..=b], eps, piece);
            let skip = usize::from(!out.is_empty()); // the shared knot is already there
            out.extend_from_slice(&piece[skip..]);
            a = b;
        }
    }
    /// Simplify `knots` into `out` (cleared first).
    pub fn apply(self, knots: &[Knot], eps: f32, out: &mut Vec<Knot>) {
        out.clear();
        match self {
            Simplifier::BottomUp => bottom_up(knots, eps, out),
            Simplifier::BottomUpOrdered => bottom_up_ordered(knots, eps, out),
            Simplifier::LokovicVeach => lokovic_veach(knots, eps, out),
            Simplifier::Srivastava => srivastava(knots, eps, out),
            Simplifier::Colinear => colinear(knots, out),
            Simplifier::MinKnots => min_knots(knots, eps, out),
        }
    }
}

/// The turning points of the spline's zigzag with swings of at least `swing`: alternately
/// the highest knot of a rise and the lowest of a fall, each differing from the next by
/// `swing` or more (the first of equal knots; never the two ends). These are its
/// significant local extrema, the ones a simplification must not move.
///
/// The walk visits only the knots where the values turn ([`interior_extrema`]) and the two
/// ends: between two of those the values only rise or only fall, and the walk's state
/// changes only at a new highest (lowest) value or at a swing back, which such a stretch
/// reaches first at its far end. So it finds the same points as a walk over every knot
/// (tested), over about a fifth of the knots on CT rays.
pub fn turning_points(knots: &[Knot], swing: f32, out: &mut Vec<u32>) {
    out.clear();
    // A swing of 0 would make every knot a turning point; the smallest is one above 0.
    let swing = swing.max(f32::MIN_POSITIVE);
    let n = knots.len();
    if n < 3 {
        return;
    }
    // The knots to visit, in `out`; the turning points are written over them in place (the
    // walk writes the w-th point after reading more than w of them).
    out.resize(n, 0);
    out[0] = 0;
    let m = interior_extrema::<true>(knots, out, 1, crate::lanes::avx2());
    out[m] = (n - 1) as u32;
    let m = m + 1;
    let s = |i: u32| knots[i as usize].s;
    // Until the first swing: the lowest and highest knots so far.
    let (mut lo, mut hi) = (0u32, 0u32);
    let mut r = 1;
    let rising;
    loop {
        if r == m {
            out.clear();
            return;
        }
        let i = out[r];
        if s(i) < s(lo) {
            lo = i;
        }
        if s(i) > s(hi) {
            hi = i;
        }
        r += 1;
        if s(hi) - s(lo) >= swing {
            rising = hi > lo;
            break;
        }
    }
    let mut w = 0;
    let first = if rising { lo } else { hi };
    if first != 0 {
        out[w] = first;
        w += 1;
    }
    let mut cand = if rising { hi } else { lo };
    // Falls are rises of the negated values (exact in floats): one loop for both, where a
    // new candidate is a conditional move, not an unpredictable branch.
    let mut sign: f32 = if rising { 1.0 } else { -1.0 };
    let mut best = sign * s(cand);
    while r < m {
        let j = out[r];
        r += 1;
        let v = sign * s(j);
        let up = v > best;
        cand = if up { j } else { cand };
        best = if up { v } else { best };
        // (best − v is 0 where v is the new candidate, so swing > 0 excludes that case.)
        if best - v >= swing {
            out[w] = cand;
            w += 1;
            sign = -sign;
            cand = j;
            best = -v;
        }
    }
    out.truncate(w);
}

/// Write at `cand[m..]` the interior knots `1..n − 1` where the values turn, in order, and
/// return the new count: local maxima (rising into k, not rising after it) and, with
/// `MINIMA`, local minima (falling into k, not falling after it): the first knot of a
/// plateau. Written without branches on the values (a turn is an unpredictable case): each
/// index is stored and the count advanced by whether it is one; with AVX2 eight at a time,
/// as a mask and the left-packed indices it selects. `cand` holds at least `n` entries and
/// `m` at most one more than the knots before the first interior one.
pub(crate) fn interior_extrema<const MINIMA: bool>(kn: &[Knot], cand: &mut [u32], mut m: usize, avx2: bool) -> usize {
    let n = kn.len();
    if n < 3 {
        return m;
    }
    assert!(cand.len() >= n && m <= 1, "room for every knot's index");
    let mut i = 1;
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the caller's flag says the CPU has AVX2; the room was checked above.
        (i, m) = unsafe { simd::interior_extrema::<MINIMA>(kn, cand, m) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = avx2;
    for i in i..n - 1 {
        let (a, b, c) = (kn[i - 1].s, kn[i].s, kn[i + 1].s);
        cand[m] = i as u32;
        m += ((a < b && c <= b) || (MINIMA && a > b && c >= b)) as usize;
    }
    m
}

#[cfg(target_arch = "x86_64")]
mod simd {
    use super::Knot;
    use std::arch::x86_64::*;

    /// [`super::interior_extrema`] eight knots at a time, while eight more and one after
    /// them are in the knots. Returns the next index and the count.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn interior_extrema<const MINIMA: bool>(kn: &[Knot], cand: &mut [u32], mut m: usize) -> (usize, usize) {
        let n = kn.len();
        let p = kn.as_ptr() as *const f32;
        let odd = _mm256_setr_epi32(1, 3, 5, 7, 1, 3, 5, 7);
        // The values of knots j..j + 8 (a knot is (t, s)).
        let values = |j: usize| {
            let lo = _mm256_permutevar8x32_ps(_mm256_loadu_ps(p.add(2 * j)), odd);
            let hi = _mm256_permutevar8x32_ps(_mm256_loadu_ps(p.add(2 * j + 8)), odd);
            _mm256_blend_ps::<0xf0>(lo, hi)
        };
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let mut i = 1;
        while i + 8 < n {
            let (a, b, c) = (values(i - 1), values(i), values(i + 1));
            let mut turn = _mm256_and_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(a, b), _mm256_cmp_ps::<_CMP_LE_OQ>(c, b));
            if MINIMA {
                let low = _mm256_and_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(a, b), _mm256_cmp_ps::<_CMP_GE_OQ>(c, b));
                turn = _mm256_or_ps(turn, low);
            }
            let mask = _mm256_movemask_ps(turn) as usize;
            let pack = _mm256_cvtepu8_epi32(_mm_loadl_epi64(crate::lanes::PACK[mask].as_ptr().cast()));
            let idx = _mm256_permutevar8x32_epi32(_mm256_add_epi32(_mm256_set1_epi32(i as i32), lanes), pack);
            // m ≤ i (at most one entry per index before i, and one before the first), so
            // m + 8 ≤ i + 8 < n ≤ cand.len().
            debug_assert!(m + 8 <= cand.len());
            _mm256_storeu_si256(cand.as_mut_ptr().add(m).cast(), idx);
            m += mask.count_ones() as usize;
            i += 8;
        }
        (i, m)
    }
}

/// Validate an ε threshold.
pub fn check_epsilon(eps: f64) -> Result<f32> {
    if !(eps.is_finite() && (0.0..=1.0).contains(&eps)) {
        return Err(Error::InvalidParameter(format!("epsilon {eps} must be in [0, 1]")));
    }
    Ok(eps as f32)
}

/// Value of the spline at `t` (clamped to its ends); `None` for an empty spline.
pub fn eval(knots: &[Knot], t: f32) -> Option<f32> {
    let first = knots.first()?;
    let last = knots.last()?;
    if t <= first.t {
        return Some(first.s);
    }
    if t >= last.t {
        return Some(last.s);
    }
    let i = knots.partition_point(|k| k.t <= t);
    let (a, b) = (knots[i - 1], knots[i]);
    let w = (t - a.t) / (b.t - a.t);
    Some(a.s + (b.s - a.s) * w)
}

/// Largest vertical distance of any `original` knot from `simplified`.
pub fn max_vertical_error(original: &[Knot], simplified: &[Knot]) -> f32 {
    original
        .iter()
        .map(|k| (eval(simplified, k.t).unwrap_or(f32::NAN) - k.s).abs())
        .fold(0.0, f32::max)
}

/// Slope cone of the lines through `a` that pass within `eps` of `k` (`k.t > a.t`).
#[inline]
pub(crate) fn cone(a: Knot, k: Knot, eps: f64) -> (f64, f64) {
    let inv = 1.0 / (k.t as f64 - a.t as f64).max(1e-30);
    let ds = k.s as f64 - a.s as f64;
    ((ds - eps) * inv, (ds + eps) * inv)
}

/// Whether every knot of `between` lies within `eps` of the line from `a` to `b`.
#[inline]
pub(crate) fn within(a: Knot, b: Knot, between: &[Knot], eps: f64) -> bool {
    // f32 keeps this loop vectorisable; depths are taken relative to `a`, so the rounding is
    // that of one product, far below the slack.
    let dt = b.t - a.t;
    let m = if dt > 0.0 { (b.s - a.s) / dt } else { 0.0 };
    // A small absolute slack keeps knots that are exactly on the line mergeable.
    let tol = eps as f32 + 1e-6;
    let mut worst = 0.0f32;
    for chunk in between.chunks(16) {
        for k in chunk {
            worst = worst.max((a.s + m * (k.t - a.t) - k.s).abs());
        }
        if worst > tol {
            return false;
        }
    }
    true
}

#[cfg(test)]
pub(crate) mod testing {
    use super::Knot;

    /// A seeded generator (proptest's ChaCha) for the randomised equivalence tests that draw
    /// many structured values by hand; property tests draw from `crate::testing`'s strategies.
    pub struct Rng {
        inner: proptest::test_runner::TestRng,
    }
    #[allow(non_snake_case)]
    pub fn Rng(seed: u64) -> Rng {
        let mut bytes = [0u8; 32];
        bytes[..8].copy_from_slice(&seed.to_le_bytes());
        Rng {
            inner: proptest::test_runner::TestRng::from_seed(proptest::test_runner::RngAlgorithm::ChaCha, &bytes),
        }
    }
    impl Rng {
        pub fn next_u64(&mut self) -> u64 {
            proptest::prelude::RngCore::next_u64(&mut self.inner)
        }
        pub fn unit(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
        /// A random scalar interval `s1 ≤ s2` in [0, 1].
        pub fn interval(&mut self) -> (f32, f32) {
            let (a, b) = (self.unit() as f32, self.unit() as f32);
            (a.min(b), a.max(b))
        }
    }

    /// A random smooth-ish ray function with noise, flats and jumps.
    pub fn random_ray(rng: &mut Rng, n: usize) -> Vec<Knot> {
        let f1 = rng.unit() * 20.0;
        let f2 = rng.unit() * 3.0;
        let noise = rng.unit() * 0.05;
        let flat = rng.unit() < 0.3;
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.5 + 3.0;
                let mut s = 0.5 + 0.3 * (t * f1 / n as f64).sin() + 0.15 * (t * f2 / 7.0).cos();
                s += noise * (rng.unit() - 0.5);
                if flat && (i / 17) % 3 == 0 {
                    s = 0.1;
                }
                Knot {
                    t: t as f32,
                    s: s.clamp(0.0, 1.0) as f32,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::testing::*;
    use super::*;
    use crate::testing::{check, level_ray, ray};
    use proptest::prelude::*;

    const EPS: [f32; 5] = [0.0, 0.005, 0.01, 0.02, 0.05];

    // Every method's ε bound with and without pins: tests/it/properties.rs (proptest, shrinking).

    /// The turning points by a walk over every knot (the definition, for the test below).
    fn turning_points_every_knot(knots: &[Knot], swing: f32) -> Vec<u32> {
        let swing = swing.max(f32::MIN_POSITIVE);
        let n = knots.len();
        let mut out = Vec::new();
        if n < 3 {
            return out;
        }
        let (mut lo, mut hi) = (0usize, 0usize);
        let mut i = 1;
        let rising = loop {
            if i == n {
                return out;
            }
            let s = knots[i].s;
            if s < knots[lo].s {
                lo = i;
            }
            if s > knots[hi].s {
                hi = i;
            }
            i += 1;
            if knots[hi].s - knots[lo].s >= swing {
                break hi > lo;
            }
        };
        let first = if rising { lo } else { hi };
        if first != 0 {
            out.push(first as u32);
        }
        let mut cand = if rising { hi } else { lo };
        let mut sign: f32 = if rising { 1.0 } else { -1.0 };
        let mut best = sign * knots[cand].s;
        for (j, k) in knots.iter().enumerate().skip(i) {
            let v = sign * k.s;
            if v > best {
                cand = j;
                best = v;
            }
            if best - v >= swing {
                out.push(cand as u32);
                sign = -sign;
                cand = j;
                best = -v;
            }
        }
        out
    }

    #[test]
    fn turns_are_the_same_by_lanes_and_one_by_one() {
        check(2000, level_ray(0..70), |ray| {
            let n = ray.len();
            let found = |minima: bool, avx2: bool| {
                let mut cand = vec![0u32; n];
                let m = if minima {
                    interior_extrema::<true>(&ray, &mut cand, 0, avx2)
                } else {
                    interior_extrema::<false>(&ray, &mut cand, 0, avx2)
                };
                cand.truncate(m);
                cand
            };
            for minima in [false, true] {
                let truth: Vec<u32> = (1..n.saturating_sub(1))
                    .filter(|&k| {
                        let (a, b, c) = (ray[k - 1].s, ray[k].s, ray[k + 1].s);
                        (a < b && c <= b) || (minima && a > b && c >= b)
                    })
                    .map(|k| k as u32)
                    .collect();
                prop_assert_eq!(&found(minima, false), &truth);
                prop_assert_eq!(&found(minima, crate::lanes::avx2()), &truth, "vector");
            }
            Ok(())
        });
    }

    #[test]
    fn turning_points_over_the_turns_are_those_over_every_knot() {
        // Values on a few levels (plateaus, equal neighbours) and rays with runs and jumps.
        let rays = prop_oneof![level_ray(0..80), ray()];
        check(1500, rays, |ray| {
            let mut pins = Vec::new();
            for swing in [0.0f32, 0.1, 0.3, 0.6] {
                turning_points(&ray, swing, &mut pins);
                prop_assert_eq!(&pins, &turning_points_every_knot(&ray, swing), "swing {}", swing);
            }
            Ok(())
        });
    }

    #[test]
    fn turning_points_are_the_alternating_extrema_of_the_swing() {
        check(300, ray(), |ray| {
            let n = ray.len();
            let mut pins = Vec::new();
            for swing in [0.005f32, 0.01, 0.04, 0.2] {
                turning_points(&ray, swing, &mut pins);
                let p: Vec<usize> = pins.iter().map(|&i| i as usize).collect();
                prop_assert!(p.windows(2).all(|w| w[0] < w[1]), "not increasing");
                prop_assert!(p.iter().all(|&i| i > 0 && i + 1 < n), "an end is pinned");
                // Stretches between turning points (and the ends) are monotone up to `swing`:
                // no reversal of `swing` or more inside, so no extremum is missing.
                let mut ends = vec![0];
                ends.extend(&p);
                ends.push(n - 1);
                for w in ends.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    let rising = ray[b].s >= ray[a].s;
                    for i in a..=b {
                        for j in i..=b {
                            let back = if rising { ray[i].s - ray[j].s } else { ray[j].s - ray[i].s };
                            prop_assert!(back < swing, "swing {}: reversal {} in [{}, {}]", swing, back, a, b);
                        }
                    }
                }
                // Each turning point is the extreme of its two stretches, and they alternate
                // with swings of at least `swing`.
                for (k, &i) in p.iter().enumerate() {
                    let (a, b) = (ends[k], ends[k + 2]);
                    let is_max = ray[i].s > ray[a].s;
                    for j in a..=b {
                        prop_assert!(
                            if is_max { ray[j].s <= ray[i].s } else { ray[j].s >= ray[i].s },
                            "{} is not extreme",
                            i
                        );
                    }
                    if k > 0 {
                        prop_assert!((ray[i].s - ray[p[k - 1]].s).abs() >= swing, "swing too small");
                    }
                }
            }
            Ok(())
        });
    }

    #[test]
    fn endpoints_are_original_knots() {
        let methods = [
            Simplifier::BottomUp,
            Simplifier::BottomUpOrdered,
            Simplifier::Srivastava,
            Simplifier::Colinear,
            Simplifier::MinKnots,
        ];
        check(200, ray(), |ray| {
            let mut out = Vec::new();
            for m in methods {
                for eps in EPS {
                    m.apply(&ray, eps, &mut out);
                    for k in &out {
                        prop_assert!(ray.contains(k), "{:?}: knot {:?} is not an original knot", m, k);
                    }
                }
            }
            Ok(())
        });
    }

    #[test]
    fn knot_count_never_grows_with_eps() {
        check(300, ray(), |ray| {
            let mut out = Vec::new();
            for m in [Simplifier::BottomUpOrdered, Simplifier::MinKnots, Simplifier::Colinear] {
                let mut prev = usize::MAX;
                for eps in [0.0, 0.001, 0.002, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05, 0.1, 0.2] {
                    m.apply(&ray, eps, &mut out);
                    prop_assert!(out.len() <= prev, "{:?}: {} knots at eps {} > {}", m, out.len(), eps, prev);
                    prev = out.len();
                }
            }
            Ok(())
        });
    }

    #[test]
    fn min_knots_is_a_lower_bound() {
        let others = [
            Simplifier::BottomUp,
            Simplifier::BottomUpOrdered,
            Simplifier::Srivastava,
            Simplifier::Colinear,
        ];
        check(200, ray(), |ray| {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            for eps in EPS {
                Simplifier::MinKnots.apply(&ray, eps, &mut a);
                for m in others {
                    m.apply(&ray, eps, &mut b);
                    prop_assert!(a.len() <= b.len(), "{:?} beat the lower bound at eps {}", m, eps);
                }
            }
            Ok(())
        });
    }

    #[test]
    fn colinear_runs_collapse_exactly() {
        let ray: Vec<Knot> = (0..50)
            .map(|i| Knot {
                t: i as f32,
                s: if i < 20 { 0.5 } else { 0.5 + (i - 20) as f32 * 0.01 },
            })
            .collect();
        let mut out = Vec::new();
        colinear(&ray, &mut out);
        assert_eq!(out.len(), 3);
        bottom_up(&ray, 0.0, &mut out);
        assert_eq!(out.len(), 3);
        bottom_up_ordered(&ray, 0.0, &mut out);
        assert_eq!(out.len(), 3);
    }

    /// The seed's pass-based bottom-up is *not* monotone in ε: merges made at a larger ε
    /// shift the pairing of later passes. This pins the finding (see `bottom_up_ordered`);
    /// it also bounds how often it happens on these rays.
    #[test]
    fn pass_based_bottom_up_is_not_monotone_in_eps() {
        let mut rng = Rng(99);
        let mut out = Vec::new();
        let (mut violations, mut pairs) = (0usize, 0usize);
        for _ in 0..300 {
            let n = 2 + (rng.next_u64() % 400) as usize;
            let ray = random_ray(&mut rng, n);
            let mut prev = usize::MAX;
            for eps in [0.0, 0.001, 0.002, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05, 0.1, 0.2] {
                bottom_up(&ray, eps, &mut out);
                violations += (out.len() > prev) as usize;
                pairs += 1;
                prev = out.len();
            }
        }
        assert!(violations > 0, "no counterexample found: the module notes need updating");
        assert!(violations * 20 < pairs, "{violations} of {pairs} steps grew");
    }

    #[test]
    fn short_splines_pass_through() {
        let mut out = Vec::new();
        for m in Simplifier::ALL {
            m.apply(&[], 0.1, &mut out);
            assert!(out.is_empty());
            let one = [Knot { t: 1.0, s: 0.3 }];
            m.apply(&one, 0.1, &mut out);
            assert_eq!(out, one);
        }
    }

    #[test]
    fn eval_interpolates() {
        let k = [Knot { t: 0.0, s: 0.0 }, Knot { t: 2.0, s: 1.0 }, Knot { t: 4.0, s: 0.0 }];
        assert_eq!(eval(&k, 1.0), Some(0.5));
        assert_eq!(eval(&k, 3.0), Some(0.5));
        assert_eq!(eval(&k, -1.0), Some(0.0));
        assert_eq!(eval(&[], 1.0), None);
    }
}
