//! Emission–absorption (seed §8.3.1.3) along the spline, front to back, with three ways to
//! integrate a segment:
//! * [`Pre`]: the 2D pre-integrated table at a reference length, scaled to the segment's
//!   length (what the browser does);
//! * [`Exact`]: self-attenuating substeps ([`integrate_segment`], the accuracy reference);
//! * [`Riemann`]: midpoint samples at a fixed step, for comparison.
//!
//! The walk stops once the transmittance is below 1e-5.

use super::{Accumulator, AccumulatorUser, FastPaths, Integrator, KnotRange, LaneScratch, LevelPixel, RangeFn, Renderer, Rgba};
use crate::lanes::Simd;
use crate::spline::Knot;
use crate::tf::levels::{exp_neg, length_bits, length_code, level_of, pair, window16, ClearMask16, ClearRanges, PAIRS};
use crate::tf::preint::{integrate_segment, LevelEntries, PreIntegrated2d};
use crate::tf::{RangeMaxTable, TfTable};

/// A ray ends once its transmittance falls below this: what lies behind adds at most 2^-12 of
/// full intensity to any channel (0.06/255), unseen in an 8-bit image, and a CT ray through
/// bone skips its last few dozen knots (about a sixth of emission–absorption's time on
/// lidc_chest_ct at 1024², `render_profile`). The shader stops at the same transmittance.
const OPAQUE_T: f64 = 1.0 / 4096.0;

/// A segment longer than `SPLIT_X` reference lengths whose optical depth is above `SPLIT_TAU`
/// is composited as [`pieces`] equal parts, their inner ends at the levels between the two
/// ends' ([`piece_level`]). The table
/// holds each level pair integrated at the reference length `L`; scaled to a segment many
/// times longer and nearly opaque, its colour is the segment's average where the front part
/// should outweigh the back (on smooth data, where the simplifier leaves long segments, this
/// made the pre-integration up to twice `Exact`'s error; bench `preint_fidelity`). The
/// browser's shader splits by the same rule.
pub(crate) const SPLIT_X: f32 = 4.0;
pub(crate) const SPLIT_TAU: f32 = 0.1;
/// At most this many pieces (those of a segment over `SPLIT_X · SPLIT_MAX` reference lengths
/// are longer): the bound keeps a batch of the lanes' walk within its scratch ([`LANE`]).
pub(crate) const SPLIT_MAX: u32 = 4;

/// The pieces a segment of length `x` (over the reference length) and optical depth `tau`
/// per reference length is composited as: 1, or `⌈x / SPLIT_X⌉` (at most [`SPLIT_MAX`]).
#[inline(always)]
pub(crate) fn pieces(x: f32, tau: f32) -> u32 {
    if x > SPLIT_X && tau * x > SPLIT_TAU {
        ((x * (1.0 / SPLIT_X)).ceil() as u32).min(SPLIT_MAX)
    } else {
        1
    }
}

/// The level at the end of piece `r` of `k` from level `i` to level `j`: `i` plus
/// `(j − i)·r/k` rounded half away from zero, in integers (the shader's too).
#[inline(always)]
pub(crate) fn piece_level(i: u8, j: u8, r: u32, k: u32) -> u8 {
    piece_step(i as i32, j as i32, r, k) as u8
}

/// [`piece_level`] on a grid of any size.
#[inline(always)]
fn piece_step(i: i32, j: i32, r: u32, k: u32) -> i32 {
    let (num, k) = ((j - i) * r as i32, k as i32);
    i + (2 * num + num.signum() * k) / (2 * k)
}

/// The two levels of a level pair ([`pair`]'s inverse).
#[inline(always)]
pub(super) fn levels_of(p: usize) -> (u8, u8) {
    let i = (p & 0xff) as u8;
    (i, i.wrapping_add((p >> 8) as u8))
}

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

impl FastPaths for Exact<'_> {}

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
/// levels: the lanes of [`avx2::render8`] and [`avx512::render16`] ([`lanes::render`]) do these operations in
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
            return t.clear(i, j) || self.push(&t, i, j, l);
        }
        if l <= 0.0 {
            return true;
        }
        let seg = |sa: f32, sb: f32, l: f64| {
            if self.at_levels {
                self.pre.segment_at_levels(sa, sb, l)
            } else {
                self.pre.segment(sa, sb, l)
            }
        };
        let v = seg(a.s, b.s, l as f64);
        let x = (l as f64 / self.pre.l_ref) as f32;
        let k = if x > SPLIT_X {
            pieces(x, (-(-v[3]).ln_1p() / x as f64) as f32)
        } else {
            1
        };
        if k == 1 {
            return self.acc.add([v[0], v[1], v[2]], 1.0 - v[3]);
        }
        // In pieces (see `SPLIT_X`), their inner ends at the table's grid levels as on the
        // level-pair table ([`piece_level`]), so that scalars on the levels give the same
        // pieces there and here.
        let (m, lk) = (self.pre.m, l as f64 / k as f64);
        let (li, lj) = (level_of(a.s, m) as i32, level_of(b.s, m) as i32);
        let mut sa = a.s;
        for r in 1..=k {
            let sb = if r == k {
                b.s
            } else {
                piece_step(li, lj, r, k) as f32 / (m - 1) as f32
            };
            let v = seg(sa, sb, lk);
            if !self.acc.add([v[0], v[1], v[2]], 1.0 - v[3]) {
                return false;
            }
            sa = sb;
        }
        true
    }
    /// On the levels, see [`Pre::walk`].
    fn run(&mut self, k: &[Knot]) -> bool {
        let Some(t) = self.levels() else {
            return k.windows(2).all(|w| self.segment(w[0], w[1]));
        };
        self.walk(&t, k, |i| t.level(k[i].s))
    }
    fn finish(&mut self) -> Rgba {
        if self.levels().is_some() {
            return [self.c[0], self.c[1], self.c[2], 1.0 - self.t];
        }
        self.acc.rgba()
    }
}

impl FastPaths for Pre<'_> {
    fn run_levels(&mut self, k: &[Knot], levels: &[u8]) -> bool {
        let Some(t) = self.levels().filter(|_| levels.len() == k.len()) else {
            return self.run(k);
        };
        self.walk_bytes(&t, k, levels)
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
                avx512::render16(&t, px, scratch, out)
            } else {
                avx2::render8(&t, px, scratch, out)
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
    /// Composite a segment that is not clear (from level `i` to level `j`, length `l`, as its
    /// [`length_code`] gives it; one of code zero changes nothing), in [`pieces`] where it is
    /// long and not thin; `false` once the composite is opaque.
    #[inline(always)]
    fn push(&mut self, t: &LevelEntries, i: u8, j: u8, l: f32) -> bool {
        let code = length_code(l);
        if code != 0 {
            let (x, e) = (depth_of(t, code), t.entries()[pair(i, j) & (PAIRS - 1)]);
            let k = pieces(x, e[3]);
            if k == 1 {
                composite_step(&mut self.t, &mut self.c, e, x);
            } else {
                let (xk, mut a) = (x / k as f32, i);
                for r in 1..=k {
                    let b = piece_level(i, j, r, k);
                    composite_step(&mut self.t, &mut self.c, t.entries()[pair(a, b) & (PAIRS - 1)], xk);
                    a = b;
                }
            }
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
            if !t.clear(li, lj) && !self.push(t, li, lj, k[i].t - k[i - 1].t) {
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
                if !self.push(t, lv[s - 1], lv[s], k[s].t - k[s - 1].t) {
                    return false;
                }
            }
            i += 16;
        }
        true
    }
}

/// Segments gathered per lane before they are composited: at least this many (or all that
/// are left), in one batch of [`lanes::render`].
const ROUND: usize = 128;
/// Room per lane in a [`LaneScratch`]: a batch's segments, the last window's (each in up to
/// [`SPLIT_MAX`] pieces) and the sixteen a vector store writes.
const LANE: usize = ROUND + 16 * (SPLIT_MAX as usize - 1) + 32;

/// A lane with no pixel.
const IDLE: usize = usize::MAX;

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

/// The lanes' walk, once for every width ([`lanes::Lanes`]), and the widths: eight pixels
/// at a time on AVX2, sixteen on AVX-512.
#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
mod lanes;

/// `emission_absorption` with the renderer's integrator: nothing is built on a TF edit but
/// the range-max table; the pre-integrated table is made per render (its reference length
/// is the view's median segment length unless one is set).
pub(super) fn run<U: AccumulatorUser>(r: &Renderer, diameter: f64, median: impl FnOnce() -> f64, user: U) -> U::Out {
    let (s, rm) = (&r.settings, &r.rm);
    match s.integrator {
        Integrator::Exact => user.run(false, || Exact::new(rm)),
        Integrator::Riemann => {
            let h = s.riemann_step * diameter;
            user.run(false, || Riemann::new(rm.table(), h))
        }
        Integrator::PreIntegrated => {
            let l = s.preint_length.unwrap_or_else(median);
            let pre = match s.table_levels() {
                Some(m) => PreIntegrated2d::on_levels(rm, m, l),
                None => PreIntegrated2d::new(rm, s.preint_px, l),
            };
            let simd = Simd::detect();
            user.run(false, || Pre::new(&pre, s.table_levels().is_some(), simd))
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

impl FastPaths for Riemann<'_> {}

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
mod tests;
