//! Emission–absorption (seed §8.3.1.3) along the spline, front to back, with three ways to
//! integrate a segment:
//! * [`Pre`]: the 2D pre-integrated table at a reference length, scaled to the segment's
//!   length (what the browser does);
//! * [`Exact`]: self-attenuating substeps ([`integrate_segment`], the accuracy reference);
//! * [`Riemann`]: midpoint samples at a fixed step, for comparison.
//!
//! The walk stops once the transmittance is below 1e-5.

use super::{Accumulator, KnotRange, LaneScratch, LevelPixel, RangeFn, Rgba};
use crate::lanes::Simd;
use crate::spline::Knot;
use crate::tf::levels::{exp_neg, length_bits, length_code, level_of, pair, ClearMask16, ClearRanges, PAIRS};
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
    /// Off the level-pair table: in double precision.
    acc: Composite,
    /// On the level-pair table: the transmittance in front and the premultiplied colour, in
    /// single precision, segment by segment ([`composite_step`]).
    t: f32,
    c: [f32; 3],
    /// Render pixels eight (AVX2) or sixteen (AVX-512) at a time
    /// ([`Accumulator::render_lanes`], the same result).
    simd: Simd,
}

impl<'a> Pre<'a> {
    /// `at_levels`: the spline's scalars sit exactly on the table's grid levels. `simd`: what
    /// the CPU has ([`Simd::detect`]; the result does not depend on it).
    pub fn new(pre: &'a PreIntegrated2d, at_levels: bool, simd: Simd) -> Self {
        Pre {
            pre,
            at_levels,
            acc: Composite::new(),
            t: 1.0,
            c: [0.0; 3],
            simd,
        }
    }
    /// The level-pair table, where the render reads it.
    #[inline]
    fn levels(&self) -> Option<LevelEntries<'a>> {
        self.pre.level_table().filter(|_| self.at_levels)
    }
}

/// One segment on the level-pair table (entry `e`, length `x` in units of the table's
/// reference length) composited behind the transmittance `t` and premultiplied colour `c`,
/// in single precision. This is the reference of the emission–absorption projection on the
/// levels: the lanes of [`simd::render8`] and [`simd512::render16`] do these operations in
/// this order (the browser's shader composites by the same recurrence, on its own table).
/// A segment's `x` is its [`length_code`]'s ([`depth_of`]).
#[inline(always)]
fn composite_step(t: &mut f32, c: &mut [f32; 3], e: [f32; 4], x: f32) {
    let tr = exp_neg(e[3] * x);
    let w = *t * (1.0 - tr);
    for (acc, x) in c.iter_mut().zip(e) {
        *acc += w * x;
    }
    *t *= tr;
}

/// The length of a segment of [`length_code`] `code` in units of the table's reference
/// length: its [`length_bits`] times `LENGTH_CODE_SCALE / L` (the lanes make the same product).
#[inline(always)]
fn depth_of(t: &LevelEntries, code: u16) -> f32 {
    length_bits(code) * t.code_to_depth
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
        if let Some(t) = self.levels() {
            let (i, j) = (t.level(a.s), t.level(b.s));
            return t.clear(i, j) || self.push(&t, pair(i, j), l);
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
        let Some(t) = self.levels() else {
            return k.windows(2).all(|w| self.segment(w[0], w[1]));
        };
        self.walk(&t, k, |i| t.level(k[i].s))
    }
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        let Some(t) = self.levels().filter(|_| levels.len() == k.len()) else {
            return self.run(k);
        };
        self.walk_bytes(&t, k, levels)
    }
    fn finish(&mut self) -> Rgba {
        if self.levels().is_some() {
            return [self.c[0], self.c[1], self.c[2], 1.0 - self.t];
        }
        self.acc.rgba()
    }
    /// On the levels, with clear ranges of a few intervals: a pixel of under two knots
    /// composites nothing (clear), and [`Self::blank`] is the test of its level range.
    fn clear_levels(&self) -> Option<ClearMask16> {
        self.levels().and_then(|t| t.intervals).map(|iv| iv.mask16())
    }
    fn lanes(&self) -> usize {
        match self.simd {
            _ if !cfg!(target_arch = "x86_64") || self.levels().is_none() => 0,
            Simd::Scalar => 0,
            Simd::Avx2 => 8,
            Simd::Avx512 => 16,
        }
    }
    fn render_lanes(&self, px: &[LevelPixel<'_>], scratch: &mut LaneScratch, out: &mut [Rgba]) {
        let t = self.levels().expect("render_lanes: on the level-pair table");
        let w = self.lanes();
        assert!(w > 0 && out.len() >= px.len() && px.iter().all(|p| p.lengths.len() == p.levels.len() && p.n <= p.levels.len()));
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has what `Pre::new`'s `simd` says (AVX-512 with AVX2, or AVX2);
        // every pixel has one level per knot.
        unsafe {
            if w == 16 {
                simd512::render16(&t, px, scratch, out)
            } else {
                simd::render8(&t, px, scratch, out)
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (t, scratch, out);
            unreachable!("no lanes here")
        }
    }
}

impl Pre<'_> {
    /// Composite a segment that is not clear (pair index `p`, length `l`, as its
    /// [`length_code`] gives it; one of code zero changes nothing); `false` once the
    /// composite is opaque.
    #[inline(always)]
    fn push(&mut self, t: &LevelEntries, p: usize, l: f32) -> bool {
        let code = length_code(l);
        if code != 0 {
            composite_step(&mut self.t, &mut self.c, t.entries()[p & (PAIRS - 1)], depth_of(t, code));
        }
        self.t >= OPAQUE_T as f32
    }
    /// The knots of one run (with `level(i)`, knot `i`'s level), front to back: the segments
    /// the TF leaves clear are passed over on their levels alone (two reads each, the knots'
    /// depths not read); the others are composited.
    #[inline]
    fn walk(&mut self, t: &LevelEntries, k: &[Knot], level: impl Fn(usize) -> u8) -> bool {
        let Some(mut li) = (!k.is_empty()).then(|| level(0)) else {
            return true;
        };
        for i in 1..k.len() {
            let lj = level(i);
            if !t.clear(li, lj) && !self.push(t, pair(li, lj), k[i].t - k[i - 1].t) {
                return false;
            }
            li = lj;
        }
        true
    }
    /// [`Self::walk`] on the knots' byte levels `lv` (one per knot): where the TF's clear
    /// ranges are a few intervals, 16 segments' clear tests at a time, as byte-wise vector
    /// operations ([`crate::tf::levels::ClearMask16::not_clear`], tested equal to the
    /// pair test).
    #[inline]
    fn walk_bytes(&mut self, t: &LevelEntries, k: &[Knot], lv: &[u8]) -> bool {
        let Some(iv) = t.intervals.filter(|_| k.len() == lv.len()) else {
            return self.walk(t, k, |i| lv[i]);
        };
        let iv = iv.mask16();
        let mut i = 1; // the segment from knot i − 1 to knot i
        while i < k.len() {
            let mut m = window16(&iv, lv, i, k.len());
            while m != 0 {
                let s = i + m.trailing_zeros() as usize;
                m &= m - 1;
                if !self.push(t, pair(lv[s - 1], lv[s]), k[s].t - k[s - 1].t) {
                    return false;
                }
            }
            i += 16;
        }
        true
    }
}

/// The clear test of the 16 segments ending at knots `i .. i + 16` among a pixel's `n` knots
/// (those past its last knot masked off): bit `j` set where segment `i + j` is not clear. `lv`
/// holds the pixel's levels and may go on past them (other pixels', read and masked off).
#[inline(always)]
fn window16(iv: &ClearMask16, lv: &[u8], i: usize, n: usize) -> u32 {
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

/// Segments gathered per lane before they are composited: at least this many (or all that
/// are left), in one batch of [`simd::render8`] or [`simd512::render16`].
const ROUND: usize = 128;
/// Room per lane in a [`LaneScratch`]: a batch's segments, the last window's and the
/// sixteen a vector store writes.
const LANE: usize = ROUND + 32;

/// The body of each vector module's `gather` (one text for both, expanded where its `pack`
/// and intrinsics are compiled for that module's instructions): the segments of one pixel of
/// `n` knots (the first of `lv`, their levels, and of `len`, the [`length_code`]s of the
/// segments ending at them; both may go on with other pixels': read and masked off) that are
/// not clear and not of length code zero, from the segment ending at knot `*i`, into
/// `entry_out` (their entries' byte offsets in the level-pair table) and `len_out` (their
/// lengths over the table's reference length, [`depth_of`]: code bits times `k`, in order)
/// from `q0` on, until at least [`ROUND`] are there or the knots end; `*i` moves past them.
/// Its value is the new count. `pack(lv, len, i, m, q, entry_out, len_out, k)` stores the
/// segments ending at knots `i .. i + 16` whose bits are set in `m`.
macro_rules! gather_round {
    ($t:expr, $iv:expr, $lv:expr, $len:expr, $n:expr, $i:expr, $q0:expr, $entry_out:expr, $len_out:expr, $k:expr, $pack:ident) => {{
        let (t, lv, len, n, i, k): (&LevelEntries, &[u8], &[u16], usize, &mut usize, f32) = ($t, $lv, $len, $n, $i, $k);
        let (entry_out, len_out): (&mut [u32; LANE], &mut [f32; LANE]) = ($entry_out, $len_out);
        let mut q: usize = $q0;
        match $iv {
            None => {
                // Clear ranges that are not a few intervals: segment by segment.
                while q < ROUND && *i < n {
                    let (a, b, code) = (lv[*i - 1], lv[*i], len[*i]);
                    if !t.clear(a, b) && code != 0 {
                        entry_out[q] = (pair(a, b) as u32) << 4;
                        len_out[q] = crate::tf::levels::length_bits(code) * k;
                        q += 1;
                    }
                    *i += 1;
                }
            }
            Some(iv) => {
                while q < ROUND && *i < n {
                    // Packed whether or not any is set (no branch to mispredict).
                    let m = window16(iv, lv, *i, n);
                    if *i + 16 <= lv.len() {
                        q = $pack(lv, len, *i, m, q, entry_out, len_out, k);
                    } else {
                        // At the end of the knots, from copies padded past the pixel's last
                        // knot (their bits are off).
                        let r = n - *i;
                        let (mut wb, mut lb) = ([lv[n - 1]; 17], [0u16; 17]);
                        wb[..=r].copy_from_slice(&lv[*i - 1..n]);
                        lb[..=r].copy_from_slice(&len[*i - 1..n]);
                        q = $pack(&wb, &lb, 1, m, q, entry_out, len_out, k);
                    }
                    *i += 16;
                }
            }
        }
        q
    }};
}

/// Each vector module's `gather`, a batch's segments of a pixel ([`gather_round`] with the
/// module's `pack16`), compiled for the module's instructions.
macro_rules! gather_fn {
    ($features:literal) => {
        /// A batch's segments of a pixel (see [`gather_round`]).
        #[allow(clippy::too_many_arguments)]
        #[inline]
        #[target_feature(enable = $features)]
        unsafe fn gather(
            t: &LevelEntries,
            iv: Option<&ClearMask16>,
            lv: &[u8],
            len: &[u16],
            n: usize,
            i: &mut usize,
            q0: usize,
            entry_out: &mut [u32; LANE],
            len_out: &mut [f32; LANE],
            k: f32,
        ) -> usize {
            gather_round!(t, iv, lv, len, n, i, q0, entry_out, len_out, k, pack16)
        }
    };
}

/// A lane with no pixel.
const IDLE: usize = usize::MAX;

/// One batch of the lanes' walk (one text for both vector modules, expanded in each, where
/// `gather` is theirs): each of the `$w` lanes gathers at least [`ROUND`] segments into its
/// part of the scratch, going on with its pixel (`cur[j]`, from knot `next[j]`) and then
/// taking the next pixels of `px` (from `*k`), until it has them or the pixels end. A pixel
/// whose knots end in the batch gets an event where its segments end in the lane (bit `j`
/// of `ev_at[q]`, its index at `ev_px[j * EVENTS + q]`): there, its lane's composite is its
/// result, and the lane starts anew. A new pixel without a segment gets its result, clear,
/// at once. Each lane's number of segments.
macro_rules! fill_batch {
    ($t:expr, $iv:expr, $px:expr, $out:expr, $w:literal, $cur:ident, $next:ident, $k:ident, $scratch:expr, $gather:ident) => {{
        let (t, px, out, scratch): (&LevelEntries, &[LevelPixel<'_>], &mut [Rgba], &mut LaneScratch) = ($t, $px, $out, $scratch);
        let mut count = [0i32; $w];
        for j in 0..$w {
            let lane = j * LANE..(j + 1) * LANE;
            let entry_out: &mut [u32; LANE] = (&mut scratch.entry[lane.clone()]).try_into().expect("a lane");
            let len_out: &mut [f32; LANE] = (&mut scratch.len[lane]).try_into().expect("a lane");
            let mut q = 0;
            loop {
                let fresh = $cur[j] == IDLE;
                if fresh {
                    if $k == px.len() {
                        break;
                    }
                    $k += 1;
                    if px[$k - 1].n < 2 {
                        out[$k - 1] = [0.0; 4];
                        continue;
                    }
                    $cur[j] = $k - 1;
                    $next[j] = 1;
                }
                let p = &px[$cur[j]];
                let q0 = q;
                q = $gather(
                    t,
                    $iv.as_ref(),
                    p.levels,
                    p.lengths,
                    p.n,
                    &mut $next[j],
                    q,
                    entry_out,
                    len_out,
                    t.code_to_depth,
                );
                if $next[j] >= p.n {
                    if fresh && q == q0 {
                        out[$cur[j]] = [0.0; 4];
                    } else {
                        scratch.ev_at[q] |= 1 << j;
                        scratch.ev_px[j * EVENTS + q] = $cur[j] as u32;
                    }
                    $cur[j] = IDLE;
                }
                if q >= ROUND {
                    break;
                }
            }
            count[j] = q as i32;
        }
        count
    }};
}

/// Events per lane and batch: one per segment position and one past the last.
const EVENTS: usize = LANE + 1;

/// The pixels whose events are at step `s` (lanes `m`) get their lanes' composites `c`
/// (premultiplied colour, then transmittance; lane `j` at `[_][j]`).
#[inline(always)]
fn emit<const W: usize>(c: &[[f32; W]; 4], mut m: u32, s: usize, ev_px: &[u32], out: &mut [Rgba]) {
    while m != 0 {
        let j = m.trailing_zeros() as usize;
        m &= m - 1;
        out[ev_px[j * EVENTS + s] as usize] = [c[0][j], c[1][j], c[2][j], 1.0 - c[3][j]];
    }
}

/// After a batch: the lanes whose pixel goes on but is opaque (transmittance `front`), which
/// end it now (its result is its composite); their bits.
#[inline(always)]
fn opaque_lanes<const W: usize>(cur: &mut [usize; W], front: &[f32; W], ev_px: &mut [u32]) -> u32 {
    let mut m = 0;
    for j in 0..W {
        if cur[j] != IDLE && front[j] < OPAQUE_T as f32 {
            m |= 1 << j;
            ev_px[j * EVENTS] = cur[j] as u32;
            cur[j] = IDLE;
        }
    }
    m
}

/// Eight pixels at a time, one per AVX2 lane.
#[cfg(target_arch = "x86_64")]
mod simd {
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
}

/// Sixteen pixels at a time, one per AVX-512 lane: [`simd::render8`]'s walk, sixteen wide.
#[cfg(target_arch = "x86_64")]
mod simd512 {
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
    use crate::spline::testing::{random_ray, Rng};
    use crate::tf::testing::random_table;
    use crate::tf::TieRule;

    /// A ray of `n` knots on 256 levels, some knots at one depth (segments of length zero).
    fn level_ray(rng: &mut Rng, n: usize) -> (Vec<Knot>, Vec<u8>) {
        let mut k = random_ray(rng, n);
        for (i, x) in k.iter_mut().enumerate() {
            x.s = (x.s * 255.0).round() / 255.0;
            if i % 13 == 4 {
                x.t = (x.t * 2.0).floor() / 2.0;
            }
        }
        k.windows(2).for_each(|w| assert!(w[0].t <= w[1].t));
        let lv = k.iter().map(|x| level_of(x.s, 256) as u8).collect();
        (k, lv)
    }

    /// A TF clear on every other of 24 stretches.
    fn comb_table(rng: &mut Rng) -> crate::tf::TfTable {
        let pts = (0..48)
            .map(|i| crate::tf::TfPoint {
                s: i as f32 / 47.0,
                rgba: [
                    rng.unit() as f32,
                    rng.unit() as f32,
                    rng.unit() as f32,
                    if (i / 2) % 2 == 0 { 0.0 } else { rng.unit() as f32 },
                ],
            })
            .collect();
        crate::tf::TransferFunction::new(pts, 1.0).unwrap().table(256).unwrap()
    }

    #[test]
    fn pixels_in_lanes_are_each_pixel_alone_bit_for_bit() {
        // Eight lanes with AVX2, sixteen with AVX-512: each width this CPU has (none where
        // it has neither: pixels one by one are the only way there).
        for simd in Simd::available().into_iter().filter(|&s| s != Simd::Scalar) {
            lanes_match_one_by_one(simd);
        }
    }

    fn lanes_match_one_by_one(simd: Simd) {
        let mut rng = Rng(0x8_1a2e5);
        let (mut intervals, mut opaque, mut long) = (0, 0, 0);
        let mut scratch = LaneScratch::default();
        let width = if simd == Simd::Avx512 { 16 } else { 8 };
        for case in 0..60 {
            // Every third TF a comb of clear and opaque stretches: more clear ranges than a
            // few intervals.
            let table = if case % 3 == 0 {
                comb_table(&mut rng)
            } else {
                random_table(&mut rng, 256)
            };
            let rm = RangeMaxTable::sparse(table, TieRule::Smaller);
            // Thin and dense media: some rays turn opaque, some never do.
            let pre = PreIntegrated2d::on_levels(&rm, 256, 0.05 + rng.unit() * 40.0);
            intervals += pre.level_table().unwrap().intervals.is_some() as usize;
            for batch in 0..6 {
                // Fewer pixels than lanes, and several per lane (a lane takes the next pixel
                // where its last one ends).
                let lanes = 1 + (rng.next_u64() % (5 * width) as u64) as usize;
                // Short rays, rays of a few batches, and pixels of no segment.
                let rays: Vec<(Vec<Knot>, Vec<u8>)> = (0..lanes)
                    .map(|_| {
                        let n = match rng.next_u64() % 6 {
                            0 => (rng.next_u64() % 3) as usize,
                            1 => 150 + (rng.next_u64() % 300) as usize,
                            _ => 2 + (rng.next_u64() % 60) as usize,
                        };
                        level_ray(&mut rng, n)
                    })
                    .collect();
                // The rays one after the other, as a view holds its pixels' knots (with their
                // levels and lengths as a view keeps them): each reads on into the next rays'
                // (up to 17 knots), as the render's pixels do.
                let all: Vec<Knot> = rays.iter().flat_map(|(k, _)| k.iter().copied()).collect();
                let counts: Vec<u32> = rays.iter().map(|(k, _)| k.len() as u32).collect();
                let offsets: Vec<u64> = counts
                    .iter()
                    .scan(0u64, |o, &c| Some(std::mem::replace(o, *o + c as u64)))
                    .collect();
                let kl = crate::tf::levels::KnotLevels::new(&all, &counts, &offsets, 256).unwrap();
                let px: Vec<LevelPixel> = counts
                    .iter()
                    .zip(&offsets)
                    .map(|(&c, &o)| {
                        let (a, end) = (o as usize, all.len().min((o + c as u64) as usize + 17));
                        LevelPixel {
                            levels: &kl.knots[a..end],
                            lengths: &kl.lengths[a..end],
                            n: c as usize,
                        }
                    })
                    .collect();
                let p = Pre::new(&pre, true, simd);
                assert_eq!(p.lanes(), width);
                let mut got = vec![[f32::NAN; 4]; lanes];
                p.render_lanes(&px, &mut scratch, &mut got);
                for (j, (k, lv)) in rays.iter().enumerate() {
                    let mut alone = Pre::new(&pre, true, Simd::Scalar);
                    alone.run_levels(k, lv);
                    let want = alone.finish();
                    opaque += (want[3] > 1.0 - 1e-5) as usize;
                    long += (k.len() > 2 * ROUND) as usize;
                    assert_eq!(
                        got[j].map(f32::to_bits),
                        want.map(f32::to_bits),
                        "{simd:?}: case {case}, batch {batch}, lane {j} of {lanes}"
                    );
                }
            }
        }
        assert!(
            (5..60).contains(&intervals),
            "{intervals} TFs of clear intervals: both gathers must run"
        );
        assert!(opaque >= 20 && long >= 20, "{opaque} opaque rays, {long} long ones");
    }

    #[test]
    fn walks_and_segment_by_segment_agree_bit_for_bit() {
        let mut rng = Rng(0xabc_def1);
        let mut walked_intervals = 0;
        for case in 0..40 {
            let rm = RangeMaxTable::sparse(random_table(&mut rng, 256), TieRule::Smaller);
            let pre = PreIntegrated2d::on_levels(&rm, 256, 0.3 + rng.unit());
            let t = pre.level_table().unwrap();
            walked_intervals += t.intervals.is_some() as usize;
            for r in 0..10 {
                let n = 20 + (rng.next_u64() % 200) as usize;
                let (k, lv) = level_ray(&mut rng, n);
                let mut by_segment = Pre::new(&pre, true, Simd::Scalar);
                for w in k.windows(2) {
                    if !by_segment.segment(w[0], w[1]) {
                        break;
                    }
                }
                let want = by_segment.finish().map(f32::to_bits);
                let mut p = Pre::new(&pre, true, Simd::Scalar);
                p.run_levels(&k, &lv);
                assert_eq!(p.finish().map(f32::to_bits), want, "case {case}, ray {r}");
                let mut p = Pre::new(&pre, true, Simd::Scalar);
                p.run(&k);
                assert_eq!(p.finish().map(f32::to_bits), want, "case {case}, ray {r}, run");
                // The composite is the single-precision recurrence, segment by segment.
                let (mut tr, mut c) = (1.0f32, [0.0f32; 3]);
                for (w, l) in k.windows(2).zip(lv.windows(2)) {
                    let code = length_code(w[1].t - w[0].t);
                    if !t.clear(l[0], l[1]) && code != 0 {
                        composite_step(&mut tr, &mut c, t.entry(l[0], l[1]), depth_of(&t, code));
                        if tr < OPAQUE_T as f32 {
                            break;
                        }
                    }
                }
                assert_eq!(
                    [c[0], c[1], c[2], 1.0 - tr].map(f32::to_bits),
                    want,
                    "case {case}, ray {r}: recurrence"
                );
            }
        }
        assert!(walked_intervals >= 5, "too few TFs whose clear ranges take the vector walk");
    }
}
