//! Projections from PRIs on the CPU: the reference the browser shaders are held to
//! (seed ch. 7–8). One file per mode; every mode is an [`Accumulator`] fed by the one
//! per-pixel loop in this file ([`Renderer::render`]).
//!
//! Output images are row-major RGBA `f32`, premultiplied by alpha; pixels whose ray misses
//! the volume are `(0, 0, 0, 0)`. "Intensity" is the TF's opacity level `a` (as MIP shows it,
//! grey); colour modes use the TF's RGB.
//!
//! | mode | reads | result |
//! |---|---|---|
//! | `mip` | MM | max `a` over `[f_min, f_max]` (eq. 9) |
//! | `mop` | MM | TF colour where that max is reached, tie rule, × the max |
//! | `minip` | MM | min `a` over `[f_min, f_max]` |
//! | `dsmip_simple` | LS (RLS if `d` decreases) | `d(t*) · I`, `I` the spline's max intensity, `t*` its location with the largest weight (eq. 11) |
//! | `dsmip` | LS (RLS if `d` decreases) | `max_t d(t)·T(f(t))` (eq. 12) |
//! | `lmip` | MM + LS (RLS at prominence 0) | first local max of `a` at or above a threshold, front to back (ended by a fall of the prominence below the running peak); the global max otherwise |
//! | `emission` | LS | `Σ ∫ rgb·a·density` (eq. 14) |
//! | `absorption` | LS | black absorber, opacity `1 − exp(−Σ ∫ a·density)` (eq. 15) |
//! | `emission_absorption` | LS | front-to-back emission–absorption; pre-integrated 2D table, exact segments, or a Riemann sum |
//! | `average` | LS | `∫ a dt / (t_out − t_in)` |

mod absorption;
mod average;
pub mod depth;
mod dsmip;
mod dsmip_simple;
mod emission;
mod emission_absorption;
mod lmip;
mod minip;
mod mip;
mod mop;

pub use depth::{DepthFunction, DepthSpline};
pub use emission_absorption::composite_spline;

use crate::pri::{knot_offsets, LsPri, MmPri, RlsPri};
use crate::spline::Knot;
use crate::tf::levels::{ClearMask16, LevelMax, LevelsReaching};
use crate::tf::preint::{IntegralTable, PreIntegrated2d};
use crate::tf::{RangeMaxTable, SplineRangeMax, TableKind, TieRule, TransferFunction};
use crate::{Error, Result};
use rayon::prelude::*;

pub type Rgba = [f32; 4];

/// Projection modes, with the same strings in Rust, Python, JSON and TypeScript.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    Mip,
    Mop,
    Minip,
    DsmipSimple,
    Dsmip,
    Lmip,
    Emission,
    Absorption,
    EmissionAbsorption,
    Average,
}

/// What a mode reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    Mm,
    Ls,
}

impl Mode {
    pub const ALL: [Mode; 10] = [
        Mode::Mip,
        Mode::Mop,
        Mode::Minip,
        Mode::DsmipSimple,
        Mode::Dsmip,
        Mode::Lmip,
        Mode::Emission,
        Mode::Absorption,
        Mode::EmissionAbsorption,
        Mode::Average,
    ];
    pub fn name(self) -> &'static str {
        match self {
            Mode::Mip => "mip",
            Mode::Mop => "mop",
            Mode::Minip => "minip",
            Mode::DsmipSimple => "dsmip_simple",
            Mode::Dsmip => "dsmip",
            Mode::Lmip => "lmip",
            Mode::Emission => "emission",
            Mode::Absorption => "absorption",
            Mode::EmissionAbsorption => "emission_absorption",
            Mode::Average => "average",
        }
    }
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL.iter().copied().find(|m| m.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|m| m.name()).collect();
            Error::InvalidParameter(format!("unknown mode '{s}' (expected one of {})", names.join(", ")))
        })
    }
    pub fn source(self) -> Source {
        match self {
            Mode::Mip | Mode::Mop | Mode::Minip => Source::Mm,
            _ => Source::Ls,
        }
    }
    /// Whether the mode reads the MM-PRI only.
    pub fn uses_mm(self) -> bool {
        self.source() == Source::Mm
    }
}

/// How `emission_absorption` integrates a segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// 2D pre-integrated table at a reference length, scaled to each segment's length.
    PreIntegrated,
    /// Self-attenuating substeps per segment (the accuracy reference).
    Exact,
    /// Midpoint samples at a fixed step, composited.
    Riemann,
}

impl Integrator {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "preintegrated" => Ok(Integrator::PreIntegrated),
            "exact" => Ok(Integrator::Exact),
            "riemann" => Ok(Integrator::Riemann),
            _ => Err(Error::InvalidParameter(format!(
                "unknown integrator '{s}' (expected preintegrated, exact or riemann)"
            ))),
        }
    }
}

/// Which TF form `dsmip` searches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TfForm {
    /// The uniform table (`T_const`): subsegments sampled at the table entries (getmax).
    Table,
    /// The knot list (`T_lin`): the analytic maximum of the quadratic product per piece.
    Knots,
}

impl TfForm {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "table" => Ok(TfForm::Table),
            "knots" => Ok(TfForm::Knots),
            _ => Err(Error::InvalidParameter(format!("unknown TF form '{s}' (expected table or knots)"))),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub mode: Mode,
    pub tie: TieRule,
    /// TF table entries (256 … 65,536).
    pub table_px: usize,
    pub depth: DepthFunction,
    /// `lmip` threshold on the intensity.
    pub lmip_threshold: f32,
    /// `lmip`: how far the intensity must fall below its running peak to end the search
    /// (0: the first step that does not rise ends it, the seed's literal rule).
    pub lmip_prominence: f32,
    pub integrator: Integrator,
    pub dsmip_tf: TfForm,
    /// Side of the pre-integrated 2D table.
    pub preint_px: usize,
    /// Its reference length in world units; `None`: the view's median segment length.
    pub preint_length: Option<f64>,
    /// Riemann step in normalised depth.
    pub riemann_step: f64,
    /// Use the RLS-PRI where it gives the same image (and it is given).
    pub use_rls: bool,
    /// Every scalar in the PRIs is a multiple of `1 / (levels − 1)` (8-bit stores: 256).
    /// With at most [`MAX_LEVELS`] levels, MM modes answer from an exact level-pair result
    /// table and emission–absorption reads its pre-integrated table at exactly those levels.
    pub levels: Option<usize>,
}

/// Default `lmip` prominence: 0.02 of the intensity range (5/255), above the intensity error
/// of an ε = 0.005 spline under a steep TF and below any feature a user would call a peak.
pub const DEFAULT_LMIP_PROMINENCE: f32 = 0.02;

/// Most scalar levels for the level-table fast paths.
pub use crate::tf::levels::{knot_levels, snap_to_levels, KnotLevels, LevelView, MAX_LEVELS};

impl Settings {
    pub fn new(mode: Mode) -> Self {
        Settings {
            mode,
            tie: TieRule::Smaller,
            table_px: 4096,
            depth: DepthFunction::default(),
            lmip_threshold: 0.5,
            lmip_prominence: DEFAULT_LMIP_PROMINENCE,
            integrator: Integrator::PreIntegrated,
            dsmip_tf: TfForm::Knots,
            preint_px: 256,
            preint_length: None,
            riemann_step: 1.0 / 1024.0,
            use_rls: true,
            levels: None,
        }
    }
    pub fn check(&self) -> Result<()> {
        self.depth.check()?;
        let bad = |m: String| Err(Error::InvalidParameter(m));
        if !(256..=65536).contains(&self.table_px) {
            return bad(format!("TF table size {} must be 256..65536", self.table_px));
        }
        if !(self.lmip_threshold.is_finite() && (0.0..=1.0).contains(&self.lmip_threshold)) {
            return bad(format!("lmip threshold {} must be in [0, 1]", self.lmip_threshold));
        }
        if !(self.lmip_prominence.is_finite() && (0.0..=1.0).contains(&self.lmip_prominence)) {
            return bad(format!("lmip prominence {} must be in [0, 1]", self.lmip_prominence));
        }
        if !(2..=4096).contains(&self.preint_px) {
            return bad(format!("pre-integration table side {} must be 2..4096", self.preint_px));
        }
        if let Some(l) = self.preint_length {
            if !(l.is_finite() && l > 0.0) {
                return bad(format!("pre-integration length {l} must be > 0"));
            }
        }
        if let Some(l) = self.levels {
            if l < 2 {
                return bad(format!("scalar levels {l} must be ≥ 2"));
            }
        }
        if !(self.riemann_step.is_finite() && self.riemann_step > 0.0 && self.riemann_step <= 1.0) {
            return bad(format!("Riemann step {} must be in (0, 1]", self.riemann_step));
        }
        Ok(())
    }
}

/// One view sample's PRIs as a renderer reads them.
#[derive(Debug, Clone, Copy)]
pub struct PriView<'a> {
    pub mm: &'a MmPri,
    pub ls: Option<&'a LsPri>,
    pub rls: Option<&'a RlsPri>,
    /// Bounding-sphere diameter (world units): depth `u = t / diameter`.
    pub diameter: f64,
    /// Precomputed knot offsets ([`knot_offsets`]) of the LS- and RLS-PRI, if kept.
    pub ls_offsets: Option<&'a [u64]>,
    pub rls_offsets: Option<&'a [u64]>,
    /// The view's [`median_segment_length`], if kept (it does not change with the TF).
    pub segment_length: Option<f64>,
    /// The MM-PRI's [`level_pairs`] and their number of levels, if kept: MM modes with a
    /// level table at that many levels then read it once per pixel with no arithmetic.
    pub level_pairs: Option<(usize, &'a [u32])>,
    /// The LS- and RLS-PRI knots' [`KnotLevels`], if kept: spline modes with tables at that
    /// many levels then read a byte per knot, not its scalar, and a pixel's level range at once.
    pub ls_levels: Option<LevelView<'a>>,
    pub rls_levels: Option<LevelView<'a>>,
}

/// The scalar level of `v` among `l` levels, as the level tables index it.
#[inline]
fn level_index(v: f32, l: usize) -> usize {
    ((v * (l - 1) as f32 + 0.5) as usize).min(l - 1)
}

/// One channel of a premultiplied float image in 8 bits: `round(clamp(v, 0, 1) · 255)`.
#[inline]
pub fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

/// [`to_u8`] on the four channels (on x86-64, as one SSE2 vector: the same operations, and
/// a NaN gives 0 alike).
#[inline]
fn rgba8(c: Rgba) -> [u8; 4] {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64.
    unsafe {
        use std::arch::x86_64::*;
        // `max` gives its second operand where the first is NaN: 0, as `clamp` then `as u8`.
        let v = _mm_min_ps(_mm_max_ps(_mm_loadu_ps(c.as_ptr()), _mm_setzero_ps()), _mm_set1_ps(1.0));
        let i = _mm_cvttps_epi32(_mm_add_ps(_mm_mul_ps(v, _mm_set1_ps(255.0)), _mm_set1_ps(0.5)));
        let b = _mm_packus_epi16(_mm_packs_epi32(i, i), _mm_setzero_si128());
        (_mm_cvtsi128_si32(b) as u32).to_le_bytes()
    }
    #[cfg(not(target_arch = "x86_64"))]
    c.map(to_u8)
}

/// Level pairs `i ≤ j` of `l` levels: the upper triangle.
#[inline]
fn pair_count(l: usize) -> usize {
    l * (l + 1) / 2
}

/// Where the level pair `i ≤ j` of `l` levels sits: row by row through the upper triangle.
#[inline]
fn pair_index(i: usize, j: usize, l: usize) -> usize {
    i * l - i * i.saturating_sub(1) / 2 + (j - i)
}

/// A pixel that misses the volume in [`level_pairs`].
pub const NO_PAIR: u32 = u32::MAX;

/// Per pixel of `mm`, the index of its (min, max) pair of scalar levels among `levels`
/// (≤ [`MAX_LEVELS`]) in the MM modes' level tables (the upper triangle, row by row), or
/// [`NO_PAIR`]. It does not depend on the TF, so a viewer
/// computes it once per view sample.
pub fn level_pairs(mm: &MmPri, levels: usize) -> Result<Vec<u32>> {
    if !(2..=MAX_LEVELS).contains(&levels) {
        return Err(Error::InvalidParameter(format!(
            "level pairs need 2..{MAX_LEVELS} levels, not {levels}"
        )));
    }
    Ok(mm
        .values
        .par_iter()
        .map(|&m| {
            if MmPri::is_empty_pixel(m) {
                NO_PAIR
            } else {
                let (i, j) = (level_index(m[0], levels), level_index(m[1], levels));
                pair_index(i.min(j), i.max(j), levels) as u32
            }
        })
        .collect())
}

impl<'a> PriView<'a> {
    pub fn new(mm: &'a MmPri, ls: Option<&'a LsPri>, rls: Option<&'a RlsPri>, diameter: f64) -> Self {
        PriView {
            mm,
            ls,
            rls,
            diameter,
            ls_offsets: None,
            rls_offsets: None,
            segment_length: None,
            level_pairs: None,
            ls_levels: None,
            rls_levels: None,
        }
    }
}

/// One pixel as [`Accumulator::render_lanes`] reads it: its `n` knots' byte levels and the
/// lengths of the segments ending at them ([`KnotLevels::lengths`]), the first `n` of
/// `levels` and `lengths`, which may go on with other pixels' (a walk may read past its
/// pixel's knots there, and ignore what it reads).
#[derive(Clone, Copy)]
pub(crate) struct LevelPixel<'a> {
    pub levels: &'a [u8],
    pub lengths: &'a [u16],
    pub n: usize,
}

/// The most pixels [`Accumulator::render_lanes`] renders together.
pub(crate) const MAX_LANES: usize = 16;

/// A thread's buffers for [`Accumulator::render_lanes`], kept from one call to the next:
/// per lane, a batch of its segments' table entries (byte offsets) and scaled lengths, and
/// where its pixels end in the batch (per position, a bit per lane, and the pixels). Only the
/// accumulator that renders with them writes them.
#[derive(Default)]
pub(crate) struct LaneScratch {
    /// Byte offsets of entries in the level-pair table, every one below `PAIRS · 16` (zero,
    /// or a level pair's times 16: the lanes read the table at them without a check).
    pub entry: Vec<u32>,
    pub len: Vec<f32>,
    pub ev_at: Vec<u32>,
    pub ev_px: Vec<u32>,
}

impl LaneScratch {
    /// Room for `n` segments' entries and lengths and `events` events (all cleared when
    /// the room changes).
    #[inline]
    pub fn fit(&mut self, n: usize, events: usize) {
        if self.entry.len() != n || self.ev_px.len() != events {
            self.entry = vec![0; n];
            self.len = vec![0.0; n];
            self.ev_at = vec![0; events];
            self.ev_px = vec![0; events];
        }
    }
}

/// Per-pixel hooks of the shared loop (vispy's before_loop / in_loop / after_loop).
pub(crate) trait Accumulator {
    /// Before the first segment, with the pixel's `(min, max)` from the MM-PRI.
    /// Before the first segment, with the pixel's `(min, max)` from the MM-PRI and all its
    /// knots (the RLS-PRI's, when it is read: they keep the spline's scalar range).
    fn begin(&mut self, _mm: [f32; 2], _knots: &[Knot]) {}
    /// [`Self::begin`] with the knots' smallest and largest level among `m` (as a view keeps
    /// them, [`KnotLevels`]): the same state, without a pass over the knots where it needs
    /// their range.
    #[inline]
    fn begin_levels(&mut self, mm: [f32; 2], knots: &[Knot], _range: [u8; 2], _m: usize) {
        self.begin(mm, knots)
    }
    /// The pixel's result when the scalar range of its knots alone decides it (the TF is
    /// clear, or below the lmip threshold, on that range): the segments are not walked. `mm`
    /// is the MM-PRI's pair; the knots' own range decides (a simplifier with free knots can
    /// place one up to ε outside the MM range), see [`below`]. Only where that gives the same
    /// result (to float rounding: a test holds every accumulator to it).
    fn blank(&self, _mm: [f32; 2], _knots: KnotRange) -> Option<Rgba> {
        None
    }
    /// One segment, front to back; `false` stops the traversal.
    fn segment(&mut self, a: Knot, b: Knot) -> bool;
    /// Every segment of one run of knots, front to back; `false` stops the traversal. An
    /// accumulator may batch its table reads here (the same result as segment by segment).
    #[inline]
    fn run(&mut self, knots: &[Knot]) -> bool {
        knots.windows(2).all(|w| self.segment(w[0], w[1]))
    }
    /// [`Self::run`] with each knot's scalar level (on the levels the renderer's tables were
    /// made for) given as a byte: the same result.
    #[inline]
    fn run_levels(&mut self, knots: &[Knot], _levels: &[u8]) -> bool {
        self.run(knots)
    }
    /// [`Self::run_levels`] where every knot's scalar is exactly its level's
    /// ([`crate::tf::levels::level_scalar`]): an accumulator that needs only the scalars may
    /// read them from the bytes, not the knots. The same result.
    #[inline]
    fn run_exact_levels(&mut self, knots: &[Knot], levels: &[u8]) -> bool {
        self.run_levels(knots, levels)
    }
    /// [`Self::segment`] with the ends' scalar levels given as bytes (RLS runs on the levels
    /// of the renderer's tables): the same result.
    #[inline]
    fn segment_levels(&mut self, a: Knot, b: Knot, _la: u8, _lb: u8) -> bool {
        self.segment(a, b)
    }
    /// The clear ranges, where they decide on the levels alone which pixels
    /// [`Self::render_lanes`] must render: a pixel of under two knots is clear, and so is one
    /// that is not empty whose knots' levels lie in one of the ranges (it is [`Self::blank`],
    /// clear); the others are rendered. `None` where [`Self::blank`] decides pixel by pixel.
    fn clear_levels(&self) -> Option<ClearMask16> {
        None
    }
    /// Where [`Self::blank`] on `m` levels is the test "the pixel is not empty and its
    /// knots' level range is one the TF leaves clear": clear ranges (as
    /// [`LevelMax::clear_cells`] gives them: a pixel whose range lies in one is blank, one
    /// whose range does not is asked [`Self::blank`]) and the blank result, so that the loop
    /// makes sixteen pixels' tests at once. `None` where it is another test.
    fn blank_levels(&self, _m: usize) -> Option<(ClearMask16, Rgba)> {
        None
    }
    /// How many pixels [`Self::render_lanes`] renders together (at most [`MAX_LANES`]); 0
    /// where it does not.
    fn lanes(&self) -> usize {
        0
    }
    /// The pixels `px` (none of them blank, as [`Self::blank`] decides), [`Self::lanes`] at
    /// a time, each with the result of [`Self::run_levels`] and [`Self::finish`] on a new
    /// accumulator for that pixel alone, bit for bit; `out[j]` for `px[j]`.
    fn render_lanes(&self, _px: &[LevelPixel<'_>], _scratch: &mut LaneScratch, _out: &mut [Rgba]) {
        unreachable!("render_lanes without lanes")
    }
    /// A gap between two RLS runs (ray parts whose scalars were all met before).
    fn gap(&mut self) -> bool {
        true
    }
    /// The RLS runs of one pixel on the levels, front to back: knot `i` with `starts[i] != 0`
    /// begins a run (a [`Self::gap`] before it), else ends the segment from knot `i − 1`
    /// ([`Self::segment_levels`]); `false` stops the traversal. `exact`: every knot's scalar
    /// is exactly its level's (as for [`Self::run_exact_levels`]). The same result.
    #[inline]
    fn runs_levels(&mut self, knots: &[Knot], starts: &[u8], levels: &[u8], _exact: bool) -> bool {
        for i in 1..knots.len() {
            let go = if starts[i] != 0 {
                self.gap()
            } else {
                self.segment_levels(knots[i - 1], knots[i], levels[i - 1], levels[i])
            };
            if !go {
                return false;
            }
        }
        true
    }
    fn finish(&mut self) -> Rgba;
}

/// Code generic over an accumulator type (Rust closures cannot be generic).
/// `rls_ok`: the accumulator gives the same result on the RLS-PRI.
pub(crate) trait AccumulatorUser {
    type Out;
    fn run<A: Accumulator, F: Fn() -> A + Sync>(self, rls_ok: bool, make: F) -> Self::Out;
}

/// The per-pixel loop over a stored view's PRIs.
struct StoredLoop<'a, P> {
    mm: &'a MmPri,
    ls: &'a LsPri,
    rls: Option<&'a RlsPri>,
    rls_off: Option<&'a [u64]>,
    ls_off: Option<&'a [u64]>,
    /// The knots' levels, per knot and per pixel, of the LS- and RLS-PRI.
    ls_levels: Option<LevelView<'a>>,
    rls_levels: Option<LevelView<'a>>,
    /// The image written (row-major).
    out: &'a mut [P],
}

/// A pixel of an output image: premultiplied RGBA in floats or in 8 bits ([`to_u8`]).
pub(crate) trait OutPixel: Send + Sync + Copy {
    const CLEAR: Self;
    fn from_rgba(c: Rgba) -> Self;
}

impl OutPixel for Rgba {
    const CLEAR: Self = [0.0; 4];
    #[inline]
    fn from_rgba(c: Rgba) -> Self {
        c
    }
}

impl OutPixel for [u8; 4] {
    const CLEAR: Self = [0; 4];
    #[inline]
    fn from_rgba(c: Rgba) -> Self {
        rgba8(c)
    }
}

impl<P: OutPixel> AccumulatorUser for StoredLoop<'_, P> {
    type Out = ();
    fn run<A: Accumulator, F: Fn() -> A + Sync>(self, rls_ok: bool, make: F) {
        match self.rls.filter(|_| rls_ok) {
            Some(r) => run(self.mm, self.ls, Some(r), self.rls_off, self.rls_levels, make, self.out),
            None => run(self.mm, self.ls, None, self.ls_off, self.ls_levels, make, self.out),
        }
    }
}

/// The per-pixel loop over knots made on the fly.
struct GeneratedLoop<G> {
    n: usize,
    knots: G,
}

impl<G: Fn(usize, &mut Vec<Knot>) + Sync> AccumulatorUser for GeneratedLoop<G> {
    type Out = Vec<Rgba>;
    fn run<A: Accumulator, F: Fn() -> A + Sync>(self, _rls_ok: bool, make: F) -> Vec<Rgba> {
        let gen = &self.knots;
        (0..self.n * self.n)
            .into_par_iter()
            .map_init(Vec::new, |buf, p| {
                buf.clear();
                gen(p, buf);
                if buf.is_empty() {
                    return [0.0; 4];
                }
                let mm = crate::pri::mm::min_max(buf);
                let mut acc = make();
                if let Some(c) = acc.blank(mm, KnotRange::Knots(buf)) {
                    return c;
                }
                acc.begin(mm, buf);
                for w in buf.windows(2) {
                    if !acc.segment(w[0], w[1]) {
                        break;
                    }
                }
                acc.finish()
            })
            .collect()
    }
}

/// Everything a TF edit rebuilds: tables for every mode.
pub struct Renderer {
    pub settings: Settings,
    tf: TransferFunction,
    rm: RangeMaxTable,
    rmin: Option<RangeMaxTable>,
    spline: Option<SplineRangeMax>,
    glow: Option<IntegralTable<3>>,
    extinction: Option<IntegralTable<1>>,
    depth: DepthSpline,
    /// MM modes with few scalar levels: the premultiplied result for every level pair.
    level_table: Option<(usize, LevelTable)>,
    /// lmip, dsmip_simple: the entries where the opacity turns ([`alpha_turns`]).
    turns: Vec<u32>,
    /// Spline modes on few levels: the largest opacity between any two of them (of the TF's
    /// knots for dsmip on them, else of its table).
    level_max: Option<LevelMax>,
    /// lmip on few levels: which level pairs reach its threshold.
    level_reach: Option<LevelsReaching>,
    /// dsmip with `T_lin` on few levels: where each level sits among the TF's knots.
    lin_levels: Option<dsmip::LinLevels>,
}

/// The result of an MM mode for every pair of scalar levels `i ≤ j`: row `i` is a running
/// range-max from level `i`, extended level by level with the range-max of `[s_{j−1}, s_j]`,
/// so ties resolve as in the direct query. Every result is then one of `2L − 1` candidates
/// (the `L` level samples and the `L − 1` gaps), so the table keeps the candidates' colours
/// and, per pair (the upper triangle, row by row, [`pair_index`]), which one wins: two bytes
/// a pair, which a TF edit writes and a render reads from cache.
struct LevelTable {
    /// Premultiplied results: level `i`'s sample at `i`, the gap `[s_{j−1}, s_j]` at `L − 1 + j`.
    cand: Vec<Rgba>,
    win: Vec<u16>,
}

fn level_table(rm: &RangeMaxTable, l: usize, f: impl Fn([f32; 4]) -> Rgba) -> LevelTable {
    let s = |i: usize| i as f32 / (l - 1) as f32;
    let start: Vec<[f32; 4]> = (0..l).map(|i| rm.table().sample(s(i))).collect();
    let gaps: Vec<[f32; 4]> = (1..l).map(|j| rm.query(s(j - 1), s(j))).collect();
    let tie = rm.tie();
    let key = |c: &[f32; 4]| if rm.is_min() { -c[3] } else { c[3] };
    let mut win = vec![0u16; pair_count(l)];
    // The rows of the upper triangle (j ≥ i), in parallel: a TF edit waits for this table.
    let mut rows = Vec::with_capacity(l);
    let mut rest = &mut win[..];
    for i in 0..l {
        let (row, tail) = rest.split_at_mut(l - i);
        rows.push(row);
        rest = tail;
    }
    rows.into_par_iter().enumerate().for_each(|(i, row)| {
        let (mut best, mut at) = (start[i], i as u16);
        row[0] = at;
        for j in i + 1..l {
            let g = gaps[j - 1];
            if crate::tf::wins(key(&g), key(&best), tie) {
                (best, at) = (g, (l - 1 + j) as u16);
            }
            row[j - i] = at;
        }
    });
    let cand = start.iter().chain(&gaps).map(|&c| f(c)).collect();
    LevelTable { cand, win }
}

impl LevelTable {
    #[inline]
    fn at(&self, i: usize, j: usize, l: usize) -> Rgba {
        self.cand[self.win[pair_index(i, j, l)] as usize]
    }
    /// Every pixel from its level pair ([`level_pairs`]): one read of two bytes and one of a
    /// small candidate table, in chunks large enough to amortise the threads.
    fn render<P: OutPixel>(&self, pairs: &[u32], out: &mut [P]) {
        let cand: Vec<P> = self.cand.iter().map(|&c| P::from_rgba(c)).collect();
        const CHUNK: usize = 16384;
        out.par_chunks_mut(CHUNK).zip(pairs.par_chunks(CHUNK)).for_each(|(o, p)| {
            for (o, &p) in o.iter_mut().zip(p) {
                *o = if p == NO_PAIR {
                    P::CLEAR
                } else {
                    cand[self.win[p as usize] as usize]
                };
            }
        });
    }
}

impl Renderer {
    /// Build the tables `settings.mode` needs from `tf`.
    pub fn new(tf: &TransferFunction, settings: Settings) -> Result<Self> {
        let table = tf.table(settings.table_px)?;
        Self::with_table(tf, table, settings)
    }
    /// The same, with `tf`'s table of `settings.table_px` entries already made.
    pub fn with_table(tf: &TransferFunction, table: crate::tf::TfTable, settings: Settings) -> Result<Self> {
        settings.check()?;
        if table.len() != settings.table_px {
            return Err(Error::InvalidParameter(format!(
                "a table of {} entries for table size {}",
                table.len(),
                settings.table_px
            )));
        }
        let m = settings.mode;
        // MM modes with a level table ask only `levels` short queries: the seed's sample table
        // (built in O(n)) answers them faster than building an O(1)-query table would.
        let few_queries = matches!(m, Mode::Mip | Mode::Mop | Mode::Minip) && settings.levels.is_some_and(|l| l <= MAX_LEVELS);
        let kind = if few_queries { TableKind::Sample } else { TableKind::Sparse };
        let rmin = match m {
            Mode::Minip => Some(RangeMaxTable::new_min_of_kind(table.clone(), settings.tie, kind)?),
            _ => None,
        };
        let spline = (m == Mode::Dsmip && settings.dsmip_tf == TfForm::Knots).then(|| SplineRangeMax::new(tf.clone(), settings.tie));
        let glow = (m == Mode::Emission).then(|| {
            IntegralTable::new(&table, |c, d| {
                [
                    c[0] as f64 * c[3] as f64 * d,
                    c[1] as f64 * c[3] as f64 * d,
                    c[2] as f64 * c[3] as f64 * d,
                ]
            })
        });
        let extinction = match m {
            Mode::Absorption => Some(IntegralTable::new(&table, |c, d| [c[3] as f64 * d])),
            Mode::Average => Some(IntegralTable::new(&table, |c, _| [c[3] as f64])),
            _ => None,
        };
        // Splines on few levels (8-bit stores): one table read per segment.
        let exact_levels = settings.levels.filter(|&l| l <= MAX_LEVELS);
        let (glow, extinction) = match exact_levels {
            Some(l) => (glow.map(|t| t.at_levels(l)), extinction.map(|t| t.at_levels(l))),
            None => (glow, extinction),
        };
        let rm = RangeMaxTable::new(table, settings.tie, kind)?;
        let grey = |c: [f32; 4]| [c[3], c[3], c[3], 1.0];
        let level_table = match (settings.levels, m) {
            (Some(l), Mode::Mip) if l <= MAX_LEVELS => Some((l, level_table(&rm, l, grey))),
            (Some(l), Mode::Mop) if l <= MAX_LEVELS => Some((l, level_table(&rm, l, |c| [c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3]]))),
            (Some(l), Mode::Minip) if l <= MAX_LEVELS => {
                let rmin = rmin.as_ref().expect("built for minip");
                Some((l, level_table(rmin, l, grey)))
            }
            _ => None,
        };
        let turns = if matches!(m, Mode::Lmip | Mode::DsmipSimple) {
            alpha_turns(rm.table())
        } else {
            Vec::new()
        };
        let level_max = exact_levels.filter(|_| !m.uses_mm()).map(|l| {
            let lm = match &spline {
                Some(sp) => LevelMax::new(l, |a, b| sp.query(a, b)[3]),
                None => LevelMax::new(l, |a, b| rm.max_alpha(a, b)),
            };
            // The modes that ask it per segment get every pair's answer at once.
            if matches!(m, Mode::Dsmip | Mode::DsmipSimple | Mode::Lmip) {
                lm.with_pairs()
            } else {
                lm
            }
        });
        let level_reach = level_max
            .as_ref()
            .filter(|_| m == Mode::Lmip)
            .map(|l| LevelsReaching::new(l, settings.lmip_threshold));
        let lin_levels = spline
            .as_ref()
            .zip(exact_levels)
            .map(|(sp, l)| dsmip::LinLevels::new(sp.transfer_function().points(), l));
        Ok(Renderer {
            level_reach,
            lin_levels,
            level_max,
            depth: DepthSpline::new(&settings.depth),
            level_table,
            turns,
            rm,
            tf: tf.clone(),
            rmin,
            spline,
            glow,
            extinction,
            settings,
        })
    }
    pub fn range_max(&self) -> &RangeMaxTable {
        &self.rm
    }
    /// Whether this mode and depth function read the RLS-PRI (when one is given).
    pub fn reads_rls(&self) -> bool {
        self.settings.use_rls
            && match self.settings.mode {
                // With a prominence the search may go on through a dip the RLS-PRI dropped.
                Mode::Lmip => self.settings.lmip_prominence == 0.0,
                Mode::Dsmip | Mode::DsmipSimple => self.depth.decreasing,
                _ => false,
            }
    }
    /// [`Renderer::render`] into `out` (row-major, `N²`): an interactive client re-renders into
    /// the image it already holds (MM modes write it in place; spline modes copy).
    pub fn render_into(&self, v: &PriView, out: &mut [Rgba]) -> Result<()> {
        let n = v.mm.image_px;
        if v.mm.values.len() != n * n {
            return Err(Error::InvalidPri("MM-PRI size does not match its image size".into()));
        }
        if out.len() != n * n {
            return Err(Error::InvalidParameter(format!(
                "an output of {} pixels for a {n}² view",
                out.len()
            )));
        }
        let s = &self.settings;
        if s.mode.uses_mm() {
            if let (Some((l, table)), Some((pl, pairs))) = (&self.level_table, v.level_pairs.filter(|p| Some(p.0) == s.levels)) {
                if pairs.len() != n * n || pl != *l {
                    return Err(Error::InvalidPri("level pairs do not match the MM-PRI".into()));
                }
                table.render(pairs, out);
                return Ok(());
            }
            // The MM-mode loop: one classification per pixel that hits the volume.
            out.par_iter_mut().zip(v.mm.values.par_iter()).for_each(|(o, &m)| {
                *o = if MmPri::is_empty_pixel(m) {
                    [0.0; 4]
                } else {
                    self.classify_pair(m[0], m[1])
                };
            });
            return Ok(());
        }
        self.render_splines(v, out)
    }
    /// The spline modes' loop into `out`, floats or 8 bits.
    fn render_splines<'a, P: OutPixel>(&self, v: &PriView<'a>, out: &mut [P]) -> Result<()> {
        let (s, n) = (&self.settings, v.mm.image_px);
        if v.mm.values.len() != n * n || out.len() != n * n {
            return Err(Error::InvalidPri("MM-PRI or output size does not match its image size".into()));
        }
        let ls =
            v.ls.ok_or_else(|| Error::InvalidParameter(format!("mode {} needs the LS-PRI", s.mode.name())))?;
        if ls.image_px != n {
            return Err(Error::InvalidPri("LS-PRI and MM-PRI image sizes differ".into()));
        }
        let rls = if self.reads_rls() { v.rls } else { None };
        if let Some(r) = rls {
            if r.image_px != n || r.run_start.len() != r.knots.len() {
                return Err(Error::InvalidPri("RLS-PRI does not match the view".into()));
            }
        }
        let off = if rls.is_some() { v.rls_offsets } else { v.ls_offsets };
        // Knot levels on the levels of this renderer's tables, one per knot and one pair per pixel.
        let at = |lv: Option<LevelView<'a>>, k: usize| {
            lv.filter(|l| Some(l.m) == s.levels && l.knots.len() == k && l.lengths.len() == k && l.pixels.len() == n * n)
        };
        let stored = StoredLoop {
            mm: v.mm,
            ls,
            rls,
            rls_off: off,
            ls_off: v.ls_offsets,
            ls_levels: at(v.ls_levels, ls.knots.len()),
            rls_levels: rls.and_then(|r| at(v.rls_levels, r.knots.len())),
            out,
        };
        self.dispatch(
            v.diameter,
            || v.segment_length.unwrap_or_else(|| median_segment_length(ls, v.diameter)),
            stored,
        );
        Ok(())
    }
    pub fn render(&self, v: &PriView) -> Result<Vec<Rgba>> {
        let mut out = vec![[0.0; 4]; v.mm.values.len()];
        self.render_into(v, &mut out)?;
        Ok(out)
    }
    /// [`Renderer::render_into`] an 8-bit image, as a viewer displays it: premultiplied RGBA,
    /// each channel [`to_u8`]. MM modes with a level table and the view's level pairs read an
    /// 8-bit copy of the table per pixel; other MM paths render in floats and convert; the
    /// spline modes convert each pixel as they write it.
    pub fn render_into_rgba8(&self, v: &PriView, out: &mut [[u8; 4]]) -> Result<()> {
        let n = v.mm.image_px;
        if out.len() != n * n {
            return Err(Error::InvalidParameter(format!(
                "an output of {} pixels for a {n}² view",
                out.len()
            )));
        }
        let s = &self.settings;
        let pairs = v.level_pairs.filter(|p| Some(p.0) == s.levels);
        if let (true, Some((l, table)), Some((_, pairs))) = (s.mode.uses_mm(), &self.level_table, pairs) {
            if pairs.len() != n * n {
                return Err(Error::InvalidPri("level pairs do not match the MM-PRI".into()));
            }
            debug_assert_eq!(table.win.len(), pair_count(*l));
            table.render(pairs, out);
            return Ok(());
        }
        if s.mode.uses_mm() {
            let img = self.render(v)?;
            out.par_iter_mut().zip(img.par_iter()).for_each(|(o, &c)| *o = rgba8(c));
            return Ok(());
        }
        self.render_splines(v, out)
    }
    /// Hand the mode's accumulator to `user`: the one place that maps a spline mode to its
    /// accumulator. `median` gives the pre-integration reference length when none is set.
    pub(crate) fn dispatch<U: AccumulatorUser>(&self, diameter: f64, median: impl FnOnce() -> f64, user: U) -> U::Out {
        let s = &self.settings;
        let rm = &self.rm;
        let depth = &self.depth;
        match s.mode {
            Mode::DsmipSimple => {
                let o = self.opacity();
                user.run(true, || dsmip_simple::DsmipSimple::new(rm, o, &self.turns, depth, diameter))
            }
            Mode::Dsmip => {
                let o = self.level_max.as_ref().map(Opacity::Levels);
                match &self.spline {
                    Some(sp) => user.run(true, || dsmip::Dsmip::knots(sp, o, self.lin_levels.as_ref(), depth, diameter)),
                    None => user.run(true, || dsmip::Dsmip::table(rm, o, depth, diameter)),
                }
            }
            Mode::Lmip => {
                let o = self.opacity();
                let r = self.level_reach.as_ref();
                user.run(true, || lmip::Lmip::new(rm, o, r, &self.turns, s.lmip_threshold, s.lmip_prominence))
            }
            Mode::Emission => {
                let g = self.glow.as_ref().expect("built for emission");
                let o = self.opacity();
                user.run(false, || emission::Emission::new(g, o))
            }
            Mode::Absorption => {
                let e = self.extinction.as_ref().expect("built for absorption");
                let o = self.opacity();
                user.run(false, || absorption::Absorption::new(e, o))
            }
            Mode::Average => {
                let e = self.extinction.as_ref().expect("built for average");
                user.run(false, || average::Average::new(e))
            }
            Mode::EmissionAbsorption => match s.integrator {
                Integrator::Exact => user.run(false, || emission_absorption::Exact::new(rm)),
                Integrator::Riemann => {
                    let h = s.riemann_step * diameter;
                    user.run(false, || emission_absorption::Riemann::new(rm.table(), h))
                }
                Integrator::PreIntegrated => {
                    let l = s.preint_length.unwrap_or_else(median);
                    let exact_levels = s.levels.filter(|&l| l <= MAX_LEVELS);
                    let pre = match exact_levels {
                        Some(m) => PreIntegrated2d::on_levels(rm, m, l),
                        None => PreIntegrated2d::new(rm, s.preint_px, l),
                    };
                    let simd = crate::lanes::Simd::detect();
                    user.run(false, || emission_absorption::Pre::new(&pre, exact_levels.is_some(), simd))
                }
            },
            Mode::Mip | Mode::Mop | Mode::Minip => unreachable!("MM modes have no accumulator"),
        }
    }
    /// Render an `n × n` image whose knots are made on the fly: `knots(p, out)` fills pixel
    /// `p`'s (row-major) spline front to back, leaving it empty for a ray that misses. MM modes
    /// read its scalar range; nothing reads an RLS-PRI. (The three orthogonal LS-PRIs render
    /// any view this way without holding a view's knots in memory.)
    pub fn render_generated(&self, n: usize, diameter: f64, preint_length: f64, knots: impl Fn(usize, &mut Vec<Knot>) + Sync) -> Vec<Rgba> {
        if self.settings.mode.uses_mm() {
            return (0..n * n)
                .into_par_iter()
                .map_init(Vec::new, |buf, p| {
                    buf.clear();
                    knots(p, buf);
                    let mm = crate::pri::mm::min_max(buf);
                    self.classify_mm(mm[0], mm[1]).unwrap_or([0.0; 4])
                })
                .collect();
        }
        self.dispatch(diameter, || preint_length, GeneratedLoop { n, knots })
    }
    /// The premultiplied result of an MM mode (`mip`, `mop`, `minip`) for one `(min, max)`
    /// pair, as [`Renderer::render`] gives it for a pixel; `None` for an empty pair or a mode
    /// that reads splines. Off-sample MM slabs classify their texels with it.
    pub fn classify_mm(&self, lo: f32, hi: f32) -> Option<Rgba> {
        if MmPri::is_empty_pixel([lo, hi]) || !self.settings.mode.uses_mm() {
            return None;
        }
        Some(self.classify_pair(lo, hi))
    }
    /// [`Renderer::classify_mm`] for a non-empty pair in an MM mode.
    #[inline]
    fn classify_pair(&self, lo: f32, hi: f32) -> Rgba {
        if let Some((l, table)) = &self.level_table {
            return table.at(level_index(lo, *l), level_index(hi, *l), *l);
        }
        match self.settings.mode {
            Mode::Mip => mip::mip(&self.rm, lo, hi),
            Mode::Mop => mop::mop(&self.rm, lo, hi),
            _ => minip::minip(self.rmin.as_ref().expect("built for minip"), lo, hi),
        }
    }
    /// Hand the emission–absorption accumulator of this renderer's integrator (for splines like
    /// those of `ls`) to `user`: the layered slab images integrate with exactly the projection's
    /// segment integrator.
    pub(crate) fn with_ea_accumulator<U: AccumulatorUser>(&self, ls: &LsPri, diameter: f64, user: U) -> Result<U::Out> {
        if self.settings.mode != Mode::EmissionAbsorption {
            return Err(Error::InvalidParameter(format!(
                "slab images integrate emission_absorption, not {}",
                self.settings.mode.name()
            )));
        }
        Ok(self.dispatch(diameter, || median_segment_length(ls, diameter), user))
    }
    /// How the `blank` checks ask for the opacity on a scalar range.
    fn opacity(&self) -> Opacity<'_> {
        match &self.level_max {
            Some(l) => Opacity::Levels(l),
            None => Opacity::Query(&self.rm),
        }
    }
    pub fn transfer_function(&self) -> &TransferFunction {
        &self.tf
    }
}

/// The median length of a view's non-zero segments (the pre-integration reference length).
pub fn median_segment_length(ls: &LsPri, diameter: f64) -> f64 {
    let off = knot_offsets(&ls.counts, ls.image_px, ls.tile_px);
    let mut l: Vec<f32> = Vec::new();
    // Every 7th pixel is plenty for a median.
    for (p, (&o, &c)) in off.iter().zip(&ls.counts).enumerate().step_by(7) {
        let _ = p;
        let k = &ls.knots[o as usize..(o + c as u64) as usize];
        l.extend(k.windows(2).map(|w| w[1].t - w[0].t).filter(|&d| d > 0.0));
    }
    if l.is_empty() {
        return diameter / 512.0;
    }
    let mid = l.len() / 2;
    let (_, m, _) = l.select_nth_unstable_by(mid, f32::total_cmp);
    *m as f64
}

/// A range-max function as the blank tests ask it: on scalars, and, where it can, directly on
/// two levels among `m` (no conversion from scalars).
pub(crate) trait RangeFn {
    fn scalars(&self, a: f32, b: f32) -> f32;
    #[inline]
    fn levels(&self, _lo: u8, _hi: u8, _m: usize) -> Option<f32> {
        None
    }
}

impl<F: Fn(f32, f32) -> f32> RangeFn for F {
    #[inline]
    fn scalars(&self, a: f32, b: f32) -> f32 {
        self(a, b)
    }
}

impl RangeFn for Opacity<'_> {
    #[inline]
    fn scalars(&self, a: f32, b: f32) -> f32 {
        self.max_alpha(a, b)
    }
    #[inline]
    fn levels(&self, lo: u8, hi: u8, m: usize) -> Option<f32> {
        match self {
            Opacity::Levels(l) if l.levels() == m => Some(l.max(lo, hi)),
            _ => None,
        }
    }
}

/// Whether `f` (a range-max query) stays at or below `limit` (below it, `strict`) on the
/// scalar range of `knots`, which decides. On scalars it is tried first on the MM-PRI's pair
/// (no pass over the knots where that already fails); on the view's per-pixel level ranges,
/// which `f` reads directly, the knots' range is one query.
#[inline]
pub(crate) fn below(mm: [f32; 2], knots: KnotRange, limit: f32, strict: bool, f: &impl RangeFn) -> bool {
    let ok = |v: f32| if strict { v < limit } else { v <= limit };
    if MmPri::is_empty_pixel(mm) {
        return false;
    }
    if let KnotRange::Levels([lo, hi], m) = knots {
        if let Some(v) = f.levels(lo, hi, m) {
            return lo <= hi && ok(v);
        }
    }
    if !ok(f.scalars(mm[0], mm[1])) {
        return false;
    }
    let r = knots.get();
    r[0] <= r[1] && ok(f.scalars(r[0], r[1]))
}

/// A pixel's knots, for the scalar range of them that [`Accumulator::blank`] asks for: their
/// scalars, or their smallest and largest byte level among `m` (made once per view).
#[derive(Clone, Copy)]
pub(crate) enum KnotRange<'a> {
    Knots(&'a [Knot]),
    Levels([u8; 2], usize),
}

impl KnotRange<'_> {
    /// The smallest and largest scalar (`(+inf, −inf)` for no knots); on levels, the levels'
    /// scalars `l / (m − 1)`, which the level tables read back as the same levels.
    #[inline]
    pub fn get(self) -> [f32; 2] {
        match self {
            KnotRange::Knots(k) => crate::pri::mm::min_max(k),
            KnotRange::Levels([lo, hi], m) => {
                if lo > hi {
                    return [f32::INFINITY, f32::NEG_INFINITY];
                }
                let g = (m - 1) as f32;
                [lo as f32 / g, hi as f32 / g]
            }
        }
    }
}

/// The largest opacity on a scalar range, as the spline modes ask for it: a range-max query,
/// or, on the levels of the renderer's tables, two reads of a [`LevelMax`] (the same value).
#[derive(Clone, Copy)]
pub(crate) enum Opacity<'a> {
    Query(&'a RangeMaxTable),
    Levels(&'a LevelMax),
}

impl Opacity<'_> {
    /// The number of levels it reads on, if it reads on levels.
    #[inline]
    pub fn levels(&self) -> Option<usize> {
        match self {
            Opacity::Levels(l) => Some(l.levels()),
            Opacity::Query(_) => None,
        }
    }
    #[inline]
    pub fn max_alpha(&self, a: f32, b: f32) -> f32 {
        match *self {
            Opacity::Query(rm) => rm.max_alpha(a, b),
            Opacity::Levels(l) => l.max_on(a, b),
        }
    }
    /// On `m` levels, the ranges of two levels or more where the opacity is zero, ready for
    /// sixteen tests at once, where they are a few intervals ([`Accumulator::blank_levels`]).
    pub fn clear_cells(&self, m: usize) -> Option<ClearMask16> {
        match self {
            Opacity::Levels(l) if l.levels() == m => l.clear_cells().map(|iv| iv.mask16()),
            _ => None,
        }
    }
}

/// The one per-pixel loop of the spline modes: segments front to back, RLS runs with gaps.
fn run<A: Accumulator, P: OutPixel>(
    mm: &MmPri,
    ls: &LsPri,
    rls: Option<&RlsPri>,
    off: Option<&[u64]>,
    levels: Option<LevelView>,
    make: impl Fn() -> A + Sync,
    out: &mut [P],
) {
    let n = mm.image_px;
    let (counts, knots, starts) = match rls {
        Some(r) => (&r.counts, &r.knots, Some(&r.run_start)),
        None => (&ls.counts, &ls.knots, None),
    };
    let computed;
    let off = match off {
        Some(o) if o.len() == counts.len() => o,
        _ => {
            computed = knot_offsets(counts, n, ls.tile_px);
            &computed[..]
        }
    };
    if let (None, Some(lv)) = (starts, levels) {
        let lanes = make().lanes();
        if lanes > 0 {
            return run_lanes(lanes, mm, counts, off, lv, make, out);
        }
    }
    let one = |p: usize| {
        let v = mm.values[p];
        let (o, c) = (off[p] as usize, counts[p] as usize);
        if MmPri::is_empty_pixel(v) && c == 0 {
            P::CLEAR
        } else {
            P::from_rgba(pixel(
                v,
                &knots[o..o + c],
                starts.map(|st| &st[o..o + c]),
                levels.map(|l| (&l.knots[o..o + c], l.pixels[p], l.m, l.exact)),
                &make,
            ))
        }
    };
    if let Some((lv, (clear, blank))) = levels.and_then(|l| Some((l, make().blank_levels(l.m)?))) {
        // Sixteen pixels' tests at once: the empty ones clear and the blank ones blank on
        // their counts, MM pairs and level ranges; the others one by one.
        let blank = P::from_rgba(blank);
        out.par_chunks_mut(1024).enumerate().for_each(|(t, chunk)| {
            for (c, o16) in chunk.chunks_mut(16).enumerate() {
                let p = t * 1024 + 16 * c;
                if o16.len() < 16 {
                    for (j, o) in o16.iter_mut().enumerate() {
                        *o = one(p + j);
                    }
                    continue;
                }
                let n: &[u32; 16] = counts[p..p + 16].try_into().expect("16 counts");
                let r: &[[u8; 2]; 16] = lv.pixels[p..p + 16].try_into().expect("16 ranges");
                let v: &[[f32; 2]; 16] = mm.values[p..p + 16].try_into().expect("16 pairs");
                let (none, empty) = (no_knots16(n), empty16(v));
                let clear_px = none & empty;
                let blank_px = !none & !empty & !clear.not_clear_ranges(r) & 0xffff;
                for (j, o) in o16.iter_mut().enumerate() {
                    *o = if clear_px >> j & 1 == 1 {
                        P::CLEAR
                    } else if blank_px >> j & 1 == 1 {
                        blank
                    } else {
                        one(p + j)
                    };
                }
            }
        });
        return;
    }
    out.par_iter_mut().enumerate().for_each(|(p, px)| *px = one(p));
}

/// [`run`] on an LS-PRI's knot levels, `w` pixels at a time ([`Accumulator::render_lanes`]
/// on the pixels of a parallel task that are neither empty nor blank); the empty and blank
/// pixels one by one.
fn run_lanes<A: Accumulator, P: OutPixel>(
    w: usize,
    mm: &MmPri,
    counts: &[u32],
    off: &[u64],
    lv: LevelView,
    make: impl Fn() -> A + Sync,
    out: &mut [P],
) {
    assert!((1..=MAX_LANES).contains(&w), "{w} lanes");
    let task = 64 * w;
    out.par_chunks_mut(task).enumerate().for_each_init(
        || {
            (
                make(),
                LaneScratch::default(),
                Vec::with_capacity(task),
                Vec::with_capacity(task),
                Vec::with_capacity(task),
            )
        },
        |(acc, scratch, px, slot, rgba), (t, pixels)| {
            px.clear();
            slot.clear();
            let push = |px: &mut Vec<_>, p: usize| {
                // The pixel's knots and up to 17 after them (other pixels'): the walk may
                // read a window of 16 segments past its last knot.
                let (a, n) = (off[p] as usize, counts[p] as usize);
                let end = lv.knots.len().min(a + n + 17);
                px.push(LevelPixel {
                    levels: &lv.knots[a..end],
                    lengths: &lv.lengths[a..end],
                    n,
                });
            };
            // Sixteen pixels at a time where the levels decide which to render: all clear,
            // then those rendered.
            let mut done = 0;
            if let Some(clear) = acc.clear_levels() {
                for (c, o) in pixels.chunks_exact_mut(16).enumerate() {
                    let p = t * task + 16 * c;
                    let n: &[u32; 16] = counts[p..p + 16].try_into().expect("16 counts");
                    let r: &[[u8; 2]; 16] = lv.pixels[p..p + 16].try_into().expect("16 ranges");
                    let (two, open) = (at_least_two16(n), clear.not_clear_ranges(r));
                    let mut go = two & open;
                    // On a clear range, only an empty pixel is not blank.
                    let mut maybe = two & !open;
                    while maybe != 0 {
                        let b = maybe.trailing_zeros();
                        maybe &= maybe - 1;
                        go |= (MmPri::is_empty_pixel(mm.values[p + b as usize]) as u32) << b;
                    }
                    o.fill(P::CLEAR);
                    while go != 0 {
                        let b = go.trailing_zeros() as usize;
                        go &= go - 1;
                        push(px, p + b);
                        slot.push(16 * c + b);
                    }
                    done += 16;
                }
            }
            for (j, o) in pixels.iter_mut().enumerate().skip(done) {
                let p = t * task + j;
                let v = mm.values[p];
                if MmPri::is_empty_pixel(v) && counts[p] == 0 {
                    *o = P::CLEAR;
                } else if let Some(b) = acc.blank(v, KnotRange::Levels(lv.pixels[p], lv.m)) {
                    *o = P::from_rgba(b);
                } else {
                    push(px, p);
                    slot.push(j);
                }
            }
            if !px.is_empty() {
                rgba.clear();
                rgba.resize(px.len(), [0.0; 4]);
                acc.render_lanes(px, scratch, rgba);
                for (&j, &c) in slot.iter().zip(rgba.iter()) {
                    pixels[j] = P::from_rgba(c);
                }
            }
        },
    );
}

/// Of 16 knot counts, those of none (bit `j` for `c[j]`).
#[inline(always)]
fn no_knots16(c: &[u32; 16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64; the loads read the 64 bytes of `c`.
    unsafe {
        use std::arch::x86_64::*;
        let zero = _mm_setzero_si128();
        let q: [__m128i; 4] = std::array::from_fn(|i| _mm_cmpeq_epi32(_mm_loadu_si128(c.as_ptr().add(4 * i) as *const __m128i), zero));
        let b = _mm_packs_epi16(_mm_packs_epi32(q[0], q[1]), _mm_packs_epi32(q[2], q[3]));
        _mm_movemask_epi8(b) as u32
    }
    #[cfg(not(target_arch = "x86_64"))]
    c.iter().enumerate().fold(0, |m, (j, &n)| m | (((n == 0) as u32) << j))
}

/// Of 16 MM pairs, the empty ones ([`MmPri::is_empty_pixel`]: not `lo ≤ hi`).
#[inline(always)]
fn empty16(v: &[[f32; 2]; 16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64; the loads read the 128 bytes of `v`.
    unsafe {
        use std::arch::x86_64::*;
        let f = v.as_ptr() as *const f32;
        (0..4).fold(0, |m, g| {
            let (a, b) = (_mm_loadu_ps(f.add(8 * g)), _mm_loadu_ps(f.add(8 * g + 4)));
            // Four lows and four highs; an ordered `lo ≤ hi` is false for NaN.
            let le = _mm_cmple_ps(_mm_shuffle_ps::<0x88>(a, b), _mm_shuffle_ps::<0xdd>(a, b));
            m | ((!_mm_movemask_ps(le) as u32 & 0xf) << (4 * g))
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    v.iter()
        .enumerate()
        .fold(0, |m, (j, &p)| m | ((MmPri::is_empty_pixel(p) as u32) << j))
}

/// Of 16 knot counts, those of two knots or more (bit `j` for `c[j]`).
#[inline(always)]
fn at_least_two16(c: &[u32; 16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64; the loads read the 64 bytes of `c`.
    unsafe {
        use std::arch::x86_64::*;
        let one = _mm_set1_epi32(1);
        // Counts are far below 2³¹: compared as signed.
        let q: [__m128i; 4] = std::array::from_fn(|i| _mm_cmpgt_epi32(_mm_loadu_si128(c.as_ptr().add(4 * i) as *const __m128i), one));
        let b = _mm_packs_epi16(_mm_packs_epi32(q[0], q[1]), _mm_packs_epi32(q[2], q[3]));
        _mm_movemask_epi8(b) as u32
    }
    #[cfg(not(target_arch = "x86_64"))]
    c.iter().enumerate().fold(0, |m, (j, &n)| m | (((n >= 2) as u32) << j))
}

/// One pixel of the loop: its segments front to back, RLS runs with gaps.
#[inline]
fn pixel<A: Accumulator>(
    v: [f32; 2],
    k: &[Knot],
    starts: Option<&[u8]>,
    levels: Option<(&[u8], [u8; 2], usize, bool)>,
    make: &impl Fn() -> A,
) -> Rgba {
    let mut acc = make();
    let range = match levels {
        Some((_, r, m, _)) => KnotRange::Levels(r, m),
        None => KnotRange::Knots(k),
    };
    if let Some(c) = acc.blank(v, range) {
        return c;
    }
    match levels {
        Some((_, r, m, _)) => acc.begin_levels(v, k, r, m),
        None => acc.begin(v, k),
    }
    match (starts, levels) {
        (None, Some((lv, _, _, exact))) => {
            if exact {
                acc.run_exact_levels(k, lv);
            } else {
                acc.run_levels(k, lv);
            }
        }
        (None, None) => {
            acc.run(k);
        }
        (Some(st), Some((lv, _, _, exact))) => {
            acc.runs_levels(k, st, lv, exact);
        }
        (Some(st), None) => {
            for i in 1..k.len() {
                if st[i] != 0 {
                    if !acc.gap() {
                        break;
                    }
                    continue;
                }
                if !acc.segment(k[i - 1], k[i]) {
                    break;
                }
            }
        }
    }
    acc.finish()
}

/// The table entries strictly inside the scalar range of `a→b`, as points `(t, s, rgba)` in
/// traversal order, with the two ends: where the piecewise-linear table can have a kink.
pub(crate) fn table_points(table: &crate::tf::TfTable, a: Knot, b: Knot, f: impl FnMut(f32, f32, [f32; 4]) -> bool) {
    table_points_among(table, None, a, b, f)
}

/// [`table_points`] with only the entries of `among` (increasing) inside the range, when
/// given: between two of them the table is monotone in every channel a caller looks at.
pub(crate) fn table_points_among(
    table: &crate::tf::TfTable,
    among: Option<&[u32]>,
    a: Knot,
    b: Knot,
    mut f: impl FnMut(f32, f32, [f32; 4]) -> bool,
) {
    if !f(a.t, a.s, table.sample(a.s)) {
        return;
    }
    let n1 = (table.len() - 1) as f32;
    let (x0, x1) = (a.s.clamp(0.0, 1.0) * n1, b.s.clamp(0.0, 1.0) * n1);
    let ds = b.s - a.s;
    let mut at = |e: usize| {
        let s = e as f32 / n1;
        let t = a.t + (b.t - a.t) * ((s - a.s) / ds);
        f(t, s, table.rgba[e])
    };
    // The entries strictly inside, as the range [lo, hi] in scalar order.
    let (lo, hi, up) = if x1 > x0 {
        (x0.floor() as usize + 1, (x1.ceil() as usize).saturating_sub(1), true)
    } else if x1 < x0 {
        (x1.floor() as usize + 1, (x0.ceil() as usize).saturating_sub(1), false)
    } else {
        (1, 0, true)
    };
    let hi = hi.min(table.len() - 1);
    if lo <= hi {
        let go = match among {
            None if up => (lo..=hi).all(&mut at),
            None => (lo..=hi).rev().all(&mut at),
            Some(list) => {
                let (i0, i1) = (
                    list.partition_point(|&e| (e as usize) < lo),
                    list.partition_point(|&e| (e as usize) <= hi),
                );
                let inside = list[i0..i1].iter().map(|&e| e as usize);
                if up {
                    inside.clone().all(&mut at)
                } else {
                    inside.rev().all(&mut at)
                }
            }
        };
        if !go {
            return;
        }
    }
    f(b.t, b.s, table.sample(b.s));
}

/// The entries where the table's opacity turns: where the sign (−, 0, +) of its change from
/// the entry before differs from that of its change to the entry after. Between two of them
/// (and the ends) the opacity is monotone.
pub(crate) fn alpha_turns(table: &crate::tf::TfTable) -> Vec<u32> {
    let a: Vec<f32> = table.rgba.iter().map(|c| c[3]).collect();
    let sign = |d: f32| (d > 0.0) as i8 - (d < 0.0) as i8;
    (1..a.len().saturating_sub(1))
        .filter(|&e| sign(a[e] - a[e - 1]) != sign(a[e + 1] - a[e]))
        .map(|e| e as u32)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{ViewCamera, VolumeBox};
    use crate::pri::{cast_view, CastParams, Sampling};
    use crate::spline::testing::Rng;
    use crate::spline::Simplifier;
    use crate::tf::TfPoint;
    use crate::volume::Volume;

    #[test]
    fn sixteen_pixels_counts_and_pairs_are_sorted_out_as_one_by_one() {
        let mut rng = Rng(0x16_5017);
        let pick = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0, 0.25, 0.5, 1.0];
        for case in 0..4000 {
            let c: [u32; 16] = std::array::from_fn(|_| (rng.next_u64() % 3) as u32 * (rng.next_u64() % 40) as u32);
            let v: [[f32; 2]; 16] = std::array::from_fn(|_| [pick[(rng.next_u64() % 8) as usize], pick[(rng.next_u64() % 8) as usize]]);
            let bits = |f: &dyn Fn(usize) -> bool| (0..16).fold(0u32, |m, j| m | ((f(j) as u32) << j));
            assert_eq!(no_knots16(&c), bits(&|j| c[j] == 0), "case {case}: {c:?}");
            assert_eq!(at_least_two16(&c), bits(&|j| c[j] >= 2), "case {case}: {c:?}");
            assert_eq!(empty16(&v), bits(&|j| MmPri::is_empty_pixel(v[j])), "case {case}: {v:?}");
        }
    }

    #[test]
    fn four_channels_at_once_are_each_channel_in_8_bits() {
        // Every rounding edge of the 8-bit grid, the ends and past them, and NaN.
        let mut v: Vec<f32> = (0..=255 * 4).map(|i| i as f32 / (255.0 * 4.0)).collect();
        for k in 0..=255 {
            let edge = (k as f32 + 0.5) / 255.0;
            v.extend([edge, f32::from_bits(edge.to_bits() - 1), f32::from_bits(edge.to_bits() + 1)]);
        }
        v.extend([
            -0.0,
            -1e-30,
            -3.0,
            1.0 + 1e-7,
            7.5,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            1e-45,
        ]);
        for w in v.chunks(4).chain(v.windows(4).step_by(3)) {
            let c: Rgba = [w[0], w[1], w[2 % w.len()], w[3 % w.len()]];
            assert_eq!(rgba8(c), c.map(to_u8), "{c:?}");
        }
        assert_eq!(rgba8([f32::NAN, 2.0, -1.0, 0.5]), [0, 255, 0, 128]);
    }

    /// Runs every pixel through the whole traversal and checks that wherever the
    /// accumulator calls the pixel blank, the traversal gives exactly clear.
    struct BlankCheck<'a> {
        mm: &'a MmPri,
        ls: &'a LsPri,
        what: String,
    }

    impl AccumulatorUser for BlankCheck<'_> {
        type Out = usize;
        fn run<A: Accumulator, F: Fn() -> A + Sync>(self, _rls_ok: bool, make: F) -> usize {
            let mut blanks = 0;
            for (p, k) in self.ls.per_pixel().into_iter().enumerate() {
                let v = self.mm.values[p];
                // On scalars, and on the pixel's level range as a view keeps it.
                let lv = k.iter().fold([u8::MAX, 0], |[lo, hi], k| {
                    let l = crate::tf::levels::level_of(k.s, 256) as u8;
                    [lo.min(l), hi.max(l)]
                });
                let on_levels = make().blank(v, KnotRange::Levels(lv, 256));
                let Some(want) = make().blank(v, KnotRange::Knots(k)).or(on_levels).filter(|_| !k.is_empty()) else {
                    continue;
                };
                if let Some(c) = on_levels {
                    assert_eq!(c, want, "{}: pixel {p}, blank on its level range", self.what);
                }
                blanks += 1;
                let mut acc = make();
                acc.begin(v, k);
                for w in k.windows(2) {
                    if !acc.segment(w[0], w[1]) {
                        break;
                    }
                }
                // The same to float rounding: a range that ends on the TF's last clear scalar
                // can read a trace (1e-14) of the next table entry.
                let c = acc.finish();
                assert!(
                    (0..4).all(|i| (c[i] - want[i]).abs() < 1e-9),
                    "{}: pixel {p} ({v:?}) is called {want:?} but is {c:?}",
                    self.what
                );
            }
            blanks
        }
    }

    /// Every pixel walked by the accumulator's batched [`Accumulator::run`], by
    /// [`Accumulator::run_levels`] on the knots' byte levels, and segment by segment on the
    /// scalars and on the levels: the same colour, bit for bit; and in runs with gaps
    /// ([`Accumulator::runs_levels`]) as segment by segment with the gaps.
    struct RunCheck<'a> {
        mm: &'a MmPri,
        ls: &'a LsPri,
        what: String,
    }

    impl AccumulatorUser for RunCheck<'_> {
        type Out = usize;
        fn run<A: Accumulator, F: Fn() -> A + Sync>(self, _rls_ok: bool, make: F) -> usize {
            let mut walked = 0;
            for (p, k) in self.ls.per_pixel().into_iter().enumerate() {
                if k.len() < 2 {
                    continue;
                }
                let v = self.mm.values[p];
                let (mut a, mut b, mut c) = (make(), make(), make());
                a.begin(v, k);
                b.begin(v, k);
                let lv: Vec<u8> = k.iter().map(|k| crate::tf::levels::level_of(k.s, 256) as u8).collect();
                let range = lv.iter().fold([u8::MAX, 0], |[lo, hi], &l| [lo.min(l), hi.max(l)]);
                c.begin_levels(v, k, range, 256);
                a.run(k);
                for w in k.windows(2) {
                    if !b.segment(w[0], w[1]) {
                        break;
                    }
                }
                c.run_levels(k, &lv);
                // The knots here sit exactly on their levels (`q` above).
                let mut e = make();
                e.begin_levels(v, k, range, 256);
                e.run_exact_levels(k, &lv);
                let mut d = make();
                d.begin_levels(v, k, range, 256);
                for (w, l) in k.windows(2).zip(lv.windows(2)) {
                    if !d.segment_levels(w[0], w[1], l[0], l[1]) {
                        break;
                    }
                }
                // RLS-style runs (gaps at made-up knots, none alone: dsmip weighs a knot
                // alone, the segment walk cannot): the accumulator's walk of the runs against
                // the one segment by segment.
                let st: Vec<u8> = (0..k.len()).map(|i| (i % 7 == 5 && i + 1 < k.len()) as u8).collect();
                let (mut f, mut g) = (make(), make());
                f.begin_levels(v, k, range, 256);
                g.begin_levels(v, k, range, 256);
                f.runs_levels(k, &st, &lv, true);
                for i in 1..k.len() {
                    let go = if st[i] != 0 {
                        g.gap()
                    } else {
                        g.segment_levels(k[i - 1], k[i], lv[i - 1], lv[i])
                    };
                    if !go {
                        break;
                    }
                }
                assert_eq!(f.finish(), g.finish(), "{}: pixel {p}, RLS-style runs on byte levels", self.what);
                let (ca, cb, cc, cd) = (a.finish(), b.finish(), c.finish(), d.finish());
                assert_eq!(ca, cb, "{}: pixel {p}", self.what);
                assert_eq!(cc, cb, "{}: pixel {p}, on byte levels", self.what);
                assert_eq!(cd, cb, "{}: pixel {p}, segment by segment on byte levels", self.what);
                assert_eq!(e.finish(), cb, "{}: pixel {p}, scalars from the byte levels", self.what);
                walked += 1;
            }
            walked
        }
    }

    #[test]
    fn pair_index_walks_the_upper_triangle_row_by_row() {
        for l in [2usize, 3, 256] {
            let mut k = 0;
            for i in 0..l {
                for j in i..l {
                    assert_eq!(pair_index(i, j, l), k, "l {l}: ({i}, {j})");
                    k += 1;
                }
            }
            assert_eq!(k, pair_count(l));
        }
    }

    /// A view of a 20³ volume of waves (`f`'s frequencies along x, y and z) on 8-bit levels,
    /// cast at `px`² with `epsilon`, and its camera.
    fn wave_view(f: [f32; 3], amp: f32, px: usize, epsilon: f64) -> (ViewCamera, crate::pri::ViewPri) {
        let n = 20;
        let mut d = Vec::new();
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let v = 0.5 + amp * ((x as f32 * f[0]).sin() * (y as f32 * f[1]).cos() + 0.3 * (z as f32 * f[2]).sin());
                    d.push((v.clamp(0.0, 1.0) * 255.0).round() / 255.0);
                }
            }
        }
        let vol = Volume::new(d, [n, n, n], [1.0; 3]).unwrap();
        let cam = ViewCamera::new(VolumeBox::new([n, n, n], [1.0; 3]).unwrap(), [0.3, 0.5, 0.81], None, px).unwrap();
        let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, epsilon, 8).unwrap();
        let v = cast_view(&vol, &cam, &p).unwrap();
        (cam, v)
    }

    #[test]
    fn batched_runs_equal_segment_by_segment_walks() {
        let (cam, mut v) = wave_view([0.7, 0.45, 0.9], 0.4, 24, 0.01);
        let q = |s: f32| (s * 255.0).round() / 255.0;
        for k in &mut v.ls.knots {
            k.s = q(k.s);
        }
        // Splines long enough for the walks that take 16 segments at a time.
        assert!(
            v.ls.counts.iter().filter(|&&c| c >= 17).count() >= 20,
            "too few splines of 17 knots or more"
        );
        let pt = |s: f32, rgba: [f32; 4]| TfPoint { s, rgba };
        let tf = TransferFunction::new(
            vec![
                pt(0.0, [0.0; 4]),
                pt(0.4, [1.0, 0.2, 0.1, 0.0]),
                pt(0.7, [0.2, 0.9, 0.3, 0.8]),
                pt(1.0, [1.0, 1.0, 0.8, 0.3]),
            ],
            1.5,
        )
        .unwrap();
        for levels in [Some(256), None] {
            for mode in [
                Mode::EmissionAbsorption,
                Mode::Emission,
                Mode::Absorption,
                Mode::Average,
                Mode::Lmip,
                Mode::Dsmip,
                Mode::DsmipSimple,
            ] {
                let mut s = Settings::new(mode);
                s.levels = levels;
                s.lmip_threshold = 0.3;
                let r = Renderer::new(&tf, s).unwrap();
                let what = format!("{mode:?} levels {levels:?}");
                let walked = r.dispatch(
                    cam.depth(),
                    || 1.0,
                    RunCheck {
                        mm: &v.mm,
                        ls: &v.ls,
                        what,
                    },
                );
                assert!(walked > 100, "{mode:?}: {walked} pixels");
            }
        }
    }

    #[test]
    fn a_view_renders_alike_with_and_without_its_knot_levels() {
        // With the knots' byte levels, emission–absorption renders eight (AVX2) or sixteen
        // (AVX-512) pixels at a time, sixteen classified at once by their level ranges;
        // without them, pixel by pixel: the same image, bit for bit.
        let (cam, mut v) = wave_view([0.5, 0.35, 0.7], 0.45, 36, 0.005);
        snap_to_levels(&mut v.ls.knots, 256).unwrap();
        let off = knot_offsets(&v.ls.counts, v.ls.image_px, v.ls.tile_px);
        let kl = KnotLevels::new(&v.ls.knots, &v.ls.counts, &off, 256).unwrap();
        let pt = |s: f32, rgba: [f32; 4]| TfPoint { s, rgba };
        // A clear range and a dense one (some rays turn opaque), and a thin TF.
        let tfs = [
            TransferFunction::new(
                vec![
                    pt(0.0, [0.0; 4]),
                    pt(0.45, [1.0, 0.3, 0.1, 0.0]),
                    pt(0.8, [0.2, 0.9, 0.3, 1.0]),
                    pt(1.0, [1.0; 4]),
                ],
                8.0,
            ),
            TransferFunction::new(vec![pt(0.0, [0.1, 0.2, 0.3, 0.05]), pt(1.0, [0.9, 0.8, 0.7, 0.2])], 0.5),
        ];
        for tf in tfs {
            let tf = tf.unwrap();
            for mode in Mode::ALL.iter().copied().filter(|m| !m.uses_mm()) {
                let mut s = Settings::new(mode);
                s.levels = Some(256);
                let r = Renderer::new(&tf, s).unwrap();
                let mut with = PriView::new(&v.mm, Some(&v.ls), None, cam.depth());
                with.ls_offsets = Some(&off);
                with.ls_levels = Some(kl.view());
                let mut without = with;
                without.ls_levels = None;
                let (a, b) = (r.render(&with).unwrap(), r.render(&without).unwrap());
                let bits = |img: &[Rgba]| img.iter().map(|c| c.map(f32::to_bits)).collect::<Vec<_>>();
                assert!(a.iter().filter(|c| c[3] > 0.0).count() > 200, "{mode:?}: too few pixels lit");
                assert_eq!(bits(&a), bits(&b), "{mode:?}");
                let (mut a8, mut b8) = (vec![[0u8; 4]; a.len()], vec![[0u8; 4]; a.len()]);
                r.render_into_rgba8(&with, &mut a8).unwrap();
                r.render_into_rgba8(&without, &mut b8).unwrap();
                assert_eq!(a8, b8, "{mode:?}: 8-bit");
                assert_eq!(
                    a8,
                    a.iter().map(|&c| rgba8(c)).collect::<Vec<_>>(),
                    "{mode:?}: 8-bit is the float image rounded"
                );
            }
        }
    }

    #[test]
    fn pixels_their_range_decides_give_the_full_traversals_result() {
        // Scalars on 256 levels (as an 8-bit store holds them), a TF clear below 0.4.
        let n = 22;
        let mut d = Vec::new();
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let r = ((x as f32 - 10.5).powi(2) + (y as f32 - 11.0).powi(2) + (z as f32 - 9.5).powi(2)).sqrt();
                    d.push(((1.0 - r / 9.0).clamp(0.0, 1.0) * 255.0).round() / 255.0);
                }
            }
        }
        let vol = Volume::new(d, [n, n, n], [1.0; 3]).unwrap();
        let cam = ViewCamera::new(VolumeBox::new([n, n, n], [1.0; 3]).unwrap(), [0.3, 0.5, 0.81], None, 32).unwrap();
        // Lokovic–Veach places knots up to ε off the samples, some outside the MM range.
        let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.02, 8).unwrap();
        let mut v = cast_view(&vol, &cam, &p).unwrap();
        let q = |s: f32| (s * 255.0).round() / 255.0;
        for k in &mut v.ls.knots {
            k.s = q(k.s);
        }
        for m in &mut v.mm.values {
            *m = [q(m[0]), q(m[1])];
        }
        let pt = |s: f32, rgba: [f32; 4]| TfPoint { s, rgba };
        let tf = TransferFunction::new(
            vec![pt(0.0, [0.0; 4]), pt(0.4, [1.0, 0.2, 0.1, 0.0]), pt(1.0, [1.0, 1.0, 0.8, 0.9])],
            1.5,
        )
        .unwrap();
        for (mode, integrator) in [
            (Mode::EmissionAbsorption, Integrator::PreIntegrated),
            (Mode::EmissionAbsorption, Integrator::Exact),
            (Mode::Emission, Integrator::PreIntegrated),
            (Mode::Absorption, Integrator::PreIntegrated),
            (Mode::Dsmip, Integrator::PreIntegrated),
            (Mode::DsmipSimple, Integrator::PreIntegrated),
            (Mode::Lmip, Integrator::PreIntegrated),
        ] {
            let mut s = Settings::new(mode);
            s.integrator = integrator;
            s.levels = Some(256);
            let r = Renderer::new(&tf, s).unwrap();
            let blanks = r.dispatch(
                cam.depth(),
                || 1.0,
                BlankCheck {
                    mm: &v.mm,
                    ls: &v.ls,
                    what: format!("{mode:?} {integrator:?}"),
                },
            );
            assert!(blanks > 50, "{mode:?} {integrator:?}: only {blanks} blank pixels");
        }
    }
}
