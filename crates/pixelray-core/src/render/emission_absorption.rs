//! Emission–absorption (seed §8.3.1.3) along the spline, front to back, with three ways to
//! integrate a segment:
//! * [`Pre`]: the 2D pre-integrated table at a reference length, scaled to the segment's
//!   length (what the browser does);
//! * [`Exact`]: self-attenuating substeps ([`integrate_segment`], the accuracy reference);
//! * [`Riemann`]: midpoint samples at a fixed step, for comparison.
//!
//! The walk stops once the transmittance is below 1e-5.

use super::{Accumulator, KnotRange, RangeFn, Rgba};
use crate::spline::Knot;
use crate::tf::levels::{exp_neg, level_of, pair, ClearRanges, PAIRS};
use crate::tf::preint::{integrate_segment, LevelEntries, PreIntegrated2d};
use crate::tf::{RangeMaxTable, TfTable};

const OPAQUE_T: f64 = 1e-5;

#[derive(Default)]
struct Composite {
    c: [f64; 3],
    tr: f64,
}

impl Composite {
    fn new() -> Self {
        Composite { c: [0.0; 3], tr: 1.0 }
    }
    /// Add a segment's premultiplied colour and transmittance behind what is there.
    #[inline]
    fn add(&mut self, c: [f64; 3], tr: f64) -> bool {
        for (acc, x) in self.c.iter_mut().zip(c) {
            *acc += self.tr * x;
        }
        self.tr *= tr;
        self.tr >= OPAQUE_T
    }
    /// Add a group of segments ([`composite_group`]) behind what is there.
    #[inline]
    fn add_group(&mut self, c: [f32; 4], tr: f32) -> bool {
        for (acc, x) in self.c.iter_mut().zip(c) {
            *acc += self.tr * x as f64;
        }
        self.tr *= tr as f64;
        self.tr >= OPAQUE_T
    }
    fn rgba(&self) -> Rgba {
        [self.c[0] as f32, self.c[1] as f32, self.c[2] as f32, (1.0 - self.tr) as f32]
    }
}

pub(crate) struct Exact<'a> {
    rm: &'a RangeMaxTable,
    acc: Composite,
}

impl<'a> Exact<'a> {
    pub fn new(rm: &'a RangeMaxTable) -> Self {
        Exact { rm, acc: Composite::new() }
    }
}

impl Accumulator for Exact<'_> {
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        super::below(mm, knots, 0.0, false, &|a, b| self.rm.max_alpha(a, b)).then_some([0.0; 4])
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let l = (b.t - a.t) as f64;
        let table = self.rm.table();
        let kmax = table.density_scale as f64 * self.rm.max_alpha(a.s, b.s) as f64;
        if l <= 0.0 || kmax <= 0.0 {
            return true;
        }
        let (c, tr) = integrate_segment(table, a.s, b.s, l, kmax);
        self.acc.add(c, tr)
    }
    fn finish(&mut self) -> Rgba {
        self.acc.rgba()
    }
}

pub(crate) struct Pre<'a> {
    pre: &'a PreIntegrated2d,
    at_levels: bool,
    acc: Composite,
    /// The segments not yet composited (on the level-pair table), made at the first push (a
    /// pixel its range decides never zeroes the buffers).
    group: Option<Group>,
    /// Composite groups with AVX2 (the same result as without).
    avx2: bool,
}

impl<'a> Pre<'a> {
    /// `at_levels`: the spline's scalars sit exactly on the table's grid levels. `avx2`: the
    /// CPU has AVX2 ([`avx2`]; the result does not depend on it).
    pub fn new(pre: &'a PreIntegrated2d, at_levels: bool, avx2: bool) -> Self {
        Pre {
            pre,
            at_levels,
            acc: Composite::new(),
            group: None,
            avx2,
        }
    }
}

/// The TF's clear ranges on `m` levels as a range max: 0 on a clear range, 1 elsewhere.
struct ClearOn<'a>(&'a ClearRanges, usize);

impl RangeFn for ClearOn<'_> {
    #[inline]
    fn scalars(&self, a: f32, b: f32) -> f32 {
        let m = self.1;
        if self.0.clear(level_of(a, m), level_of(b, m)) {
            0.0
        } else {
            1.0
        }
    }
    #[inline]
    fn levels(&self, lo: u8, hi: u8, m: usize) -> Option<f32> {
        (m == self.1).then(|| if self.0.clear(lo as usize, hi as usize) { 0.0 } else { 1.0 })
    }
}

impl Accumulator for Pre<'_> {
    /// Read at the levels, every entry inside a transparent range is exactly clear (a
    /// bilinear read could still blend in a neighbouring level, so not there).
    fn blank(&self, mm: [f32; 2], knots: KnotRange) -> Option<Rgba> {
        let f = ClearOn(self.pre.clear_ranges(), self.pre.m);
        (self.at_levels && super::below(mm, knots, 0.0, false, &f)).then_some([0.0; 4])
    }
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let l = b.t - a.t;
        if let Some(t) = self.pre.level_table().filter(|_| self.at_levels) {
            let (i, j) = (t.level(a.s), t.level(b.s));
            return t.clear(i, j) || self.push(&t, pair(i, j) as u32, l);
        }
        if l <= 0.0 {
            return true;
        }
        let v = if self.at_levels {
            self.pre.segment_at_levels(a.s, b.s, l as f64)
        } else {
            self.pre.segment(a.s, b.s, l as f64)
        };
        self.acc.add([v[0], v[1], v[2]], 1.0 - v[3])
    }
    /// On the levels, see [`Pre::walk`].
    fn run(&mut self, k: &[Knot]) -> bool {
        let Some(t) = self.pre.level_table().filter(|_| self.at_levels) else {
            return k.windows(2).all(|w| self.segment(w[0], w[1]));
        };
        self.walk(&t, k, |i| t.level(k[i].s))
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        let Some(t) = self.pre.level_table().filter(|_| self.at_levels && levels.len() == k.len()) else {
            return self.run(k);
        };
        self.walk_bytes(&t, k, levels)
    }
    fn finish(&mut self) -> Rgba {
        if let Some(t) = self.pre.level_table().filter(|_| self.at_levels) {
            self.flush_partial(&t);
        }
        self.acc.rgba()
    }
}

/// The segments of one spline on the level-pair table that wait to be composited: their
/// level pairs and lengths, in traversal order. Every [`GROUP`] of them is composited at
/// once ([`composite_group`]), whichever walk pushed them, so every walk gives the same
/// result bit for bit; [`BATCH`] groups are composited together (their sums do not depend
/// on one another, so their arithmetic overlaps) and then added in order.
struct Group {
    pair: [u32; BATCH * GROUP + GROUP],
    len: [f32; BATCH * GROUP + GROUP],
    q: usize,
}

/// Segments composited together: one AVX2 vector of them.
const GROUP: usize = 8;
/// Groups composited at a time.
const BATCH: usize = 4;

impl Group {
    fn new() -> Self {
        Group {
            pair: [0; BATCH * GROUP + GROUP],
            len: [0.0; BATCH * GROUP + GROUP],
            q: 0,
        }
    }
}

/// One group of segments (level pairs `pair`, lengths `len`) on the level-pair table `lv`,
/// composited front to back: its premultiplied colour (per channel; the fourth lane is not
/// used) in front of a transmittance of one, and its transmittance. In single precision
/// with the transmittances' running products as a vector scan (steps 1, 2, 4) and the
/// colours summed over the even and the odd segments apart: the order [`simd::composite`]
/// computes in, so that the two agree bit for bit.
#[inline]
fn composite_group(lv: &[[f32; 4]; PAIRS], inv_l: f32, pair: &[u32; GROUP], len: &[f32; GROUP]) -> ([f32; 4], f32) {
    let e: [[f32; 4]; GROUP] = std::array::from_fn(|i| lv[pair[i] as usize & (PAIRS - 1)]);
    let tr: [f32; GROUP] = std::array::from_fn(|i| exp_neg(e[i][3] * (len[i] * inv_l)));
    let mut s = tr;
    for d in [1, 2, 4] {
        let prev = s;
        for i in d..GROUP {
            s[i] = prev[i] * prev[i - d];
        }
    }
    // Each segment's weight: the transmittance in front of it (within the group) times its
    // opacity.
    let w: [f32; GROUP] = std::array::from_fn(|i| {
        let front = if i == 0 { 1.0 } else { s[i - 1] };
        front * (1.0 - tr[i])
    });
    let (mut even, mut odd) = ([0.0f32; 4], [0.0f32; 4]);
    for i in (0..GROUP).step_by(2) {
        for c in 0..4 {
            even[c] += w[i] * e[i][c];
            odd[c] += w[i + 1] * e[i + 1][c];
        }
    }
    (std::array::from_fn(|c| even[c] + odd[c]), s[GROUP - 1])
}

/// [`composite_group`] on each of the first `groups` groups of a batch (the others left clear).
fn batch(
    lv: &[[f32; 4]; PAIRS],
    inv_l: f32,
    pair: &[u32; BATCH * GROUP],
    len: &[f32; BATCH * GROUP],
    groups: usize,
) -> [([f32; 4], f32); BATCH] {
    std::array::from_fn(|b| {
        if b < groups {
            let r = b * GROUP..(b + 1) * GROUP;
            composite_group(
                lv,
                inv_l,
                pair[r.clone()].try_into().expect("a group"),
                len[r].try_into().expect("a group"),
            )
        } else {
            ([0.0; 4], 1.0)
        }
    })
}

impl Pre<'_> {
    /// Push a segment that is not clear (pair index `p`, length `l`; none of zero length);
    /// `false` once the composite is opaque.
    #[inline(always)]
    fn push(&mut self, t: &LevelEntries, p: u32, l: f32) -> bool {
        if l > 0.0 {
            let g = self.group.get_or_insert_with(Group::new);
            g.pair[g.q] = p;
            g.len[g.q] = l;
            g.q += 1;
            if g.q == BATCH * GROUP {
                return self.flush(t);
            }
        }
        true
    }
    /// Composite the first [`BATCH`] groups of waiting segments and move the rest forward;
    /// `false` (and nothing left waiting) once the composite is opaque. (Not inlined into the
    /// walks, whose loops would otherwise reload this one's constants at every segment.)
    #[inline(never)]
    fn flush(&mut self, t: &LevelEntries) -> bool {
        let go = self.composite(t, BATCH);
        let g = self.group.as_mut().expect("a full batch was pushed");
        g.q -= BATCH * GROUP;
        g.pair.copy_within(BATCH * GROUP.., 0);
        g.len.copy_within(BATCH * GROUP.., 0);
        if !go {
            g.q = 0;
        }
        go
    }
    /// Composite the first `groups` (≤ [`BATCH`]) groups and add them in order, up to the
    /// one that makes the composite opaque (then `false`); the batch's other segments are
    /// of length zero.
    fn composite(&mut self, t: &LevelEntries, groups: usize) -> bool {
        let Some(g) = &self.group else {
            return true;
        };
        let pair: &[u32; BATCH * GROUP] = g.pair[..BATCH * GROUP].try_into().expect("a batch");
        let len: &[f32; BATCH * GROUP] = g.len[..BATCH * GROUP].try_into().expect("a batch");
        #[cfg(target_arch = "x86_64")]
        let sums = if self.avx2 {
            // SAFETY: the CPU has AVX2 (`Pre::new`'s `avx2`).
            unsafe { simd::composite_batch(t.entries(), t.inv_l_ref, pair, len, groups) }
        } else {
            batch(t.entries(), t.inv_l_ref, pair, len, groups)
        };
        #[cfg(not(target_arch = "x86_64"))]
        let sums = batch(t.entries(), t.inv_l_ref, pair, len, groups);
        sums[..groups].iter().all(|&(c, tr)| self.acc.add_group(c, tr))
    }
    /// Composite what waits (less than a batch), padded with segments of length zero, which
    /// add nothing.
    fn flush_partial(&mut self, t: &LevelEntries) {
        let Some(g) = self.group.as_mut().filter(|g| g.q > 0) else {
            return;
        };
        let groups = g.q.div_ceil(GROUP);
        for i in g.q..BATCH * GROUP {
            g.pair[i] = 0;
            g.len[i] = 0.0;
        }
        g.q = 0;
        self.composite(t, groups);
    }
    /// The knots of one run (with `level(i)`, knot `i`'s level), front to back: the segments
    /// the TF leaves clear are passed over on their levels alone (two reads each, the knots'
    /// depths not read); the others are pushed to the group.
    #[inline]
    fn walk(&mut self, t: &LevelEntries, k: &[Knot], level: impl Fn(usize) -> u8) -> bool {
        let Some(mut li) = (!k.is_empty()).then(|| level(0)) else {
            return true;
        };
        for i in 1..k.len() {
            let lj = level(i);
            if !t.clear(li, lj) && !self.push(t, pair(li, lj) as u32, k[i].t - k[i - 1].t) {
                return false;
            }
            li = lj;
        }
        true
    }
    /// [`Self::walk`] on the knots' byte levels `lv` (one per knot): where the TF's clear
    /// ranges are a few intervals, 16 segments' clear tests at a time, as byte-wise vector
    /// operations ([`crate::tf::levels::ClearMask16::not_clear`], tested equal to the
    /// pair test), and with AVX2 the segments not clear of eight at a time pushed together.
    #[inline]
    fn walk_bytes(&mut self, t: &LevelEntries, k: &[Knot], lv: &[u8]) -> bool {
        let Some(iv) = t.intervals.filter(|_| k.len() == lv.len()) else {
            return self.walk(t, k, |i| lv[i]);
        };
        let n = k.len();
        let iv = iv.mask16();
        let mut i = 1; // the segment from knot i − 1 to knot i
        while i + 16 <= n {
            let w: &[u8; 17] = lv[i - 1..i + 16].try_into().expect("17 levels");
            // The segments not clear, as bits.
            let m = iv.not_clear(w);
            if m != 0 && !self.push16(t, k, lv, i, m) {
                return false;
            }
            i += 16;
        }
        if i < n {
            // The last (fewer than 16) segments the same way, from copies padded with the
            // last knot (their bits masked off).
            let r = n - i;
            let (mut kb, mut wb) = ([k[n - 1]; 17], [lv[n - 1]; 17]);
            kb[..=r].copy_from_slice(&k[i - 1..]);
            wb[..=r].copy_from_slice(&lv[i - 1..]);
            let m = iv.not_clear(&wb) & ((1 << r) - 1);
            if m != 0 && !self.push16(t, &kb, &wb, 1, m) {
                return false;
            }
        }
        true
    }
    /// Push the segments ending at knots `i .. i + 16` whose bits are set in `m` (not clear);
    /// `false` once the composite is opaque.
    #[inline(always)]
    fn push16(&mut self, t: &LevelEntries, k: &[Knot], lv: &[u8], i: usize, m: u32) -> bool {
        assert!(i >= 1 && i + 16 <= k.len() && k.len() == lv.len());
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: the CPU has AVX2; knots and levels `i − 1 .. i + 16` exist (above).
            return unsafe { self.push16_avx2(t, k, lv, i, m) };
        }
        let mut m = m;
        while m != 0 {
            let s = i + m.trailing_zeros() as usize;
            m &= m - 1;
            if !self.push(t, pair(lv[s - 1], lv[s]) as u32, k[s].t - k[s - 1].t) {
                return false;
            }
        }
        true
    }
    /// Push the segments ending at knots `i .. i + 16` whose bits are set in `m` (not clear),
    /// eight at a time: their pairs and lengths as vectors, those with a length above zero
    /// packed to the front and stored after the waiting ones (what [`Self::push`] does one
    /// by one).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn push16_avx2(&mut self, t: &LevelEntries, k: &[Knot], lv: &[u8], i: usize, m: u32) -> bool {
        use std::arch::x86_64::*;
        for h in [0, GROUP] {
            let bits = (m >> h) & 0xff;
            if bits == 0 {
                continue;
            }
            let j = i + h;
            // SAFETY (all reads): knots and levels j − 1 .. j + 8 are inside the slices.
            let kp = k.as_ptr() as *const f32;
            let depths = |at: usize| {
                let a = _mm256_loadu_ps(kp.add(2 * at));
                let b = _mm256_loadu_ps(kp.add(2 * at + 8));
                // (t0 t1 t4 t5 | t2 t3 t6 t7) → t0 .. t7
                let t = _mm256_shuffle_ps::<0b10_00_10_00>(a, b);
                _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(t)))
            };
            let l = _mm256_sub_ps(depths(j), depths(j - 1));
            let lp = lv.as_ptr();
            let li = _mm256_cvtepu8_epi32(_mm_loadl_epi64(lp.add(j - 1) as *const __m128i));
            let lj = _mm256_cvtepu8_epi32(_mm_loadl_epi64(lp.add(j) as *const __m128i));
            // `pair(li, lj)`: (lj − li) mod 256 above li.
            let p = _mm256_or_si256(
                _mm256_slli_epi32::<8>(_mm256_and_si256(_mm256_sub_epi32(lj, li), _mm256_set1_epi32(0xff))),
                li,
            );
            let keep = bits & _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(l, _mm256_setzero_ps())) as u32;
            if keep == 0 {
                continue;
            }
            let idx = _mm256_cvtepu8_epi32(_mm_loadl_epi64(crate::lanes::PACK[keep as usize].as_ptr() as *const __m128i));
            let g = self.group.get_or_insert_with(Group::new);
            debug_assert!(g.q < BATCH * GROUP);
            _mm256_storeu_si256(g.pair.as_mut_ptr().add(g.q) as *mut __m256i, _mm256_permutevar8x32_epi32(p, idx));
            _mm256_storeu_ps(g.len.as_mut_ptr().add(g.q), _mm256_permutevar8x32_ps(l, idx));
            g.q += keep.count_ones() as usize;
            if g.q >= BATCH * GROUP && !self.flush(t) {
                return false;
            }
        }
        true
    }
}

/// [`composite_group`] with AVX2: the same operations in the same order, lane by lane.
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{BATCH, GROUP, PAIRS};
    use std::arch::x86_64::*;

    /// [`crate::tf::levels::exp_neg`] on four vectors of eight lanes, each operation on all
    /// four before the next (so that the four chains of dependent operations overlap); the
    /// same operations as on one lane (inputs are not NaN).
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn exp_neg_n<const N: usize>(x: [__m256; N]) -> [__m256; N] {
        const C: [f32; 6] = crate::tf::levels::EXP_NEG_POLY;
        let c = x.map(|x| _mm256_min_ps(_mm256_max_ps(x, _mm256_setzero_ps()), _mm256_set1_ps(87.0)));
        let y = c.map(|c| _mm256_mul_ps(_mm256_xor_ps(c, _mm256_set1_ps(-0.0)), _mm256_set1_ps(std::f32::consts::LOG2_E)));
        let n = y.map(|y| _mm256_floor_ps(_mm256_add_ps(y, _mm256_set1_ps(0.5))));
        let f: [__m256; N] = std::array::from_fn(|b| _mm256_sub_ps(y[b], n[b]));
        let mut p = f.map(|f| _mm256_mul_ps(f, _mm256_set1_ps(C[5])));
        for k in (0..5).rev() {
            p = std::array::from_fn(|b| _mm256_mul_ps(f[b], _mm256_add_ps(_mm256_set1_ps(C[k]), p[b])));
        }
        std::array::from_fn(|b| {
            let biased = _mm256_and_si256(
                _mm256_castps_si256(_mm256_add_ps(n[b], _mm256_set1_ps(127.0 + 8_388_608.0))),
                _mm256_set1_epi32(0x7f_ffff),
            );
            _mm256_mul_ps(
                _mm256_add_ps(_mm256_set1_ps(1.0), p[b]),
                _mm256_castsi256_ps(_mm256_slli_epi32::<23>(biased)),
            )
        })
    }

    /// `x` moved up by `D` lanes, ones below (the scan's step).
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn shift_up<const D: i32, const BLEND: i32>(x: __m256) -> __m256 {
        let idx = _mm256_setr_epi32(-D, 1 - D, 2 - D, 3 - D, 4 - D, 5 - D, 6 - D, 7 - D);
        let idx = _mm256_and_si256(idx, _mm256_set1_epi32(7));
        _mm256_blend_ps::<BLEND>(_mm256_permutevar8x32_ps(x, idx), _mm256_set1_ps(1.0))
    }

    /// [`super::batch`]: its first `groups` groups.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn composite_batch(
        lv: &[[f32; 4]; PAIRS],
        inv_l: f32,
        pair: &[u32; BATCH * GROUP],
        len: &[f32; BATCH * GROUP],
        groups: usize,
    ) -> [([f32; 4], f32); BATCH] {
        let mut out = [([0.0; 4], 1.0); BATCH];
        match groups {
            0 => {}
            1 => out[..1].copy_from_slice(&composite_n::<1>(lv, inv_l, pair, len)),
            2 => out[..2].copy_from_slice(&composite_n::<2>(lv, inv_l, pair, len)),
            3 => out[..3].copy_from_slice(&composite_n::<3>(lv, inv_l, pair, len)),
            _ => out = composite_n::<BATCH>(lv, inv_l, pair, len),
        }
        out
    }

    /// The first `N` groups of a batch: [`super::composite_group`]'s operations on eight
    /// lanes, each step on the `N` groups before the next, so that their arithmetic overlaps.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn composite_n<const N: usize>(
        lv: &[[f32; 4]; PAIRS],
        inv_l: f32,
        pair: &[u32; BATCH * GROUP],
        len: &[f32; BATCH * GROUP],
    ) -> [([f32; 4], f32); N] {
        let base = lv.as_ptr() as *const f32;
        // SAFETY (the reads): every index is masked below PAIRS, so its entry is in the table.
        let e: [[__m128; GROUP]; N] =
            std::array::from_fn(|b| std::array::from_fn(|i| _mm_loadu_ps(base.add(4 * (pair[b * GROUP + i] as usize & (PAIRS - 1))))));
        // The entries' fourth floats (τ_L) as one vector per group: a transpose of their upper halves.
        let tau_l: [__m256; N] = std::array::from_fn(|b| {
            let two = |a: usize| _mm256_set_m128(e[b][a + 4], e[b][a]);
            _mm256_shuffle_ps::<0b11_10_11_10>(_mm256_unpackhi_ps(two(0), two(1)), _mm256_unpackhi_ps(two(2), two(3)))
        });
        let inv_l = _mm256_set1_ps(inv_l);
        let x: [__m256; N] =
            std::array::from_fn(|b| _mm256_mul_ps(tau_l[b], _mm256_mul_ps(_mm256_loadu_ps(len.as_ptr().add(b * GROUP)), inv_l)));
        let tr = exp_neg_n(x);
        let mut s = tr;
        s = s.map(|s| _mm256_mul_ps(s, shift_up::<1, 0b0000_0001>(s)));
        s = s.map(|s| _mm256_mul_ps(s, shift_up::<2, 0b0000_0011>(s)));
        s = s.map(|s| _mm256_mul_ps(s, shift_up::<4, 0b0000_1111>(s)));
        let mut w = [[0.0f32; GROUP]; N];
        for b in 0..N {
            let wb = _mm256_mul_ps(shift_up::<1, 0b0000_0001>(s[b]), _mm256_sub_ps(_mm256_set1_ps(1.0), tr[b]));
            _mm256_storeu_ps(w[b].as_mut_ptr(), wb);
        }
        let (mut even, mut odd) = ([_mm_setzero_ps(); N], [_mm_setzero_ps(); N]);
        for i in (0..GROUP).step_by(2) {
            for b in 0..N {
                even[b] = _mm_add_ps(even[b], _mm_mul_ps(_mm_set1_ps(w[b][i]), e[b][i]));
                odd[b] = _mm_add_ps(odd[b], _mm_mul_ps(_mm_set1_ps(w[b][i + 1]), e[b][i + 1]));
            }
        }
        std::array::from_fn(|b| {
            let mut c = [0.0f32; 4];
            _mm_storeu_ps(c.as_mut_ptr(), _mm_add_ps(even[b], odd[b]));
            (
                c,
                _mm256_cvtss_f32(_mm256_permutevar8x32_ps(s[b], _mm256_set1_epi32(GROUP as i32 - 1))),
            )
        })
    }
}

pub(crate) struct Riemann<'a> {
    table: &'a TfTable,
    h: f64,
    acc: Composite,
}

impl<'a> Riemann<'a> {
    pub fn new(table: &'a TfTable, h: f64) -> Self {
        Riemann {
            table,
            h,
            acc: Composite::new(),
        }
    }
}

impl Accumulator for Riemann<'_> {
    #[inline]
    fn segment(&mut self, a: Knot, b: Knot) -> bool {
        let l = (b.t - a.t) as f64;
        if l <= 0.0 {
            return true;
        }
        let n = (l / self.h).round().max(1.0);
        let dl = l / n;
        let d = self.table.density_scale as f64;
        for j in 0..n as usize {
            let s = a.s as f64 + (b.s - a.s) as f64 * ((j as f64 + 0.5) / n);
            let v = self.table.sample(s as f32);
            let alpha = 1.0 - (-(v[3] as f64) * d * dl).exp();
            let c = [v[0] as f64 * alpha, v[1] as f64 * alpha, v[2] as f64 * alpha];
            if !self.acc.add(c, 1.0 - alpha) {
                return false;
            }
        }
        true
    }
    fn finish(&mut self) -> Rgba {
        self.acc.rgba()
    }
}

/// Composite one spline with exact segments; premultiplied RGBA (tests, goldens).
pub fn composite_spline(knots: &[Knot], rm: &RangeMaxTable) -> Rgba {
    let mut e = Exact::new(rm);
    for w in knots.windows(2) {
        if !e.segment(w[0], w[1]) {
            break;
        }
    }
    e.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::avx2;
    use crate::spline::testing::{random_ray, Rng};
    use crate::tf::testing::random_table;
    use crate::tf::TieRule;

    #[test]
    fn the_vector_group_composite_is_the_scalar_one_bit_for_bit() {
        if !avx2() {
            return; // nothing to compare with: the scalar composite is the only one here
        }
        let mut rng = Rng(0x5eed_1234);
        let mut lv: Box<[[f32; 4]; PAIRS]> = vec![[0.0f32; 4]; PAIRS].into_boxed_slice().try_into().unwrap();
        for e in lv.iter_mut() {
            let u = rng.unit();
            // Clear entries, thin ones and nearly opaque ones.
            let tau = if u < 0.2 { 0.0 } else { (rng.unit() * rng.unit() * 30.0) as f32 };
            *e = [rng.unit() as f32, rng.unit() as f32, rng.unit() as f32, tau];
        }
        for g in 0..5_000 {
            let pair: [u32; BATCH * GROUP] = std::array::from_fn(|_| (rng.next_u64() % PAIRS as u64) as u32);
            let len: [f32; BATCH * GROUP] = std::array::from_fn(|i| if (g + i) % 11 == 0 { 0.0 } else { (rng.unit() * 3.0) as f32 });
            let inv_l = (0.2 + rng.unit() * 4.0) as f32;
            let bits = |b: [([f32; 4], f32); BATCH]| b.map(|(c, tr)| (c.map(f32::to_bits), tr.to_bits()));
            let want = bits(batch(&lv, inv_l, &pair, &len, BATCH));
            // SAFETY: the CPU has AVX2 (checked above).
            let got = bits(unsafe { simd::composite_batch(&lv, inv_l, &pair, &len, BATCH) });
            let n = 1 + g % BATCH;
            let part = bits(unsafe { simd::composite_batch(&lv, inv_l, &pair, &len, n) });
            assert_eq!(bits(batch(&lv, inv_l, &pair, &len, n)), part, "batch {g}, {n} groups");
            assert_eq!(want, got, "batch {g}: {pair:?} {len:?}");
        }
    }

    #[test]
    fn walks_with_and_without_avx2_and_segment_by_segment_agree_bit_for_bit() {
        let mut rng = Rng(0xabc_def1);
        let mut walked_avx2 = 0;
        for case in 0..40 {
            let rm = RangeMaxTable::sparse(random_table(&mut rng, 256), TieRule::Smaller);
            let pre = PreIntegrated2d::on_levels(&rm, 256, 0.3 + rng.unit());
            let t = pre.level_table().unwrap();
            walked_avx2 += (t.intervals.is_some() && avx2()) as usize;
            for r in 0..10 {
                let n = 20 + (rng.next_u64() % 200) as usize;
                let mut k = random_ray(&mut rng, n);
                // On the levels, some knots at one depth (segments of length zero).
                for (i, x) in k.iter_mut().enumerate() {
                    x.s = (x.s * 255.0).round() / 255.0;
                    if i % 13 == 4 {
                        x.t = (x.t * 2.0).floor() / 2.0;
                    }
                }
                k.windows(2).for_each(|w| assert!(w[0].t <= w[1].t));
                let lv: Vec<u8> = k.iter().map(|x| level_of(x.s, 256) as u8).collect();
                let mut by_segment = Pre::new(&pre, true, false);
                for w in k.windows(2) {
                    if !by_segment.segment(w[0], w[1]) {
                        break;
                    }
                }
                let want = by_segment.finish().map(f32::to_bits);
                for simd in [false, avx2()] {
                    let mut p = Pre::new(&pre, true, simd);
                    p.run_levels(&k, &lv);
                    assert_eq!(p.finish().map(f32::to_bits), want, "case {case}, ray {r}, avx2 {simd}");
                    let mut p = Pre::new(&pre, true, simd);
                    p.run(&k);
                    assert_eq!(p.finish().map(f32::to_bits), want, "case {case}, ray {r}, avx2 {simd}, run");
                }
            }
        }
        assert!(!avx2() || walked_avx2 >= 5, "too few TFs whose clear ranges take the vector walk");
    }
}
