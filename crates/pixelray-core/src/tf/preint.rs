//! Pre-integrated transfer functions (seed §8.3.1, eq. 13).
//!
//! * [`IntegralTable`]: the running integral `F(s) = ∫₀ˢ σ(v) dv` of one or more channels of
//!   a TF table. The table is linear between entries, so `F` is exact (piecewise quadratic)
//!   and the integral over a linear segment `(s_f, s_b, l)` is
//!   `l · (F(s_b) − F(s_f)) / (s_b − s_f)` (eq. 13), or `l · σ(s)` for a constant one.
//! * [`PreIntegrated2d`]: emission + absorption with self-attenuation for every
//!   `(s_f, s_b)` on an `m × m` grid at a reference length `L`, computed by
//!   [`integrate_segment`]. A segment of length `l` reads the grid bilinearly and scales:
//!   `α = 1 − (1 − α_L)^(l / L)` and colour `C_L · α / α_L` (`C_L · l / L` where `α_L = 0`),
//!   which is exact for constant segments and approximate otherwise. The grid stores the
//!   optical depth `τ_L` (so `α_L = 1 − exp(−τ_L)`), which interpolates better than `α`. Entries integrate with
//!   one substep per grid cell of scalar change (and optical depth ≤ 0.05 per substep).
//! * [`integrate_segment`]: the accuracy reference, one linear segment integrated with
//!   self-attenuation by midpoint substeps (no substep crosses more than one table cell or
//!   has an optical depth above 0.05).

use super::levels::{
    clear_bytes, exp_neg, length_code, length_of_code, level_of, pair, ClearIntervals, ClearMask16, ClearRanges, MAX_LEVELS, PAIRS,
};
use super::pair_sums::{self, PairSums, SumScratch};
use super::{RangeMaxTable, TfTable};
use crate::spline::Knot;
use rayon::prelude::*;

/// Running integrals of `C` channels of a TF table, per entry.
#[derive(Debug, Clone)]
pub struct IntegralTable<const C: usize> {
    /// Channel values per entry.
    val: Vec<[f64; C]>,
    /// `F` at each entry.
    cum: Vec<[f64; C]>,
    h: f64,
    /// For splines whose scalars all sit on `L` levels ([`Self::at_levels`]).
    levels: Option<LevelSums<C>>,
}

impl<const C: usize> IntegralTable<C> {
    /// `f` maps an entry's RGBA and the density scale to the channels to integrate.
    pub fn new(table: &TfTable, f: impl Fn([f32; 4], f64) -> [f64; C]) -> Self {
        let n = table.len();
        let h = 1.0 / (n - 1) as f64;
        let d = table.density_scale as f64;
        let val: Vec<[f64; C]> = table.rgba.iter().map(|&c| f(c, d)).collect();
        let mut cum = vec![[0.0; C]; n];
        for i in 1..n {
            for c in 0..C {
                cum[i][c] = cum[i - 1][c] + 0.5 * h * (val[i - 1][c] + val[i][c]);
            }
        }
        IntegralTable { val, cum, h, levels: None }
    }
    /// Answer [`Self::segment_along`] where every scalar is one of the `L` levels
    /// `i / (L − 1)` (8-bit stores) from a level-pair table made per TF edit: per pair, the
    /// integral per unit length (`(F_j − F_i) / (s_j − s_i)`, `σ_i` at `i = j`, in `f32`), so a
    /// segment is one read and one product ([`pair_sums`]: the sums of a pixel's segments, the
    /// same however they are walked). With `rm`
    /// (whose opacity is zero wherever the channels are: they are the opacity times something),
    /// the segments on the ranges its opacity leaves clear are passed over, in every sum alike
    /// (their integrals are zero; 16 segments' tests at a time where the clear ranges are a few
    /// intervals).
    pub fn at_levels(self, l: usize) -> Self {
        self.with_levels(l, None)
    }
    /// [`Self::at_levels`] with the clear ranges of `rm` passed over.
    pub fn at_levels_clear(self, l: usize, rm: &RangeMaxTable) -> Self {
        self.with_levels(l, Some(rm))
    }
    fn with_levels(mut self, l: usize, rm: Option<&RangeMaxTable>) -> Self {
        assert!((2..=MAX_LEVELS).contains(&l), "{l} levels");
        let s = |i: usize| i as f64 / (l - 1) as f64;
        let f: Vec<[f64; C]> = (0..l).map(|i| self.running(s(i))).collect();
        let v: Vec<[f64; C]> = (0..l).map(|i| self.value(s(i))).collect();
        let clear = rm.map(|rm| {
            let c = ClearRanges::new(rm, l);
            let iv = c.intervals().map(|iv| iv.mask16());
            (c, iv)
        });
        // Per level pair, the integral per unit length: `(F_j − F_i) / (s_j − s_i)`, `σ_i` at
        // `i = j`, zero where the pair is passed over. Row `d` holds the pairs `(i, i + d)`
        // (mod 256, [`pair`]): one parallel task a row.
        let mut g = pair_sums::pair_table::<C>();
        g[..PAIRS].par_chunks_mut(MAX_LEVELS).enumerate().for_each(|(d, row)| {
            for (i, e) in row.iter_mut().enumerate().take(l) {
                let j = (i + d) % MAX_LEVELS;
                if j >= l || clear.as_ref().is_some_and(|(c, _)| c.clear(i, j)) {
                    continue;
                }
                *e = if i == j {
                    v[i].map(|x| x as f32)
                } else {
                    let inv = (l - 1) as f64 / (j as f64 - i as f64);
                    std::array::from_fn(|c| ((f[j][c] - f[i][c]) * inv) as f32)
                };
            }
        });
        self.levels = Some(LevelSums { l, g, clear });
        self
    }
    /// Whether it answers on levels ([`Self::at_levels`]).
    pub fn has_levels(&self) -> bool {
        self.levels.is_some()
    }
    /// The levels it answers on ([`Self::at_levels`]).
    pub fn levels(&self) -> Option<usize> {
        self.levels.as_ref().map(|l| l.l)
    }
    /// The channels at `s` (linear between entries).
    #[inline]
    pub fn value(&self, s: f64) -> [f64; C] {
        let (i, w) = self.cell(s);
        let mut o = [0.0; C];
        for (c, oc) in o.iter_mut().enumerate() {
            *oc = self.val[i][c] + (self.val[i + 1][c] - self.val[i][c]) * w;
        }
        o
    }
    #[inline]
    fn cell(&self, s: f64) -> (usize, f64) {
        let n = self.val.len();
        let x = s.clamp(0.0, 1.0) * (n - 1) as f64;
        let i = (x as usize).min(n - 2);
        (i, x - i as f64)
    }
    /// `F(s)`, exact for the piecewise-linear channels.
    #[inline]
    pub fn running(&self, s: f64) -> [f64; C] {
        let (i, w) = self.cell(s);
        let mut o = [0.0; C];
        for (c, oc) in o.iter_mut().enumerate() {
            let (a, b) = (self.val[i][c], self.val[i + 1][c]);
            *oc = self.cum[i][c] + self.h * (a * w + 0.5 * (b - a) * w * w);
        }
        o
    }
    /// [`Self::segment`] for segments that follow one another along a spline: `F` at the
    /// last segment's back end (kept in `cache`) is this one's front end.
    #[inline]
    pub fn segment_along(&self, s_f: f32, s_b: f32, l: f64, cache: &mut Option<(f32, [f64; C])>) -> [f64; C] {
        if let Some(lv) = &self.levels {
            let (i, j) = (level_of(s_f, lv.l) as u8, level_of(s_b, lv.l) as u8);
            return if lv.clear(i, j) { [0.0; C] } else { lv.segment(i, j, coded(l)) };
        }
        let (a, b) = (s_f as f64, s_b as f64);
        if (b - a).abs() < 1e-7 {
            let v = self.value(0.5 * (a + b));
            return v.map(|x| x * l);
        }
        let fa = match *cache {
            Some((s, f)) if s == s_f => f,
            _ => self.running(a),
        };
        let fb = self.running(b);
        *cache = Some((s_b, fb));
        let mut o = [0.0; C];
        for c in 0..C {
            o[c] = l * (fb[c] - fa[c]) / (b - a);
        }
        o
    }
    /// [`Self::segment_along`] pushed into `sums`, unless it is passed over (on the levels, a
    /// clear pair): what [`Self::sum_along`] pushes for the segment.
    #[inline]
    pub fn push_along(&self, s_f: f32, s_b: f32, l: f64, cache: &mut Option<(f32, [f64; C])>, sums: &mut PairSums<C>) {
        if let Some(lv) = &self.levels {
            let (i, j) = (level_of(s_f, lv.l) as u8, level_of(s_b, lv.l) as u8);
            if !lv.clear(i, j) {
                sums.push(lv.segment(i, j, coded(l)));
            }
            return;
        }
        sums.push(self.segment_along(s_f, s_b, l, cache));
    }
    /// [`Self::segment_along`] over the segments of `k` in order, pushed into `sums` (the
    /// same sums, in one tight loop: the level reads of successive segments overlap).
    pub fn sum_along(&self, k: &[Knot], cache: &mut Option<(f32, [f64; C])>, sums: &mut PairSums<C>) {
        let Some(first) = k.first() else {
            return;
        };
        if let Some(lv) = &self.levels {
            let mut li = level_of(first.s, lv.l) as u8;
            for w in k.windows(2) {
                let lj = level_of(w[1].s, lv.l) as u8;
                if !lv.clear(li, lj) {
                    sums.push(lv.segment(li, lj, coded((w[1].t - w[0].t) as f64)));
                }
                li = lj;
            }
            return;
        }
        for w in k.windows(2) {
            sums.push(self.segment_along(w[0].s, w[1].s, (w[1].t - w[0].t) as f64, cache));
        }
    }
    /// [`Self::sum_along`] with the knots' levels given (`lv`, one byte per knot): the same
    /// sums with no arithmetic on the scalars; false (nothing pushed) without the tables of
    /// [`Self::at_levels`].
    pub fn sum_levels(&self, k: &[Knot], lv: &[u8], sums: &mut PairSums<C>) -> bool {
        let Some(t) = self.levels.as_ref() else {
            return false;
        };
        for (w, l) in k.windows(2).zip(lv.windows(2)) {
            if !t.clear(l[0], l[1]) {
                sums.push(t.segment(l[0], l[1], coded((w[1].t - w[0].t) as f64)));
            }
        }
        true
    }
    /// [`Self::sum_levels`] of a pixel's knots from its levels and its segments' length codes
    /// alone (`lv` and `codes` as [`crate::tf::levels::KnotLevels`] keeps them: `codes[x]`
    /// the length of the segment ending at knot `x`, `codes[0]` not read), into `sums` (none
    /// pushed yet): the same sums, without reading the knots (three bytes a knot, not eight).
    /// `lv` and `codes` may go on past the pixel's `n` knots (other pixels', read for the 16
    /// segments' clear tests and masked off). With `lens` (none pushed yet) every segment's
    /// length too ([`PairSums::push_lengths`]). False without the tables of [`Self::at_levels`].
    pub fn sum_codes(
        &self,
        lv: &[u8],
        codes: &[u16],
        n: usize,
        sums: &mut PairSums<C>,
        lens: Option<&mut PairSums<1>>,
        scratch: &mut SumScratch,
    ) -> bool {
        let Some(t) = self.levels.as_ref() else {
            return false;
        };
        let iv = t.clear.as_ref().and_then(|(_, iv)| iv.as_ref());
        pair_sums::sum_codes(&t.g, iv, |i, j| t.clear(i, j), lv, codes, n, sums, lens, scratch);
        true
    }
    /// `∫₀ˡ σ(g(u)) du` for the linear segment from `s_f` to `s_b` of length `l` (eq. 13).
    #[inline]
    pub fn segment(&self, s_f: f32, s_b: f32, l: f64) -> [f64; C] {
        let (a, b) = (s_f as f64, s_b as f64);
        if (b - a).abs() < 1e-7 {
            let v = self.value(0.5 * (a + b));
            return v.map(|x| x * l);
        }
        let (fa, fb) = (self.running(a), self.running(b));
        let mut o = [0.0; C];
        for c in 0..C {
            o[c] = l * (fb[c] - fa[c]) / (b - a);
        }
        o
    }
}

/// A segment's length on the levels: the length its [`length_code`] stands for (relative
/// error at most 2⁻¹¹), as the knot levels keep it, so that a render may read the codes for
/// the knots' depths.
#[inline(always)]
pub(crate) fn coded(l: f64) -> f64 {
    length_of_code(length_code(l as f32)) as f64
}

/// [`IntegralTable`]'s table at `l` levels: per level pair, the integral per unit length
/// over the segment between them (`(F_j − F_i) / (s_j − s_i)` for levels `i ≠ j`, `σ_i` at
/// `i = j`; zero for a pair passed over), so a segment of length `len` is `len` times one read.
#[derive(Debug, Clone)]
struct LevelSums<const C: usize> {
    l: usize,
    /// At [`pair`]`(i, j)`.
    g: Box<[[f32; C]]>,
    /// The level pairs passed over (zero integrals), and the same as few intervals.
    clear: Option<(ClearRanges, Option<ClearMask16>)>,
}

impl<const C: usize> LevelSums<C> {
    /// Whether the segment between levels `i` and `j` is passed over.
    #[inline(always)]
    fn clear(&self, i: u8, j: u8) -> bool {
        self.clear.as_ref().is_some_and(|(c, _)| c.clear(i as usize, j as usize))
    }
    #[inline(always)]
    fn segment(&self, i: u8, j: u8, len: f64) -> [f64; C] {
        // `len` is a length code's length, an `f32` exactly.
        pair_sums::segment(&self.g, i, j, len as f32)
    }
}

const MAX_OPTICAL_DEPTH: f64 = 0.05;
const MAX_SUBSTEPS: f64 = 65536.0;

/// Emission–absorption over one linear segment with self-attenuation: premultiplied colour
/// and the segment's transmittance. `kmax` bounds the extinction on the segment's scalar
/// range (from a range-max table).
pub fn integrate_segment(table: &TfTable, s0: f32, s1: f32, l: f64, kmax: f64) -> ([f64; 3], f64) {
    integrate_segment_cells(table, s0, s1, l, kmax, (table.len() - 1) as f64)
}

/// [`integrate_segment`] with at least one substep per `1 / cells` of scalar change (the
/// 2D table uses its own resolution: it is read bilinearly at that spacing anyway).
pub fn integrate_segment_cells(table: &TfTable, s0: f32, s1: f32, l: f64, kmax: f64, cells: f64) -> ([f64; 3], f64) {
    if l <= 0.0 || kmax <= 0.0 {
        return ([0.0; 3], 1.0);
    }
    let density = table.density_scale as f64;
    let ds = (s1 - s0) as f64;
    let n = (ds.abs() * cells)
        .ceil()
        .max((kmax * l / MAX_OPTICAL_DEPTH).ceil())
        .clamp(1.0, MAX_SUBSTEPS);
    let dl = l / n;
    let (mut c, mut tr) = ([0.0f64; 3], 1.0f64);
    for j in 0..n as usize {
        let s = s0 as f64 + ds * ((j as f64 + 0.5) / n);
        let v = table.sample(s as f32);
        let alpha = 1.0 - (-(v[3] as f64) * density * dl).exp();
        let w = tr * alpha;
        for k in 0..3 {
            c[k] += w * v[k] as f64;
        }
        tr *= 1.0 - alpha;
        if tr < OPAQUE_TR {
            // What is left could add at most `tr` to a channel: nothing a pixel shows.
            break;
        }
    }
    (c, tr)
}

/// The transmittance below which [`integrate_segment_cells`] stops: past it, a segment of any
/// density costs as many substeps as it takes to become opaque, not [`MAX_SUBSTEPS`].
const OPAQUE_TR: f64 = 1e-12;

/// The 2D pre-integrated emission–absorption table.
#[derive(Debug, Clone)]
pub struct PreIntegrated2d {
    pub m: usize,
    pub l_ref: f64,
    /// Row-major over `(s_f, s_b)` at `s = i / (m − 1)`: premultiplied RGB and the optical
    /// depth `τ` of a segment of length `l_ref`.
    pub entries: Vec<[f32; 4]>,
    /// `1 / α_ref` per entry (0 where the segment is transparent).
    inv_alpha: Vec<f32>,
    /// For splines on exactly the `m` levels ([`Self::with_levels`]): per level pair (at
    /// [`pair`]), the colour per unit opacity `C_L / α_L` and `τ_L`, so a segment reads 16
    /// bytes and takes one exponential.
    levels: Option<Box<[[f32; 4]; PAIRS]>>,
    /// The scalar ranges between the levels that the TF leaves clear.
    clear: ClearRanges,
    /// The same as a few intervals, where they are that few.
    clear_iv: Option<ClearIntervals>,
}

impl PreIntegrated2d {
    /// Every entry integrates its segment by midpoint substeps, `r` per grid cell of scalar
    /// change (`r` ≥ 1, enough that no substep's optical depth passes 0.05 at the TF's
    /// largest extinction). All entries `s_f = i`, `s_b = i ± k` then share the substeps of
    /// diagonal `k`, so each diagonal is one run of substeps, and an entry is the composite of
    /// a window of it: from a block decomposition of the run (suffix and prefix composites
    /// per block of the window's length; "over" is associative), one composite per entry.
    /// That is O(m² r) work where integrating every entry on its own is O(m³ r).
    pub fn new(rm: &RangeMaxTable, m: usize, l_ref: f64) -> Self {
        let table = rm.table();
        let density = table.density_scale as f64;
        let kappa = density * rm.max_alpha(0.0, 1.0) as f64;
        let clear = ClearRanges::new(rm, m);
        let samples = SubstepSamples::new(table, kappa, m, l_ref);
        // Per diagonal, in parallel: its entries (an optical depth is a logarithm) and `1 / α`.
        let diagonals: Vec<Vec<(usize, [f32; 4], f32)>> = (0..m)
            .into_par_iter()
            .map(|k| {
                let mut d = Vec::with_capacity(2 * (m - k));
                let inv = |p: Piece| {
                    let a = 1.0 - p.t();
                    if a > 1e-9 {
                        (1.0 / a) as f32
                    } else {
                        0.0
                    }
                };
                diagonal(table, &samples, kappa, m, k, l_ref, |i, f, b| {
                    d.push((i * m + i + k, f.entry(), inv(f)));
                    d.push(((i + k) * m + i, b.entry(), inv(b)));
                });
                d
            })
            .collect();
        let mut entries = vec![[0.0f32, 0.0, 0.0, 0.0]; m * m];
        let mut inv_alpha = vec![0.0f32; m * m];
        for d in diagonals {
            for (e, v, inv) in d {
                // A segment whose scalar range the TF leaves clear is exactly clear (the
                // substeps' interpolated table can leak a trace across the range's ends).
                if !clear.clear(e / m, e % m) {
                    entries[e] = v;
                    inv_alpha[e] = inv;
                }
            }
        }
        PreIntegrated2d {
            m,
            l_ref,
            entries,
            inv_alpha,
            levels: None,
            clear_iv: clear.intervals(),
            clear,
        }
    }
    /// Only the level-pair table of [`Self::with_levels`] (and the clear ranges), made
    /// without the row-major table: what a render on `m` ≤ [`MAX_LEVELS`] levels reads, the
    /// same entries bit for bit. Each diagonal's two rows of the level-pair table are filled
    /// in parallel. [`Self::segment`] and [`Self::segment_at_levels`] need the row-major table
    /// ([`Self::new`]).
    pub fn on_levels(rm: &RangeMaxTable, m: usize, l_ref: f64) -> Self {
        assert!((2..=MAX_LEVELS).contains(&m), "{m} levels");
        let table = rm.table();
        let kappa = table.density_scale as f64 * rm.max_alpha(0.0, 1.0) as f64;
        let clear = ClearRanges::new(rm, m);
        let samples = SubstepSamples::new(table, kappa, m, l_ref);
        // Row r of the level-pair table holds (i, i + r) at i and (i + k, i) at i + k for
        // k = 256 − r (`pair`): diagonals k and 256 − k fill rows k and 256 − k, so each
        // pair of them is one task, writing its two rows in place.
        let mut lv: Box<[[f32; 4]; PAIRS]> = vec![[0.0f32; 4]; PAIRS].into_boxed_slice().try_into().expect("PAIRS entries");
        let put = |row: &mut [[f32; 4]], col: usize, i: usize, j: usize, p: Piece| {
            if !clear.clear(i, j) {
                let a = 1.0 - p.t();
                let inv = if a > 1e-9 { (1.0 / a) as f32 } else { 0.0 };
                row[col] = level_entry(p.entry(), inv);
            }
        };
        let (row0, rest) = lv.split_at_mut(MAX_LEVELS);
        // Rows 1 ..= 128 with their partners 255 ..= 128 (row 128 is its own).
        let (low, high) = rest.split_at_mut(127 * MAX_LEVELS);
        // (diagonal k, row k, row 256 − k where it is another)
        type Rows<'r> = (usize, &'r mut [[f32; 4]], Option<&'r mut [[f32; 4]]>);
        let mut tasks: Vec<Rows> = vec![(0, row0, None)];
        let mut high_rows: Vec<&mut [[f32; 4]]> = high.chunks_mut(MAX_LEVELS).collect();
        let mid = high_rows.remove(0); // row 128
        for (j, row) in low.chunks_mut(MAX_LEVELS).enumerate() {
            // Row j + 1 and row 255 − j.
            let partner = high_rows.pop().expect("a partner row");
            tasks.push((j + 1, row, Some(partner)));
        }
        tasks.push((128, mid, None));
        tasks.into_par_iter().for_each(|(k, row_k, row_nk)| {
            // Diagonal k: (i, i + k) in row k at i; (i + k, i) in row 256 − k at i + k.
            // Diagonal 256 − k the other way round. (Row 0 is diagonal 0; row 128 holds
            // both directions of diagonal 128.)
            let nk = (MAX_LEVELS - k) % MAX_LEVELS;
            match row_nk {
                Some(row_nk) => {
                    if k < m {
                        diagonal(table, &samples, kappa, m, k, l_ref, |i, f, b| {
                            put(row_k, i, i, i + k, f);
                            put(row_nk, i + k, i + k, i, b);
                        });
                    }
                    if nk < m {
                        diagonal(table, &samples, kappa, m, nk, l_ref, |i, f, b| {
                            put(row_nk, i, i, i + nk, f);
                            put(row_k, i + nk, i + nk, i, b);
                        });
                    }
                }
                None if k < m => diagonal(table, &samples, kappa, m, k, l_ref, |i, f, b| {
                    put(row_k, i, i, i + k, f);
                    if k != 0 {
                        put(row_k, i + k, i + k, i, b);
                    }
                }),
                None => {}
            }
        });
        PreIntegrated2d {
            m,
            l_ref,
            entries: Vec::new(),
            inv_alpha: Vec::new(),
            levels: Some(lv),
            clear_iv: clear.intervals(),
            clear,
        }
    }
    /// Add the level-pair table that [`Self::level_table`] reads (`m` ≤ [`MAX_LEVELS`]).
    pub fn with_levels(mut self) -> Self {
        let m = self.m;
        assert!(m <= MAX_LEVELS, "{m} levels");
        let mut lv: Box<[[f32; 4]; PAIRS]> = vec![[0.0f32; 4]; PAIRS].into_boxed_slice().try_into().expect("PAIRS entries");
        for i in 0..m {
            for j in 0..m {
                lv[pair(i as u8, j as u8)] = level_entry(self.entries[i * m + j], self.inv_alpha[i * m + j]);
            }
        }
        self.levels = Some(lv);
        self
    }
    pub fn bytes(&self) -> usize {
        self.entries.len() * 20
    }
    #[inline]
    fn scale(c: [f64; 3], tau: f64, inv_a: f64, r: f64) -> [f64; 4] {
        // α = 1 − exp(−τ·l/L); colour scaled by α / α_ref (by l / L where α_ref = 0).
        if tau == 0.0 {
            return [c[0] * r, c[1] * r, c[2] * r, 0.0];
        }
        let a = -(-tau * r).exp_m1();
        let k = if inv_a > 0.0 { a * inv_a } else { r };
        [c[0] * k, c[1] * k, c[2] * k, a]
    }
    /// At exactly the grid levels `i = s_f·(m − 1)`, `j = s_b·(m − 1)` (rounded), scaled to `l`.
    #[inline]
    pub fn segment_at_levels(&self, s_f: f32, s_b: f32, l: f64) -> [f64; 4] {
        assert!(
            !self.entries.is_empty(),
            "segment_at_levels needs the row-major table (PreIntegrated2d::new)"
        );
        let (i, j) = (level_of(s_f, self.m), level_of(s_b, self.m));
        let e = self.entries[i * self.m + j];
        Self::scale(
            [e[0] as f64, e[1] as f64, e[2] as f64],
            e[3] as f64,
            self.inv_alpha[i * self.m + j] as f64,
            l / self.l_ref,
        )
    }
    /// The scalar ranges between the table's levels that the TF leaves clear.
    pub fn clear_ranges(&self) -> &ClearRanges {
        &self.clear
    }
    /// The level-pair table, once [`Self::with_levels`] made it.
    #[inline]
    pub fn level_table(&self) -> Option<LevelEntries<'_>> {
        self.levels.as_ref().map(|lv| LevelEntries {
            lv,
            clear: self.clear.bytes(),
            intervals: self.clear_iv,
            m: self.m,
            inv_l_ref: (1.0 / self.l_ref) as f32,
            code_to_depth: crate::tf::levels::LENGTH_CODE_SCALE * (1.0 / self.l_ref) as f32,
        })
    }
    /// Bilinear read at `(s_f, s_b)`, scaled to length `l`: premultiplied RGB and opacity.
    pub fn segment(&self, s_f: f32, s_b: f32, l: f64) -> [f64; 4] {
        assert!(
            !self.entries.is_empty(),
            "a bilinear read needs the row-major table (PreIntegrated2d::new)"
        );
        let m1 = (self.m - 1) as f32;
        let (x, y) = (s_f.clamp(0.0, 1.0) * m1, s_b.clamp(0.0, 1.0) * m1);
        let (i, j) = ((x as usize).min(self.m - 2), (y as usize).min(self.m - 2));
        let (wx, wy) = (x - i as f32, y - j as f32);
        let at = |a: usize, b: usize| self.entries[a * self.m + b];
        let mut v = [0.0f64; 4];
        for (c, vc) in v.iter_mut().enumerate() {
            let top = at(i, j)[c] * (1.0 - wy) + at(i, j + 1)[c] * wy;
            let bot = at(i + 1, j)[c] * (1.0 - wy) + at(i + 1, j + 1)[c] * wy;
            *vc = (top * (1.0 - wx) + bot * wx) as f64;
        }
        Self::scale([v[0], v[1], v[2]], v[3], inv_alpha(v[3]), l / self.l_ref)
    }
}

/// [`PreIntegrated2d`]'s level-pair table, read entry by entry (a caller may fetch the
/// entries of several segments before it scales them, so that their reads overlap).
#[derive(Clone, Copy)]
pub struct LevelEntries<'a> {
    lv: &'a [[f32; 4]; PAIRS],
    clear: &'a [i32; MAX_LEVELS],
    /// The clear ranges as a few intervals of levels, where they are that few.
    pub intervals: Option<ClearIntervals>,
    pub m: usize,
    /// `1 / L`: a segment of length `l` has the optical depth `τ_L · l / L`.
    pub inv_l_ref: f32,
    /// [`crate::tf::levels::LENGTH_CODE_SCALE`] / L: a [`crate::tf::levels::length_code`]'s
    /// [`crate::tf::levels::length_bits`] times this is its length over `L`.
    pub code_to_depth: f32,
}

impl LevelEntries<'_> {
    /// The entry of the level pair `(i, j)`: the colour per unit opacity `C_L / α_L` and `τ_L`.
    #[inline(always)]
    pub fn entry(&self, i: u8, j: u8) -> [f32; 4] {
        self.lv[pair(i, j)]
    }
    /// Every entry, at its [`pair`] index.
    #[inline(always)]
    pub fn entries(&self) -> &[[f32; 4]; PAIRS] {
        self.lv
    }
    /// Whether the TF leaves the level pair's scalar range clear: its entry is zero, and a
    /// segment there changes nothing (two reads of a table that stays in the L1 cache, made
    /// before the entry's, which does not).
    #[inline(always)]
    pub fn clear(&self, i: u8, j: u8) -> bool {
        clear_bytes(self.clear, i, j)
    }
    /// The level of a scalar on the levels.
    #[inline(always)]
    pub fn level(&self, s: f32) -> u8 {
        level_of(s, self.m) as u8
    }
    /// The transmittance `exp(−τ_L · l / L)` of a segment of length `l` with entry `e`; its
    /// opacity is one minus that, its colour `C_L / α_L` times the opacity.
    #[inline(always)]
    pub fn transmittance(&self, e: [f32; 4], l: f32) -> f32 {
        exp_neg(e[3] * (l * self.inv_l_ref))
    }
}

/// Premultiplied colour and transmittance (`v`: red, green, blue, transmittance) and optical
/// depth of a stretch of substeps (the depth summed, so an entry needs no logarithm of the
/// transmittance).
#[derive(Clone, Copy)]
struct Piece {
    v: [f64; 4],
    tau: f64,
}

impl Piece {
    const CLEAR: Piece = Piece {
        v: [0.0, 0.0, 0.0, 1.0],
        tau: 0.0,
    };
    /// A piece of colour `rgb` and opacity `a` (optical depth `tau`).
    #[inline]
    fn new(rgb: [f64; 3], a: f64, tau: f64) -> Piece {
        Piece {
            v: [rgb[0] * a, rgb[1] * a, rgb[2] * a, 1.0 - a],
            tau,
        }
    }
    /// `self` in front of `back`: colour `c + t · c_back`, transmittance `t · t_back` (one
    /// operation on the four lanes: the transmittance's lane adds zero).
    #[inline(always)]
    fn over(self, back: Piece) -> Piece {
        let front = [self.v[0], self.v[1], self.v[2], 0.0];
        let t = self.v[3];
        Piece {
            v: std::array::from_fn(|i| front[i] + t * back.v[i]),
            tau: self.tau + back.tau,
        }
    }
    #[inline]
    fn t(self) -> f64 {
        self.v[3]
    }
    fn entry(self) -> [f32; 4] {
        [self.v[0] as f32, self.v[1] as f32, self.v[2] as f32, self.tau as f32]
    }
}

/// The substeps per table cell of diagonal `k ≥ 1` (see [`PreIntegrated2d::new`]): enough that
/// none has an optical depth above [`MAX_OPTICAL_DEPTH`] at the TF's largest extinction
/// `kappa`, for a segment of length `l`.
///
/// Above [`EXACT_CELL_SUBSTEPS`] the count is rounded up to a power of two and capped at
/// [`MAX_CELL_SUBSTEPS`]: an extreme density would otherwise cache `(m − 1) · r` samples for
/// each of up to `m` distinct `r` (gigabytes at `density_scale` 1e6). The cap keeps well over
/// sixty substeps per entry of a 4096-entry TF table in each cell, so a substep's alpha
/// still follows the table; the rounding leaves a few distinct counts, so the cache stays
/// below `(m − 1) · (EXACT_CELL_SUBSTEPS · H(m) + 2 · MAX_CELL_SUBSTEPS)` samples (~25 MB).
fn substeps(kappa: f64, l: f64, k: usize) -> usize {
    let r = ((kappa * l / (MAX_OPTICAL_DEPTH * k as f64)).ceil().max(1.0) as usize).min((MAX_SUBSTEPS as usize / k).max(1));
    if r <= EXACT_CELL_SUBSTEPS {
        r
    } else {
        r.next_power_of_two().min(MAX_CELL_SUBSTEPS)
    }
}

/// Substeps per table cell kept exactly as the optical-depth bound asks (see [`substeps`]).
const EXACT_CELL_SUBSTEPS: usize = 256;
/// The most substeps per table cell (see [`substeps`]).
const MAX_CELL_SUBSTEPS: usize = 1024;

/// The TF table's samples at the midpoints of the substeps of every diagonal (`r` per cell of
/// `m` levels, for each `r` the diagonals `1 .. m` have): diagonals of one `r` share them.
struct SubstepSamples(Vec<(usize, Vec<[f32; 4]>)>);

impl SubstepSamples {
    fn new(table: &TfTable, kappa: f64, m: usize, l: f64) -> Self {
        let mut rs: Vec<usize> = if l > 0.0 && kappa > 0.0 {
            (1..m).map(|k| substeps(kappa, l, k)).collect()
        } else {
            Vec::new()
        };
        rs.sort_unstable();
        rs.dedup();
        SubstepSamples(
            rs.into_par_iter()
                .map(|r| {
                    let g_len = (m - 1) * r;
                    (
                        r,
                        (0..g_len).map(|g| table.sample(((g as f64 + 0.5) / g_len as f64) as f32)).collect(),
                    )
                })
                .collect(),
        )
    }
    fn get(&self, r: usize) -> &[[f32; 4]] {
        let i = self
            .0
            .binary_search_by_key(&r, |e| e.0)
            .expect("samples for every diagonal's substeps");
        &self.0[i].1
    }
}

/// The entries `(i, i + k)` and `(i + k, i)` of the 2D table (see [`PreIntegrated2d::new`]):
/// `emit(i, front_to_back, back_to_front)` for each `i < m − k`, in order; none where every
/// entry is transparent (`l` or `kappa` zero).
fn diagonal(table: &TfTable, samples: &SubstepSamples, kappa: f64, m: usize, k: usize, l: f64, emit: impl FnMut(usize, Piece, Piece)) {
    #[cfg(target_arch = "x86_64")]
    if crate::lanes::avx2() {
        // SAFETY: the CPU has AVX2.
        return unsafe { diagonal_avx2(table, samples, kappa, m, k, l, emit) };
    }
    diagonal_any(table, samples, kappa, m, k, l, emit)
}

/// [`diagonal`] compiled for AVX2 (a piece's four lanes in one vector): the same operations.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn diagonal_avx2(table: &TfTable, samples: &SubstepSamples, kappa: f64, m: usize, k: usize, l: f64, emit: impl FnMut(usize, Piece, Piece)) {
    diagonal_any(table, samples, kappa, m, k, l, emit)
}

#[inline(always)]
fn diagonal_any(
    table: &TfTable,
    samples: &SubstepSamples,
    kappa: f64,
    m: usize,
    k: usize,
    l: f64,
    mut emit: impl FnMut(usize, Piece, Piece),
) {
    let density = table.density_scale as f64;
    let m1 = m - 1;
    if l <= 0.0 || kappa <= 0.0 {
        return; // every entry transparent: the zeros already there
    }
    if k == 0 {
        // A constant segment: the substeps' composite in closed form.
        for i in 0..m {
            let v = table.sample(i as f32 / m1 as f32);
            let tau = v[3] as f64 * density * l;
            let a = -(-tau).exp_m1();
            let p = Piece::new([v[0] as f64, v[1] as f64, v[2] as f64], a, tau);
            emit(i, p, p);
        }
        return;
    }
    let r = substeps(kappa, l, k);
    let g_len = m1 * r;
    let dl = l / (k * r) as f64;
    let v = samples.get(r);
    assert_eq!(v.len(), g_len);
    let x: Vec<Piece> = v
        .iter()
        .map(|v| {
            let tau = v[3] as f64 * density * dl;
            let a = one_minus_exp_neg(tau);
            Piece::new([v[0] as f64, v[1] as f64, v[2] as f64], a, tau)
        })
        .collect();
    // Blocks of the window's length w: entry i's window starts at a = i·r, so block A holds
    // the starts of entries A·k .. A·k + k (at offsets j·r), and a window is the suffix of
    // its block from a and the prefix of the next block up to a + w − 1. Per block: its
    // suffix composites (both ways), then the next block's prefix composites as they grow.
    let w = k * r;
    let (mut suf, mut rsuf) = (vec![Piece::CLEAR; w], vec![Piece::CLEAR; w]);
    for (block, start) in (0..g_len).step_by(w).enumerate() {
        let first = block * k;
        if first >= m - k {
            break;
        }
        let end = (start + w).min(g_len);
        let n = end - start;
        suf[n - 1] = x[end - 1];
        rsuf[n - 1] = x[end - 1];
        for o in (0..n - 1).rev() {
            suf[o] = x[start + o].over(suf[o + 1]);
            rsuf[o] = rsuf[o + 1].over(x[start + o]);
        }
        emit(first, suf[0], rsuf[0]);
        // The next block's prefix x[end .. end + grown] (front to back and back to front).
        let (mut pre, mut rpre) = (Piece::CLEAR, Piece::CLEAR);
        let mut grown = 0;
        for j in 1..k.min(m - k - first) {
            let o = j * r;
            while grown < o {
                let g = x[end + grown];
                (pre, rpre) = if grown == 0 { (g, g) } else { (pre.over(g), g.over(rpre)) };
                grown += 1;
            }
            emit(first + j, suf[o].over(pre), rpre.over(rsuf[o]));
        }
    }
}

/// A level-pair entry from a row-major one and its `1 / α_ref`: the colour per unit opacity
/// `C_L / α_L` (where `α_L` is (near) 0 the colour is (near) 0 too and is kept as it is) and `τ_L`.
#[inline]
fn level_entry(e: [f32; 4], inv: f32) -> [f32; 4] {
    let k = if inv > 0.0 { inv } else { 1.0 };
    [e[0] * k, e[1] * k, e[2] * k, e[3]]
}

/// `1 − e^(−τ)` for a substep's optical depth `τ ≥ 0`: up to [`MAX_OPTICAL_DEPTH`] (every
/// substep but where the substep count is capped) its Taylor series to `τ⁷` (relative error
/// below 1e-13 there, and no call into the maths library), beyond it `−expm1(−τ)`.
#[inline]
fn one_minus_exp_neg(tau: f64) -> f64 {
    if tau <= MAX_OPTICAL_DEPTH {
        let c = |k: f64| tau * (1.0 / k); // (the reciprocals are constants: no divisions)
        tau * (1.0 - c(2.0) * (1.0 - c(3.0) * (1.0 - c(4.0) * (1.0 - c(5.0) * (1.0 - c(6.0) * (1.0 - c(7.0)))))))
    } else {
        -(-tau).exp_m1()
    }
}

fn inv_alpha(tau: f64) -> f64 {
    let a = -(-tau).exp_m1();
    if a > 1e-9 {
        1.0 / a
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tf::{TfPoint, TieRule, TransferFunction};

    #[test]
    fn one_minus_exp_neg_is_expm1_to_float_rounding() {
        for i in 0..=20_000 {
            let tau = i as f64 * 1e-5; // 0 .. 0.2, across the switch at 0.05
            let want = -(-tau).exp_m1();
            let got = one_minus_exp_neg(tau);
            assert!((got - want).abs() <= 1e-13 * want, "τ = {tau}: {got} vs {want}");
        }
    }

    fn tf() -> TfTable {
        let p = |s: f32, a: f32| TfPoint {
            s,
            rgba: [s, 1.0 - s, 0.5, a],
        };
        TransferFunction::new(vec![p(0.0, 0.0), p(0.3, 0.8), p(0.6, 0.1), p(1.0, 1.0)], 2.0)
            .unwrap()
            .table(97)
            .unwrap()
    }

    #[test]
    fn segment_integral_matches_fine_quadrature() {
        let t = tf();
        let it = IntegralTable::new(&t, |c, d| [c[3] as f64 * d]);
        for &(a, b, l) in &[(0.0f32, 1.0f32, 2.0f64), (0.7, 0.2, 0.5), (0.33, 0.33, 1.5), (0.1, 0.12, 3.0)] {
            let k = 20000;
            let q: f64 = (0..k)
                .map(|i| {
                    let s = a as f64 + (b - a) as f64 * (i as f64 + 0.5) / k as f64;
                    t.sample(s as f32)[3] as f64 * 2.0 * l / k as f64
                })
                .sum();
            let v = it.segment(a, b, l)[0];
            assert!((v - q).abs() < 1e-5 * (1.0 + q), "{a} {b} {l}: {v} vs {q}");
        }
    }

    #[test]
    fn level_means_give_the_running_integrals_segments() {
        let t = tf();
        let plain = IntegralTable::new(&t, |c, d| [c[0] as f64 * c[3] as f64 * d, c[3] as f64]);
        let lv = plain.clone().at_levels(256);
        let q = |i: u32| i as f32 / 255.0;
        // On the levels a length is its length code's (relative error at most 2⁻¹¹).
        let l = coded(1.7);
        assert!(l != 1.7 && (l - 1.7).abs() <= 1.7 / 2048.0, "{l}");
        for (i, j) in [(0, 255), (17, 18), (200, 3), (90, 90), (128, 129), (255, 0)] {
            let (mut c1, mut c2) = (None, None);
            let a = plain.segment_along(q(i), q(j), l, &mut c1);
            let b = lv.segment_along(q(i), q(j), 1.7, &mut c2);
            for c in 0..2 {
                assert!((a[c] - b[c]).abs() <= 1e-6 * (1.0 + a[c].abs()), "{i} {j}: {a:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn preintegrated_table_is_exact_at_the_reference_length_and_for_constant_segments() {
        let t = tf();
        let rm = RangeMaxTable::sparse(t.clone(), TieRule::Smaller);
        let p = PreIntegrated2d::new(&rm, 97, 0.8);
        // The substeps of a diagonal: r per grid cell, enough for the TF's largest extinction.
        let kg = 2.0 * rm.max_alpha(0.0, 1.0) as f64;
        for &(a, b) in &[(0.0f32, 1.0f32), (0.25, 0.5), (0.5, 0.25), (0.5, 0.5), (0.75, 0.0)] {
            let kmax = 2.0 * rm.max_alpha(a, b) as f64;
            let k = ((b - a).abs() * 96.0).round() as f64;
            let r = if k > 0.0 { (kg * 0.8 / (0.05 * k)).ceil().max(1.0) } else { 1.0 };
            let (c, tr) = integrate_segment_cells(&t, a, b, 0.8, if k > 0.0 { kg } else { kmax }, 96.0 * r);
            let v = p.segment(a, b, 0.8);
            assert!(
                (v[3] - (1.0 - tr)).abs() < 1e-5 && (v[0] - c[0]).abs() < 1e-5,
                "{a} {b}: {v:?} vs {c:?} {tr}"
            );
            // And close to the finest integration.
            let (c, tr) = integrate_segment(&t, a, b, 0.8, kmax);
            assert!(
                (v[3] - (1.0 - tr)).abs() < 2e-3 && (v[0] - c[0]).abs() < 2e-3,
                "{a} {b}: {v:?} vs {c:?}"
            );
        }
        // A constant segment of any length.
        let (c, tr) = integrate_segment(&t, 0.5, 0.5, 3.1, 2.0 * t.sample(0.5)[3] as f64);
        let v = p.segment(0.5, 0.5, 3.1);
        assert!(
            (v[3] - (1.0 - tr)).abs() < 1e-4 && (v[0] - c[0]).abs() < 1e-4,
            "{v:?} vs {c:?} {tr}"
        );
    }

    #[test]
    fn the_level_table_alone_is_the_full_tables_level_table() {
        // A TF clear below 0.3 (clear ranges zero some entries) and one with no clear range.
        let p = |s: f32, a: f32| TfPoint {
            s,
            rgba: [s, 1.0 - s, 0.5, a],
        };
        let clear_low = TransferFunction::new(vec![p(0.0, 0.0), p(0.3, 0.0), p(0.6, 0.9), p(1.0, 0.2)], 2.0).unwrap();
        for t in [tf(), clear_low.table(1024).unwrap()] {
            let rm = RangeMaxTable::sparse(t, TieRule::Smaller);
            for m in [2usize, 17, 200, 256] {
                let full = PreIntegrated2d::new(&rm, m, 0.7).with_levels();
                let alone = PreIntegrated2d::on_levels(&rm, m, 0.7);
                let (a, b) = (full.level_table().unwrap(), alone.level_table().unwrap());
                for (k, (x, y)) in a.entries().iter().zip(b.entries()).enumerate() {
                    assert_eq!(x.map(f32::to_bits), y.map(f32::to_bits), "m {m}: pair index {k}");
                }
                assert_eq!(full.clear_ranges().bytes(), alone.clear_ranges().bytes(), "m {m}");
            }
        }
    }
}
