//! The one ray-cast loop (seed §6.1). For a pixel it writes the original knots of the ray's
//! scalar function between `t_in` and `t_out`:
//!
//! * `Uniform`: knots at `t_in + k·h` (h = step × smallest spacing), trilinear values, plus a
//!   last knot at `t_out`;
//! * `Faces`: knots where the ray crosses the grid's cell faces (the planes through grid
//!   points), plus `t_in` and `t_out`.
//!
//! With `skip_empty`, inside a run of blocks of the min–max grid whose grid points all hold
//! one value only the first and last knot are written: trilinear interpolation is that
//! constant in the whole run, so the dropped knots lie on the segment between the two kept
//! ones and every representation built from the knots is unchanged (a simplified spline
//! within ε of the kept knots is within ε of the dropped ones, since the error is linear in
//! between). Uniform steps walk the grid block by block (a 3D DDA) and leap over whole cubes
//! of such blocks ([`crate::volume::BlockGrid::leap`]), and over cubes of varying blocks,
//! whose steps are all sampled, unless the exact extrema want the ray's span in each block.
//!
//! With a peak tolerance, each local maximum of the knots gets a knot at the field's true
//! peak beside it where that rises more than the tolerance above the sample
//! (`refine_peaks`).
//!
//! The steps of consecutive non-constant blocks are sampled in one run, eight at a time
//! with AVX2 where the CPU has it (bit for bit the scalar loop's values, tested);
//! the exact extrema and the peak search walk the cells a ray crosses with a 3D DDA.

use crate::geom::{Vec3, ViewCamera};
use crate::spline::Knot;
use crate::volume::{Sampler, Volume, BLOCK_CELLS};
use crate::{Error, Result};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sampling {
    /// Uniform steps of `step_vox` voxels (of the smallest spacing).
    Uniform { step_vox: f64 },
    /// Ray–cell-face crossings.
    Faces,
}

impl Sampling {
    pub fn parse(name: &str, step_vox: f64) -> Result<Self> {
        let s = match name {
            "uniform" => Sampling::Uniform { step_vox },
            "faces" => Sampling::Faces,
            _ => {
                return Err(Error::InvalidParameter(format!(
                    "unknown sampling '{name}' (expected uniform or faces)"
                )))
            }
        };
        s.check()?;
        Ok(s)
    }
    pub fn check(&self) -> Result<()> {
        if let Sampling::Uniform { step_vox } = *self {
            if !(step_vox.is_finite() && (0.01..=16.0).contains(&step_vox)) {
                return Err(Error::InvalidParameter(format!("step {step_vox} voxel must be in [0.01, 16]")));
            }
        }
        Ok(())
    }
    pub fn name(&self) -> &'static str {
        match self {
            Sampling::Uniform { .. } => "uniform",
            Sampling::Faces => "faces",
        }
    }
}

struct Ray {
    o: Vec3,
    d: Vec3,
    /// 1 / d per axis (±inf where d = 0).
    inv: Vec3,
}

impl Ray {
    #[inline]
    fn at(&self, t: f64) -> [f32; 3] {
        [
            (self.o[0] + t * self.d[0]) as f32,
            (self.o[1] + t * self.d[1]) as f32,
            (self.o[2] + t * self.d[2]) as f32,
        ]
    }
    /// Where the ray leaves block `b` (in voxel coordinates), as t.
    #[inline]
    fn block_exit(&self, b: [usize; 3], dims: [usize; 3]) -> f64 {
        let mut t = f64::INFINITY;
        for a in 0..3 {
            let d = self.d[a];
            if d > 0.0 {
                let hi = ((b[a] + 1) * BLOCK_CELLS).min(dims[a].max(2) - 1) as f64;
                t = t.min((hi - self.o[a]) * self.inv[a]);
            } else if d < 0.0 {
                let lo = (b[a] * BLOCK_CELLS) as f64;
                t = t.min((lo - self.o[a]) * self.inv[a]);
            }
        }
        t
    }
}

fn pixel_ray(vol: &Volume, cam: &ViewCamera, ix: usize, iy: usize) -> Option<(Ray, f64, f64)> {
    let (t_in, t_out) = cam.ray_interval(ix, iy)?;
    let o = cam.ray_origin(ix, iy);
    let sp = vol.vbox.spacing;
    let dir = cam.direction;
    let d = [dir[0] / sp[0], dir[1] / sp[1], dir[2] / sp[2]];
    let ray = Ray {
        o: [o[0] / sp[0], o[1] / sp[1], o[2] / sp[2]],
        d,
        inv: [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]],
    };
    Some((ray, t_in, t_out))
}

/// Exact `(min, max)` of the trilinear scalar along pixel `(ix, iy)`'s ray, or
/// `(+inf, -inf)` when it misses. Walks the cells the ray crosses; inside a cell the scalar
/// is a cubic in `t`, whose extrema are at the cell faces or at the roots of its derivative.
/// Constant blocks of the min–max grid are answered by their value. This is what the MM-PRI
/// stores: the maximum of a trilinear field sits at voxel corners and kinks that uniform
/// steps miss by a first-order error (seed §7.1: "the function extrema ... lie on knot
/// locations" holds for the linear-cell model, not for trilinear cells).
///
/// `known` is a range already reached on the ray (e.g. the knots'): blocks and cells whose
/// grid values lie inside it cannot widen it (trilinear values stay within the corner values)
/// and are skipped, which leaves only a few cells to solve.
pub fn exact_min_max(vol: &Volume, cam: &ViewCamera, ix: usize, iy: usize, known: [f32; 2]) -> [f32; 2] {
    let mut mm = known;
    let Some((ray, t_in, t_out)) = pixel_ray(vol, cam, ix, iy) else {
        return mm;
    };
    let dims = vol.dims();
    let grid = vol.grid();
    let upd = |mm: &mut [f32; 2], v: f32| {
        mm[0] = mm[0].min(v);
        mm[1] = mm[1].max(v);
    };
    let ncell = [dims[0].max(2) - 1, dims[1].max(2) - 1, dims[2].max(2) - 1];
    let eps_t = 1e-9 * (t_out - t_in).max(1.0);
    upd(&mut mm, vol.sample(ray.at(t_in)));
    upd(&mut mm, vol.sample(ray.at(t_out)));
    let mut t = t_in;
    while t < t_out - eps_t {
        let (c, t_exit) = cell_after(&ray, t, eps_t, ncell, t_out);
        let b = [c[0] / BLOCK_CELLS, c[1] / BLOCK_CELLS, c[2] / BLOCK_CELLS];
        let fb = grid.flat(b);
        if grid.constant[fb] || (grid.min[fb] >= mm[0] && grid.max[fb] <= mm[1]) {
            if grid.constant[fb] {
                upd(&mut mm, grid.min[fb]);
            }
            let te = ray.block_exit(b, dims).min(t_out);
            t = if te > t + eps_t { te } else { t_exit.max(t + eps_t * 8.0) };
            continue;
        }
        let t1 = t_exit.max(t + eps_t * 8.0).min(t_out);
        if cell_extrema(vol, &ray, c, t, t1, &mut mm) {
            upd(&mut mm, vol.sample(ray.at(t1)));
        }
        t = t1;
    }
    mm
}

/// The grid values at the corners of cell `c`, `c000, c100, c010, c001, c110, c101, c011, c111`.
#[inline]
fn cell_corners(vol: &Volume, c: [usize; 3]) -> [f64; 8] {
    let g = |x: usize, y: usize, z: usize| vol.at(c[0] + x, c[1] + y, c[2] + z) as f64;
    [
        g(0, 0, 0),
        g(1, 0, 0),
        g(0, 1, 0),
        g(0, 0, 1),
        g(1, 1, 0),
        g(1, 0, 1),
        g(0, 1, 1),
        g(1, 1, 1),
    ]
}

/// The interior critical points `(t, value)` of the trilinear scalar along the ray in cell
/// `c` on `(t0, t1)` (NaN where there is none), and the scalar as a cubic in `τ = t − t0`
/// there (`f0 + f1 τ + f2 τ² + f3 τ³`: its value at the cell's far face too, without
/// sampling the grid again).
fn cell_critical_points(ray: &Ray, c: [usize; 3], corners: &[f64; 8], t0: f64, t1: f64) -> ([(f64, f64); 2], [f64; 4]) {
    let none = [(f64::NAN, f64::NAN); 2];
    let [c000, c100, c010, c001, c110, c101, c011, c111] = *corners;
    let a1 = c100 - c000;
    let a2 = c010 - c000;
    let a3 = c001 - c000;
    let a4 = c110 - c100 - c010 + c000;
    let a5 = c101 - c100 - c001 + c000;
    let a6 = c011 - c010 - c001 + c000;
    let a7 = c111 - c110 - c101 - c011 + c100 + c010 + c001 - c000;
    // Local coordinates u = pu + du·τ (τ = t - t0); f(τ) = f0 + f1 τ + f2 τ² + f3 τ³, whose
    // f1 is the gradient at p along d and f2, f3 the mixed terms.
    let [pu, pv, pw] = [
        ray.o[0] + t0 * ray.d[0] - c[0] as f64,
        ray.o[1] + t0 * ray.d[1] - c[1] as f64,
        ray.o[2] + t0 * ray.d[2] - c[2] as f64,
    ];
    let [du, dv, dw] = ray.d;
    let (b4, b5, b6) = (a4 + a7 * pw, a5 + a7 * pv, a6 + a7 * pu);
    let fu = a1 + a4 * pv + b5 * pw;
    let fv = a2 + b4 * pu + a6 * pw;
    let fw = a3 + a5 * pu + b6 * pv;
    let f = [
        c000 + pu * (a1 + pv * b4 + a5 * pw) + pv * (a2 + a6 * pw) + a3 * pw,
        fu * du + fv * dv + fw * dw,
        du * dv * b4 + du * dw * b5 + dv * dw * b6,
        a7 * du * dv * dw,
    ];
    if a4 == 0.0 && a5 == 0.0 && a6 == 0.0 && a7 == 0.0 {
        return (none, f); // linear in the cell: extrema at the faces
    }
    // f' = 3 f3 τ² + 2 f2 τ + f1.
    let (qa, qb, qc) = (3.0 * f[3], 2.0 * f[2], f[1]);
    let len = t1 - t0;
    let mut roots = [f64::NAN; 2];
    if qa.abs() < 1e-14 {
        if qb.abs() > 1e-14 {
            roots[0] = -qc / qb;
        }
    } else {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            let q = -0.5 * (qb + qb.signum() * sq);
            roots[0] = q / qa;
            if q != 0.0 {
                roots[1] = qc / q;
            }
        }
    }
    let mut out = none;
    for (o, r) in out.iter_mut().zip(roots) {
        if r > 0.0 && r < len {
            *o = (t0 + r, cubic(&f, r));
        }
    }
    (out, f)
}

/// The cubic `f0 + f1 τ + f2 τ² + f3 τ³` at `τ`.
#[inline(always)]
fn cubic(f: &[f64; 4], r: f64) -> f64 {
    f[0] + r * (f[1] + r * (f[2] + r * f[3]))
}

/// Widen `mm` by the interior extrema of the trilinear cubic in cell `c` on `[t0, t1]`.
/// False when the cell's corners lie within `mm`, so nothing in the cell can widen it.
fn cell_extrema(vol: &Volume, ray: &Ray, c: [usize; 3], t0: f64, t1: f64, mm: &mut [f32; 2]) -> bool {
    let corners = cell_corners(vol, c);
    let lo = corners.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = corners.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if lo >= mm[0] as f64 && hi <= mm[1] as f64 {
        return false; // cannot widen the range
    }
    for (t, v) in cell_critical_points(ray, c, &corners, t0, t1).0 {
        if t.is_finite() {
            mm[0] = mm[0].min(v as f32);
            mm[1] = mm[1].max(v as f32);
        }
    }
    true
}

/// The highest point of the trilinear scalar on `(ta, tb)` if it is above `floor`: at an
/// interior critical point of a cell's cubic or at a cell face (the scalar has a kink there).
/// Cells whose corners all lie at or below `floor` are passed over.
fn peak_between(vol: &Volume, ray: &Ray, ta: f64, tb: f64, eps_t: f64, floor: f64) -> Option<(f64, f64)> {
    let sm = vol.sampler();
    let mut best: Option<(f64, f64)> = None;
    let mut take = |t: f64, v: f64| {
        if v > best.map_or(floor, |b| b.1) {
            best = Some((t, v));
        }
    };
    for_cells(ray, ta, tb, eps_t, vol.ncell(), |c, t, te| {
        let (k, _, hi) = sm.corners_range(c);
        if hi as f64 > floor {
            let (points, f) = cell_critical_points(ray, c, &k.map(f64::from), t, te);
            for (tc, v) in points {
                if tc.is_finite() {
                    take(tc, v);
                }
            }
            if te < tb - eps_t {
                take(te, cubic(&f, te - t));
            }
        }
        true
    });
    best
}

/// Per interval `[i, i + 1]` of the knots, the top of a "tent" on it whose flanks continue
/// the secants just outside: rising from knot `i` with the slope into it, falling into
/// `i + 1` with the slope out of it (the shape of a trilinear kink, and above a concave
/// bump). Where a local maximum `k` of the knots sits beside an interval whose tent rises
/// more than the tolerance above it, the field may peak there unseen: a cheap screen before
/// the cells are solved. `slope` and `top` are resized (`top[i]` for `i < n - 1`). One
/// pass over all intervals without branches, so that it runs in vector lanes.
fn tent_tops(kn: &[Knot], slope: &mut Vec<f32>, top: &mut Vec<f32>, avx2: bool) {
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
unsafe fn tent_tops_avx2(kn: &[Knot], slope: &mut Vec<f32>, top: &mut Vec<f32>) {
    tent_tops_in(kn, slope, top);
}

#[inline(always)]
fn tent_tops_in(kn: &[Knot], slope: &mut Vec<f32>, top: &mut Vec<f32>) {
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
fn refine_peaks(vol: &Volume, ray: &Ray, eps_t: f64, tol: f32, out: &mut Vec<Knot>, scratch: &mut PeakScratch) {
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
        // A plateau (a constant run) starts here: look only before it.
        let b = if k + 1 < n && out[k + 1].s < s { k + 1 } else { k };
        let a = k.saturating_sub(1);
        if a == b {
            continue;
        }
        // Search only the side(s) where the peak may rise above the sample.
        let top = s == top_max;
        let rise = (a < k && (top || tops[a] - s > tol), b > k && (top || tops[k] - s > tol));
        let (a, b) = match rise {
            (false, false) => continue,
            (true, false) => (a, k),
            (false, true) => (k, b),
            (true, true) => (a, b),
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

/// The local maxima of the knots' values, written to `cand` (resized to the knots' length),
/// their number returned: rising into `k` (or `k` first) and not rising after it (or `k`
/// last; the interior ones by [`crate::spline::interior_extrema`]).
fn local_maxima(kn: &[Knot], cand: &mut Vec<u32>, avx2: bool) -> usize {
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
    cand: Vec<u32>,
    slope: Vec<f32>,
    top: Vec<f32>,
    peaks: Vec<(u32, Knot)>,
}

/// A stretch `[t0, t1]` of a ray inside one non-constant block of the min–max grid.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BlockSpan {
    t0: f64,
    t1: f64,
    block: u32,
}

/// Reusable buffers of one thread's casts.
#[derive(Debug, Default)]
pub(crate) struct CastScratch {
    spans: Vec<BlockSpan>,
    peaks: PeakScratch,
}

/// The cell containing the ray just after `t` and the t where the ray leaves it.
#[inline]
fn cell_after(ray: &Ray, t: f64, eps_t: f64, ncell: [usize; 3], t_end: f64) -> ([usize; 3], f64) {
    let tm = t + eps_t * 4.0;
    let mut c = [0usize; 3];
    let mut t_exit = t_end;
    for a in 0..3 {
        let p = ray.o[a] + tm * ray.d[a];
        let ci = (p.max(0.0) as usize).min(ncell[a] - 1);
        c[a] = ci;
        let d = ray.d[a];
        if d > 1e-15 {
            t_exit = t_exit.min(((ci + 1) as f64 - ray.o[a]) * ray.inv[a]);
        } else if d < -1e-15 {
            t_exit = t_exit.min((ci as f64 - ray.o[a]) * ray.inv[a]);
        }
    }
    (c, t_exit)
}

/// The cells the ray crosses on `[t0, t1]`, front to back, each with the stretch `(ta, tb)`
/// of the ray inside it (a 3D DDA over the grid's cells; stretches shorter than a few
/// `eps_t`, where the ray passes an edge or corner, are left out: their values are the
/// neighbours' face values). `f` returns false to stop.
#[inline(always)]
fn for_cells(ray: &Ray, t0: f64, t1: f64, eps_t: f64, ncell: [usize; 3], mut f: impl FnMut([usize; 3], f64, f64) -> bool) {
    if t0 >= t1 - eps_t {
        return;
    }
    let (mut c, _) = cell_after(ray, t0, eps_t, ncell, t1);
    // Per axis, where the ray leaves the cell (the plane's t, not stepped: no drift).
    let exit = |a: usize, ca: usize| -> f64 {
        let d = ray.d[a];
        if d > 1e-15 {
            ((ca + 1) as f64 - ray.o[a]) * ray.inv[a]
        } else if d < -1e-15 {
            (ca as f64 - ray.o[a]) * ray.inv[a]
        } else {
            f64::INFINITY
        }
    };
    let mut next = [exit(0, c[0]), exit(1, c[1]), exit(2, c[2])];
    let mut t = t0;
    loop {
        let ax = first_min3(&next);
        let last = next[ax] >= t1 - eps_t;
        let te = if last { t1 } else { next[ax] };
        if te > t + 8.0 * eps_t && !f(c, t, te) {
            return;
        }
        if last {
            return;
        }
        t = t.max(te);
        // Step into the next cell along `ax`; leaving the grid ends the walk.
        if !step_index(&mut c[ax], ray.d[ax] > 0.0, ncell[ax]) {
            return;
        }
        next[ax] = exit(ax, c[ax]);
    }
}

/// The index of the smallest of three (the first of equal ones), by conditional moves: which
/// axis a diagonal ray crosses next follows no pattern a branch predictor could learn.
#[inline(always)]
fn first_min3(v: &[f64; 3]) -> usize {
    let a = (v[1] < v[0]) as usize;
    let m = if v[1] < v[0] { v[1] } else { v[0] };
    if v[2] < m {
        2
    } else {
        a
    }
}

/// Move index `i` one up (or down) in `0..n`; false where that leaves the range.
#[inline(always)]
fn step_index(i: &mut usize, up: bool, n: usize) -> bool {
    if up {
        if *i + 1 >= n {
            return false;
        }
        *i += 1;
    } else {
        if *i == 0 {
            return false;
        }
        *i -= 1;
    }
    true
}

/// Widen `mm` by the trilinear scalar's extrema on `[t0, t1]`, cell by cell. Values in a cell
/// (its faces too) stay within its corners' range, so only the cells whose corners reach
/// outside `mm` are solved.
fn walk_cells(vol: &Volume, ray: &Ray, t0: f64, t1: f64, eps_t: f64, mm: &mut [f32; 2]) {
    let sm = vol.sampler();
    for_cells(ray, t0, t1, eps_t, vol.ncell(), |c, ta, tb| {
        let (k, lo, hi) = sm.corners_range(c);
        if lo < mm[0] || hi > mm[1] {
            let (points, f) = cell_critical_points(ray, c, &k.map(f64::from), ta, tb);
            for (t, v) in points {
                if t.is_finite() {
                    mm[0] = mm[0].min(v as f32);
                    mm[1] = mm[1].max(v as f32);
                }
            }
            let v = cubic(&f, tb - ta) as f32;
            mm[0] = mm[0].min(v);
            mm[1] = mm[1].max(v);
        }
        true
    });
}

/// A ray's geometry against the block grid.
struct Walk<'a> {
    ray: &'a Ray,
    ncell: [usize; 3],
    nb: [usize; 3],
    up: [bool; 3],
    moving: [bool; 3],
}

impl<'a> Walk<'a> {
    fn new(ray: &'a Ray, ncell: [usize; 3], nb: [usize; 3]) -> Self {
        let d = ray.d;
        Walk {
            ray,
            ncell,
            nb,
            up: [d[0] > 1e-15, d[1] > 1e-15, d[2] > 1e-15],
            moving: [d[0].abs() > 1e-15, d[1].abs() > 1e-15, d[2].abs() > 1e-15],
        }
    }
    /// Where the ray leaves blocks `lo..=hi` along axis `a`.
    #[inline(always)]
    fn face(&self, a: usize, lo: usize, hi: usize) -> f64 {
        if !self.moving[a] {
            return f64::INFINITY;
        }
        let plane = if self.up[a] {
            ((hi + 1) * BLOCK_CELLS).min(self.ncell[a])
        } else {
            lo * BLOCK_CELLS
        };
        (plane as f64 - self.ray.o[a]) * self.ray.inv[a]
    }
    /// The block at `t`, and per axis the t where the ray leaves it.
    #[inline(always)]
    fn locate(&self, t: f64) -> ([usize; 3], [f64; 3]) {
        let mut b = [0usize; 3];
        let mut next = [f64::INFINITY; 3];
        for a in 0..3 {
            let p = self.ray.o[a] + t * self.ray.d[a];
            b[a] = ((p.max(0.0) * (1.0 / BLOCK_CELLS as f64)) as usize).min(self.nb[a] - 1);
            next[a] = self.face(a, b[a], b[a]);
        }
        (b, next)
    }
}

/// The knots of steps `k0..k1`: at `t = t_in + k·h`, the trilinear value at `ray.at(t)`.
#[inline]
fn sample_steps(sm: &Sampler, ray: &Ray, t_in: f64, h: f64, k0: usize, k1: usize, out: &mut Vec<Knot>) {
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

/// Where a ray's uniform steps lie and which of them one walk samples: `t = t0 + k·h` for
/// `k` in `k0..k_end`, over the stretch `[ta, tb]` of the ray. A cast of the whole volume walks
/// the whole ray ([`Steps::whole`]); a brick's cast walks the ray's part inside the brick,
/// on the same steps, so that the parts of one ray join without a seam ([`Steps::part`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Steps {
    pub t0: f64,
    pub h: f64,
    pub k0: usize,
    pub k_end: usize,
    pub ta: f64,
    pub tb: f64,
    /// The ray goes on before `ta` (after `tb`) in another brick.
    pub open_start: bool,
    pub open_end: bool,
    /// The ray's t tolerance (from its whole length, so that every part uses the same).
    pub eps_t: f64,
}

impl Steps {
    /// Every step of a ray on `[t_in, t_out]`.
    pub fn whole(t_in: f64, t_out: f64, h: f64) -> Self {
        let kmax = ((t_out - t_in) / h + 1e-9).floor() as usize;
        Steps {
            t0: t_in,
            h,
            k0: 0,
            k_end: kmax + 1,
            ta: t_in,
            tb: t_out,
            open_start: false,
            open_end: false,
            eps_t: 1e-9 * (t_out - t_in).max(1.0),
        }
    }
    /// The steps of the ray on `[t_in, t_out]` that lie in `[ta, tb)` (in `[ta, t_out]` where
    /// `tb` is the ray's end). Two bricks that share a face compute its t alike, so each step
    /// falls in exactly one brick.
    pub fn part(t_in: f64, t_out: f64, h: f64, ta: f64, tb: f64) -> Self {
        let w = Steps::whole(t_in, t_out, h);
        let at = |t: f64| (((t - t_in) / h).ceil().max(0.0) as usize).min(w.k_end);
        let open_end = tb < t_out;
        Steps {
            k0: if ta > t_in { at(ta) } else { 0 },
            k_end: if open_end { at(tb) } else { w.k_end },
            ta,
            tb,
            open_start: ta > t_in,
            open_end,
            ..w
        }
    }
    #[inline]
    pub fn t(&self, k: usize) -> f64 {
        self.t0 + k as i64 as f64 * self.h
    }
}

/// Uniform knots `t_in + k·h` (and `t_out`), block by block along the ray (a 3D DDA over the
/// min–max grid). With `skip`, a run of constant blocks of one value keeps only its first
/// and last knot. With `mm`, the ray's stretches in non-constant blocks go to `mm.0` and the
/// values of the constant blocks it crosses widen `mm.1` (for the exact extrema).
fn uniform_blocks(
    vol: &Volume,
    ray: &Ray,
    st: Steps,
    skip: bool,
    out: &mut Vec<Knot>,
    mut mm: Option<(&mut Vec<BlockSpan>, &mut [f32; 2])>,
) {
    let grid = vol.grid();
    let dims = vol.dims();
    let ncell = [dims[0].max(2) - 1, dims[1].max(2) - 1, dims[2].max(2) - 1];
    let nb = grid.blocks;
    // The step grid's origin (`t_in`) and the stretch walked (`t_a..t_b`): the same for the
    // whole ray, a part of it for a brick.
    let (t_in, h, k_end, eps_t) = (st.t0, st.h, st.k_end, st.eps_t);
    let (t_a, t_b) = (st.ta, st.tb);
    let inv_h = 1.0 / h;
    // The knot where the ray enters the brick, unless a step is (all but) there.
    if st.open_start && (st.k0 >= k_end || st.t(st.k0) - t_a > 1e-6 * h) {
        out.push(Knot {
            t: t_a as f32,
            s: vol.sample(ray.at(t_a)),
        });
    }
    let sm = vol.sampler();
    let w = Walk::new(ray, ncell, nb);
    let face = |a: usize, lo: usize, hi: usize| w.face(a, lo, hi);
    let locate = |t: f64| w.locate(t + 4.0 * eps_t);
    // The first step at or after `t` (from step `k` on).
    let step_at = |t: f64, k: usize| (((t - t_in) * inv_h).ceil().max(0.0) as usize).clamp(k, k_end);
    let (mut b, mut next) = locate(t_a.min(0.5 * (t_a + t_b) - 4.0 * eps_t));
    let mut t0 = t_a;
    let mut k = st.k0;
    // The value of the constant run the last knots end, and how many knots it has (1 or 2).
    let mut run: Option<(f32, u8)> = None;
    // The blocks are taken in stretches of one kind: non-constant (`None`) or constant with
    // one value. A stretch's steps are found, and its knots written, when it ends (at `ts`
    // its start and `t_end` its end, steps `k..k_end`): non-constant ones are sampled, and
    // constant ones keep their first and last step (joined to the run before them where it
    // has the same value).
    let close = |kind: Option<f32>,
                 ts: f64,
                 t_end: f64,
                 k: usize,
                 k_end: usize,
                 run: &mut Option<(f32, u8)>,
                 mm: &mut Option<(&mut Vec<BlockSpan>, &mut [f32; 2])>,
                 out: &mut Vec<Knot>| {
        let Some(c) = kind else {
            if k_end > k {
                *run = None;
                sample_steps(&sm, ray, t_in, h, k, k_end, out);
            }
            return;
        };
        if let Some((_, range)) = mm.as_mut() {
            if t_end > ts {
                range[0] = range[0].min(c);
                range[1] = range[1].max(c);
            }
        }
        if k_end > k {
            let tl = (t_in + (k_end - 1) as f64 * h) as f32;
            match *run {
                Some((v, 2)) if v == c => out.last_mut().expect("a run has knots").t = tl,
                Some((v, 1)) if v == c => {
                    out.push(Knot { t: tl, s: c });
                    *run = Some((c, 2));
                }
                _ => {
                    out.push(Knot {
                        t: (t_in + k as f64 * h) as f32,
                        s: c,
                    });
                    if k_end - 1 > k {
                        out.push(Knot { t: tl, s: c });
                        *run = Some((c, 2));
                    } else {
                        *run = Some((c, 1));
                    }
                }
            }
        }
    };
    // The stretch in progress: its kind and start (none before the first block).
    let mut cur: Option<(Option<f32>, f64)> = None;
    loop {
        let fb = grid.flat(b);
        let constant = skip && grid.constant[fb];
        let kind = if constant { Some(grid.min[fb]) } else { None };
        match cur {
            Some((ck, ts)) if ck != kind => {
                let k_end = step_at(t0, k);
                close(ck, ts, t0, k, k_end, &mut run, &mut mm, out);
                k = k_end;
                cur = Some((kind, t0));
            }
            None => cur = Some((kind, t0)),
            _ => {}
        }
        // Inside a cube of blocks of one kind, leap to where the ray leaves it: constant
        // with one value (while skipping them), or not constant (the whole stretch is
        // sampled; not while the exact extrema want each block's span).
        let leap = if grid.constant[fb] == constant && (constant || mm.is_none()) {
            grid.leap[fb] as usize
        } else {
            0
        };
        let ax = first_min3(&next);
        let t_next = if leap > 0 {
            let mut te = f64::INFINITY;
            for a in 0..3 {
                let lo = b[a].saturating_sub(leap);
                let hi = (b[a] + leap).min(nb[a] - 1);
                te = te.min(face(a, lo, hi));
            }
            te
        } else {
            next[ax]
        };
        let last = t_next >= t_b - eps_t;
        let t1 = t_next.min(t_b).max(t0);
        if !constant {
            if let Some((spans, _)) = mm.as_mut() {
                spans.push(BlockSpan { t0, t1, block: fb as u32 });
            }
        }
        if last {
            let (ck, ts) = cur.expect("a stretch is open");
            close(ck, ts, t1, k, k_end, &mut run, &mut mm, out);
            k = k_end;
            cur = None;
            break;
        }
        if leap > 0 {
            (b, next) = locate(t1);
            t0 = t1;
            continue;
        }
        // Step into the next block along `ax`; leaving the grid ends the walk.
        if !step_index(&mut b[ax], w.up[ax], nb[ax]) {
            let (ck, ts) = cur.take().expect("a stretch is open");
            let k_end = step_at(t1, k);
            close(ck, ts, t1, k, k_end, &mut run, &mut mm, out);
            k = k_end;
            break;
        }
        next[ax] = face(ax, b[ax], b[ax]);
        t0 = t1;
    }
    debug_assert!(cur.is_none());
    // Knots the walk did not reach (rounding at the far side of the box).
    if k < k_end {
        if let Some((spans, _)) = mm.as_mut() {
            spans.push(BlockSpan {
                t0,
                t1: t_b,
                block: u32::MAX,
            });
        }
        sample_steps(&sm, ray, t_in, h, k, k_end, out);
    }
    // The last knot at the end of the stretch, unless the last step is (all but) there; where
    // the ray goes on into another brick, also unless that brick's first step is.
    let after_last = k_end <= st.k0 || t_b - st.t(k_end - 1) > 1e-6 * h;
    let before_next = !st.open_end || st.t(k_end) - t_b > 1e-6 * h;
    if after_last && before_next && (t_b as f32) > out.last().map_or(f32::MIN, |k| k.t) {
        out.push(Knot {
            t: t_b as f32,
            s: vol.sample(ray.at(t_b)),
        });
    }
}

/// [`cast_pixel`] and the pixel's MM-PRI value in one walk: the knots' range, widened (with
/// `exact`) to the exact extrema of the trilinear field. Only the ray's stretches in blocks
/// whose range reaches outside the knots' are solved cell by cell; a trilinear value never
/// leaves the range of its cell's (so its block's) grid values.
#[allow(clippy::too_many_arguments)]
pub(crate) fn cast_pixel_mm(
    vol: &Volume,
    cam: &ViewCamera,
    sampling: Sampling,
    skip_empty: bool,
    peak_tol: Option<f32>,
    exact: bool,
    ix: usize,
    iy: usize,
    out: &mut Vec<Knot>,
    scratch: &mut CastScratch,
) -> [f32; 2] {
    let Sampling::Uniform { step_vox } = sampling else {
        cast_pixel_in(vol, cam, sampling, skip_empty, peak_tol, ix, iy, out, &mut scratch.peaks);
        let v = super::mm::min_max(out);
        return if exact && !out.is_empty() {
            exact_min_max(vol, cam, ix, iy, v)
        } else {
            v
        };
    };
    out.clear();
    let Some((ray, t_in, t_out)) = pixel_ray(vol, cam, ix, iy) else {
        return [f32::INFINITY, f32::NEG_INFINITY];
    };
    let h = step_vox * vol.vbox.min_spacing();
    let eps_t = 1e-9 * (t_out - t_in).max(1.0);
    if !exact {
        uniform_blocks(vol, &ray, Steps::whole(t_in, t_out, h), skip_empty, out, None);
        if let Some(tol) = peak_tol {
            refine_peaks(vol, &ray, eps_t, tol, out, &mut scratch.peaks);
        }
        return super::mm::min_max(out);
    }
    scratch.spans.clear();
    let mut consts = [f32::INFINITY, f32::NEG_INFINITY];
    uniform_blocks(
        vol,
        &ray,
        Steps::whole(t_in, t_out, h),
        skip_empty,
        out,
        Some((&mut scratch.spans, &mut consts)),
    );
    if let Some(tol) = peak_tol {
        refine_peaks(vol, &ray, eps_t, tol, out, &mut scratch.peaks);
    }
    let k = super::mm::min_max(out);
    let mut mm = [k[0].min(consts[0]), k[1].max(consts[1])];
    let grid = vol.grid();
    for sp in &scratch.spans {
        let inside = sp.block != u32::MAX && {
            let fb = sp.block as usize;
            grid.min[fb] >= mm[0] && grid.max[fb] <= mm[1]
        };
        if !inside {
            walk_cells(vol, &ray, sp.t0, sp.t1, eps_t, &mut mm);
        }
    }
    mm
}

/// A pixel's ray in voxel coordinates of the whole volume, its interval `[t_in, t_out]` against
/// the volume's box, and the same ray in the coordinates of a brick whose first grid point is
/// `origin` (for [`cast_part`]).
pub(crate) struct PixelRay {
    pub o: Vec3,
    pub d: Vec3,
    pub t_in: f64,
    pub t_out: f64,
}

impl PixelRay {
    pub fn new(cam: &ViewCamera, ix: usize, iy: usize) -> Option<Self> {
        let (t_in, t_out) = cam.ray_interval(ix, iy)?;
        let o = cam.ray_origin(ix, iy);
        let sp = cam.vbox.spacing;
        let dir = cam.direction;
        Some(PixelRay {
            o: [o[0] / sp[0], o[1] / sp[1], o[2] / sp[2]],
            d: [dir[0] / sp[0], dir[1] / sp[1], dir[2] / sp[2]],
            t_in,
            t_out,
        })
    }
    fn local(&self, origin: [usize; 3]) -> Ray {
        let d = self.d;
        Ray {
            o: [
                self.o[0] - origin[0] as f64,
                self.o[1] - origin[1] as f64,
                self.o[2] - origin[2] as f64,
            ],
            d,
            inv: [1.0 / d[0], 1.0 / d[1], 1.0 / d[2]],
        }
    }
}

/// The knots of one ray's part `st` inside a brick (`vol`, whose first grid point is `origin`
/// in the whole volume) into `out` (cleared first), and their MM-PRI range: the same walk as
/// [`cast_pixel_mm`] over the part, with the knots where the ray enters and leaves the brick
/// (unless a step is there), so that every interval between knots lies in one brick (the
/// peak search and the exact extrema need the cells on both sides of it).
#[allow(clippy::too_many_arguments)]
pub(crate) fn cast_part(
    vol: &Volume,
    origin: [usize; 3],
    pr: &PixelRay,
    st: Steps,
    sampling: Sampling,
    skip_empty: bool,
    peak_tol: Option<f32>,
    exact: bool,
    out: &mut Vec<Knot>,
    scratch: &mut CastScratch,
) -> [f32; 2] {
    out.clear();
    let ray = pr.local(origin);
    let eps_t = st.eps_t;
    let mut consts = [f32::INFINITY, f32::NEG_INFINITY];
    if let Sampling::Uniform { .. } = sampling {
        scratch.spans.clear();
        let mm = exact.then_some((&mut scratch.spans, &mut consts));
        uniform_blocks(vol, &ray, st, skip_empty, out, mm);
    } else {
        knots_of(vol, &ray, st.ta, st.tb, sampling, skip_empty, out);
    }
    if let Some(tol) = peak_tol {
        refine_peaks(vol, &ray, eps_t, tol, out, &mut scratch.peaks);
    }
    let k = super::mm::min_max(out);
    let mut mm = [k[0].min(consts[0]), k[1].max(consts[1])];
    if exact && !out.is_empty() {
        if let Sampling::Uniform { .. } = sampling {
            let grid = vol.grid();
            for sp in &scratch.spans {
                let inside = sp.block != u32::MAX && {
                    let fb = sp.block as usize;
                    grid.min[fb] >= mm[0] && grid.max[fb] <= mm[1]
                };
                if !inside {
                    walk_cells(vol, &ray, sp.t0, sp.t1, eps_t, &mut mm);
                }
            }
        } else {
            walk_cells(vol, &ray, st.ta, st.tb, eps_t, &mut mm);
        }
    }
    mm
}

/// Cast pixel `(ix, iy)` and write its original knots into `out` (cleared first; left empty
/// when the ray misses the volume). `peak_tol`: add the true peaks beside the samples' local
/// maxima that rise more than it above them (the build uses ε; `None` for the samples only).
#[allow(clippy::too_many_arguments)]
pub fn cast_pixel(
    vol: &Volume,
    cam: &ViewCamera,
    sampling: Sampling,
    skip_empty: bool,
    peak_tol: Option<f32>,
    ix: usize,
    iy: usize,
    out: &mut Vec<Knot>,
) {
    cast_pixel_in(vol, cam, sampling, skip_empty, peak_tol, ix, iy, out, &mut PeakScratch::default());
}

/// [`cast_pixel`] with reusable buffers (a cast loop's, so that no pixel allocates).
#[allow(clippy::too_many_arguments)]
fn cast_pixel_in(
    vol: &Volume,
    cam: &ViewCamera,
    sampling: Sampling,
    skip_empty: bool,
    peak_tol: Option<f32>,
    ix: usize,
    iy: usize,
    out: &mut Vec<Knot>,
    peaks: &mut PeakScratch,
) {
    out.clear();
    let Some((ray, t_in, t_out)) = pixel_ray(vol, cam, ix, iy) else {
        return;
    };
    knots_of(vol, &ray, t_in, t_out, sampling, skip_empty, out);
    if let Some(tol) = peak_tol {
        let eps_t = 1e-9 * (t_out - t_in).max(1.0);
        refine_peaks(vol, &ray, eps_t, tol, out, peaks);
    }
}

/// The knots of one ray by `sampling` (before any peak refinement).
fn knots_of(vol: &Volume, ray: &Ray, t_in: f64, t_out: f64, sampling: Sampling, skip_empty: bool, out: &mut Vec<Knot>) {
    let grid = vol.grid();
    let dims = vol.dims();
    match sampling {
        Sampling::Uniform { step_vox } => {
            let h = step_vox * vol.vbox.min_spacing();
            uniform_blocks(vol, ray, Steps::whole(t_in, t_out, h), skip_empty, out, None);
        }
        Sampling::Faces => {
            // Next plane crossing per axis and the t between crossings.
            let mut next = [f64::INFINITY; 3];
            let mut dt = [f64::INFINITY; 3];
            let p_in = [ray.o[0] + t_in * ray.d[0], ray.o[1] + t_in * ray.d[1], ray.o[2] + t_in * ray.d[2]];
            for a in 0..3 {
                let d = ray.d[a];
                if d.abs() > 1e-15 {
                    dt[a] = 1.0 / d.abs();
                    let plane = if d > 0.0 { p_in[a].floor() + 1.0 } else { p_in[a].ceil() - 1.0 };
                    next[a] = t_in + (plane - p_in[a]) / d;
                }
            }
            let eps_t = 1e-9 * (t_out - t_in).max(1.0);
            let mut t = t_in;
            out.push(Knot {
                t: t as f32,
                s: vol.sample(ray.at(t)),
            });
            loop {
                let tn = next[0].min(next[1]).min(next[2]);
                if tn >= t_out - eps_t {
                    break;
                }
                if skip_empty {
                    let b = grid.block_of(ray.at(0.5 * (t + tn)));
                    let fb = grid.flat(b);
                    if grid.constant[fb] {
                        let te = ray.block_exit(b, dims).min(t_out - eps_t);
                        // The last crossing at or before te, then resume after it.
                        let mut last = f64::NEG_INFINITY;
                        for a in 0..3 {
                            if next[a] <= te {
                                let m = ((te - next[a]) / dt[a]).floor();
                                last = last.max(next[a] + m * dt[a]);
                                next[a] += (m + 1.0) * dt[a];
                            }
                        }
                        if last > t + eps_t {
                            t = last;
                            out.push(Knot {
                                t: t as f32,
                                s: grid.min[fb],
                            });
                            continue;
                        }
                    }
                }
                for a in 0..3 {
                    if next[a] <= tn + eps_t {
                        next[a] += dt[a];
                    }
                }
                if tn > t + eps_t && (tn as f32) > out.last().map_or(f32::MIN, |k| k.t) {
                    t = tn;
                    out.push(Knot {
                        t: t as f32,
                        s: vol.sample(ray.at(t)),
                    });
                }
            }
            if (t_out as f32) > out.last().map_or(f32::MIN, |k| k.t) {
                out.push(Knot {
                    t: t_out as f32,
                    s: vol.sample(ray.at(t_out)),
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::VolumeBox;

    /// A volume with constant slabs of two values around a varying core.
    fn volume(sp: [f64; 3]) -> Volume {
        let dims = [30, 26, 34];
        let mut d = Vec::with_capacity(30 * 26 * 34);
        for z in 0..34 {
            for y in 0..26 {
                for x in 0..30 {
                    let core = (10..20).contains(&x) && (8..18).contains(&y) && (12..22).contains(&z);
                    let v = if core {
                        (0.5 + 0.45 * ((x as f32 * 0.9).sin() * (y as f32 * 0.7 + z as f32 * 0.4).cos())).clamp(0.0, 1.0)
                    } else if z < 12 {
                        0.0
                    } else {
                        0.25
                    };
                    d.push(v);
                }
            }
        }
        Volume::new(d, dims, sp).unwrap()
    }

    #[test]
    fn stepped_samples_are_the_trilinear_values_at_the_steps() {
        // The vectorised path (where the CPU has one) and the scalar loop give the same bits,
        // for runs of every length and rays leaving the grid (clamped), on a flat volume too.
        let flat = Volume::new((0..30 * 26).map(|i| (i % 7) as f32 / 7.0).collect(), [30, 26, 1], [1.0; 3]).unwrap();
        for vol in [volume([1.0, 1.5, 0.8]), flat] {
            let mut rng = crate::spline::testing::Rng(17);
            for _ in 0..200 {
                let d = [rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5];
                let o = [40.0 * rng.unit() - 5.0, 36.0 * rng.unit() - 5.0, 40.0 * rng.unit() - 5.0];
                let ray = Ray {
                    o,
                    d,
                    inv: d.map(|v| 1.0 / v),
                };
                let (t_in, h) = (rng.unit(), 0.1 + rng.unit());
                let k0 = (rng.unit() * 20.0) as usize;
                let k1 = k0 + (rng.unit() * 40.0) as usize;
                let (mut fast, mut plain) = (vec![Knot { t: -1.0, s: -1.0 }], vec![Knot { t: -1.0, s: -1.0 }]);
                sample_steps(&vol.sampler(), &ray, t_in, h, k0, k1, &mut fast);
                sample_steps(&vol.sampler().scalar(), &ray, t_in, h, k0, k1, &mut plain);
                assert_eq!(fast.len(), k1 - k0 + 1);
                for (i, (a, b)) in fast.iter().zip(&plain).enumerate().skip(1) {
                    let t = t_in + (k0 + i - 1) as f64 * h;
                    assert_eq!(a.t.to_bits(), b.t.to_bits());
                    assert_eq!(a.s.to_bits(), b.s.to_bits(), "step {i}: {a:?} vs {b:?}");
                    assert_eq!((a.t, a.s), (t as f32, vol.sample(ray.at(t))));
                }
            }
        }
    }

    #[test]
    fn local_maxima_are_the_same_by_lanes_and_one_by_one() {
        // Values on a few levels, so that plateaus and equal neighbours are common.
        let mut rng = crate::spline::testing::Rng(5);
        for n in 0..60 {
            for _ in 0..20 {
                let kn = crate::spline::testing::level_ray(&mut rng, n, 4);
                let truth: Vec<u32> = (0..n)
                    .filter(|&k| {
                        let rising = k == 0 || kn[k - 1].s < kn[k].s;
                        let not_after = k + 1 == n || kn[k + 1].s <= kn[k].s;
                        n >= 2 && rising && not_after
                    })
                    .map(|k| k as u32)
                    .collect();
                for avx2 in [false, true] {
                    let mut cand = Vec::new();
                    let m = local_maxima(&kn, &mut cand, avx2 && crate::lanes::avx2());
                    if n >= 2 {
                        assert_eq!(&cand[..m], &truth[..], "n {n}, avx2 {avx2}");
                    }
                }
            }
        }
    }

    #[test]
    fn first_min3_is_the_first_smallest() {
        for v in [
            [1.0, 2.0, 3.0],
            [2.0, 1.0, 3.0],
            [3.0, 2.0, 1.0],
            [1.0, 1.0, 1.0],
            [2.0, 1.0, 1.0],
            [1.0, 2.0, 1.0],
            [f64::INFINITY, 5.0, f64::INFINITY],
        ] {
            let m = v.iter().cloned().fold(f64::INFINITY, f64::min);
            assert_eq!(first_min3(&v), v.iter().position(|&x| x == m).unwrap(), "{v:?}");
        }
    }

    #[test]
    fn tent_tops_by_lanes_are_the_plain_loops_and_the_tents_of_each_interval() {
        let mut rng = crate::spline::testing::Rng(7);
        for _ in 0..300 {
            let n = (rng.unit() * 40.0) as usize;
            let kn = crate::spline::testing::random_ray(&mut rng, n);
            let (mut s1, mut t1, mut s2, mut t2) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            tent_tops(&kn, &mut s1, &mut t1, crate::lanes::avx2());
            tent_tops(&kn, &mut s2, &mut t2, false);
            assert_eq!(
                t1.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                t2.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
            assert_eq!(t1.len(), n.saturating_sub(1));
            // Each top, case by case: the secant flanks outside the interval continued into it.
            let slope = |i: usize| (kn[i + 1].s - kn[i].s) / (kn[i + 1].t - kn[i].t);
            for (i, &top) in t1.iter().enumerate() {
                let up = if i > 0 { slope(i - 1) } else { 0.0 };
                let down = if i + 2 < n { -slope(i + 1) } else { 0.0 };
                let (h, si, sj) = (kn[i + 1].t - kn[i].t, kn[i].s, kn[i + 1].s);
                let want = match (up > 0.0, down > 0.0) {
                    // The two flanks' lines meet inside the interval, or at its clamped end.
                    (true, true) => {
                        let x = ((sj - si + down * h) / (up + down)).clamp(0.0, h);
                        si + up * x
                    }
                    (true, false) => si + up * h,
                    (false, true) => sj + down * h,
                    (false, false) => si.max(sj),
                };
                assert!((top - want).abs() <= 1e-6 * want.abs().max(1.0), "interval {i}: {top} vs {want}");
            }
        }
    }

    #[test]
    fn cell_critical_points_are_where_the_trilinear_cubic_turns() {
        // Random cells and rays through them: each point found is on the field with zero
        // slope, and no dense sample of the stretch lies outside the ends' and points' range.
        let mut rng = crate::spline::testing::Rng(11);
        let mut found = 0;
        for _ in 0..2000 {
            let corners: [f64; 8] = std::array::from_fn(|_| rng.unit());
            let c = [3usize, 1, 2];
            let d = [rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5];
            let o = [c[0] as f64 + rng.unit(), c[1] as f64 + rng.unit(), c[2] as f64 + rng.unit()];
            let ray = Ray {
                o,
                d,
                inv: d.map(|v| 1.0 / v),
            };
            let at = |t: f64| {
                let [u, v, w] = [0, 1, 2].map(|a| o[a] + t * d[a] - c[a] as f64);
                let [c000, c100, c010, c001, c110, c101, c011, c111] = corners;
                let x00 = c000 + (c100 - c000) * u;
                let x10 = c010 + (c110 - c010) * u;
                let x01 = c001 + (c101 - c001) * u;
                let x11 = c011 + (c111 - c011) * u;
                let y0 = x00 + (x10 - x00) * v;
                let y1 = x01 + (x11 - x01) * v;
                y0 + (y1 - y0) * w
            };
            // The stretch inside the unit cell around o.
            let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
            for a in 0..3 {
                let (ta, tb) = ((c[a] as f64 - o[a]) / d[a], ((c[a] + 1) as f64 - o[a]) / d[a]);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            let (pts, f) = cell_critical_points(&ray, c, &corners, t0, t1);
            // The cubic is the trilinear scalar along the stretch, both faces included.
            for i in 0..=8 {
                let t = t0 + (t1 - t0) * i as f64 / 8.0;
                assert!((cubic(&f, t - t0) - at(t)).abs() < 1e-9, "cubic {} vs {}", cubic(&f, t - t0), at(t));
            }
            let (mut lo, mut hi) = (at(t0).min(at(t1)), at(t0).max(at(t1)));
            for (t, v) in pts {
                if t.is_finite() {
                    found += 1;
                    assert!(t > t0 && t < t1);
                    assert!((v - at(t)).abs() < 1e-9, "value {v} vs {}", at(t));
                    let h = 1e-5 * (t1 - t0);
                    let slope = (at(t + h) - at(t - h)) / (2.0 * h);
                    let scale = (at(t1) - at(t0)).abs() / (t1 - t0) + 1.0;
                    assert!(slope.abs() < 1e-4 * scale, "slope {slope} at a critical point");
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
            }
            for i in 0..=200 {
                let v = at(t0 + (t1 - t0) * i as f64 / 200.0);
                assert!(v >= lo - 1e-12 && v <= hi + 1e-12, "{v} outside [{lo}, {hi}]");
            }
        }
        assert!(found > 200, "only {found} critical points in the test");
    }

    #[test]
    fn the_cell_walk_visits_the_cells_along_the_ray_in_order() {
        // Against locating the cell at each stretch's middle, on rays in every direction
        // (axis-parallel and through edges and corners too).
        let vol = volume([1.0, 1.5, 0.8]);
        let ncell = vol.ncell();
        let mut rng = crate::spline::testing::Rng(3);
        let dirs = (0..300).map(|i| match i {
            0 => [1.0, 0.0, 0.0],
            1 => [0.0, -1.0, 0.0],
            2 => [1.0, 1.0, 1.0],
            _ => [rng.unit() - 0.5, rng.unit() - 0.5, rng.unit() - 0.5],
        });
        for d in dirs.collect::<Vec<_>>() {
            let o = [0.5 + 28.0 * rng.unit(), 0.5 + 24.0 * rng.unit(), 0.5 + 32.0 * rng.unit()];
            let o = if d == [1.0, 1.0, 1.0] { [0.0, 0.0, 0.0] } else { o };
            let ray = Ray {
                o,
                d,
                inv: d.map(|v| 1.0 / v),
            };
            let (t0, t1) = (0.0, 6.0 + 10.0 * rng.unit());
            let eps_t = 1e-9 * t1;
            let mut prev = t0;
            let mut n = 0;
            for_cells(&ray, t0, t1, eps_t, ncell, |c, ta, tb| {
                assert!(ta >= prev - 1e-12 && tb > ta && tb <= t1);
                // No stretch of the ray longer than the skipped slivers is left out.
                assert!(ta - prev < 1e-7, "a gap from {prev} to {ta}");
                let (m, _) = cell_after(&ray, 0.5 * (ta + tb), 0.0, ncell, t1);
                assert_eq!(c, m, "cell at t {}", 0.5 * (ta + tb));
                prev = tb;
                n += 1;
                true
            });
            let inside = (0..3).all(|a| {
                let e = ray.o[a] + t1 * ray.d[a];
                e > 0.0 && e < ncell[a] as f64
            });
            if inside {
                assert!(t1 - prev < 1e-7 && n > 0, "the walk ended at {prev}, not {t1}");
            }
        }
    }

    #[test]
    fn block_walk_knots_and_exact_range_match_the_plain_loops() {
        for (dir, sp) in [
            ([0.3, -0.5, 0.8], [1.0, 1.0, 1.0]),
            ([-1.0, 0.2, 0.1], [1.0, 1.5, 0.8]),
            ([0.0, 0.0, 1.0], [1.0; 3]),
        ] {
            let vol = volume(sp);
            assert!(vol.grid().constant.iter().filter(|&&c| c).count() > 10);
            let cam = ViewCamera::new(VolumeBox::new(vol.dims(), sp).unwrap(), dir, None, 40).unwrap();
            let s = Sampling::Uniform { step_vox: 0.5 };
            let h = 0.5 * vol.vbox.min_spacing();
            let g = vol.grid();
            assert!(
                (0..g.leap.len()).any(|b| !g.constant[b] && g.leap[b] > 0),
                "no cube of varying blocks to leap over"
            );
            let (mut all, mut skipped, mut leapt, mut scratch) = (Vec::new(), Vec::new(), Vec::new(), CastScratch::default());
            let mut dropped = 0;
            for iy in 0..40 {
                for ix in 0..40 {
                    let e = cast_pixel_mm(&vol, &cam, s, false, None, true, ix, iy, &mut all, &mut scratch);
                    let Some((ray, t_in, t_out)) = pixel_ray(&vol, &cam, ix, iy) else {
                        assert!(all.is_empty());
                        continue;
                    };
                    // Without skipping, every step's knot, at its depth, with its trilinear value.
                    let kmax = ((t_out - t_in) / h + 1e-9).floor() as usize;
                    for (k, kn) in all.iter().take(kmax + 1).enumerate() {
                        let t = t_in + k as f64 * h;
                        assert_eq!(kn.t, t as f32);
                        assert!((kn.s - vol.sample(ray.at(t))).abs() < 1e-5);
                    }
                    assert!(all.len() == kmax + 1 || all.len() == kmax + 2);
                    // The exact range equals the independent cell walk over the whole ray.
                    let x = exact_min_max(&vol, &cam, ix, iy, [f32::INFINITY, f32::NEG_INFINITY]);
                    assert!((e[0] - x[0]).abs() < 1e-6 && (e[1] - x[1]).abs() < 1e-6, "{e:?} vs {x:?}");
                    // Skipping keeps a subset of the knots, and every dropped one lies on the
                    // segment between the kept knots around it.
                    let es = cast_pixel_mm(&vol, &cam, s, true, None, true, ix, iy, &mut skipped, &mut scratch);
                    assert_eq!(es, e);
                    // Without the exact range, the walk leaps over cubes of varying blocks as
                    // well: the same knots, skipping or not.
                    for (skip, want) in [(true, &skipped), (false, &all)] {
                        cast_pixel_mm(&vol, &cam, s, skip, None, false, ix, iy, &mut leapt, &mut scratch);
                        assert_eq!(&leapt, want, "skip {skip}");
                    }
                    dropped += all.len() - skipped.len();
                    let mut j = 0;
                    for k in &all {
                        while skipped[j].t < k.t {
                            j += 1;
                        }
                        if skipped[j].t == k.t {
                            assert_eq!(skipped[j].s, k.s);
                        } else {
                            let (a, b) = (skipped[j - 1], skipped[j]);
                            assert!(a.s == b.s && (k.s - a.s).abs() < 1e-6, "{k:?} not between {a:?} and {b:?}");
                        }
                    }
                }
            }
            assert!(dropped > 1000, "skipping dropped only {dropped} knots");
        }
    }

    #[test]
    fn peak_knots_lie_on_the_field_and_reach_the_peaks_the_steps_miss() {
        // Narrow bumps between grid points: coarse steps cut their tops off.
        let dims = [24, 22, 26];
        let mut d = Vec::new();
        for z in 0..26 {
            for y in 0..22 {
                for x in 0..24 {
                    let b = |cx: f32, cy: f32, cz: f32| {
                        (-((x as f32 - cx).powi(2) + (y as f32 - cy).powi(2) + (z as f32 - cz).powi(2)) / 4.0).exp()
                    };
                    d.push((0.8 * b(8.3, 9.6, 11.2) + 0.6 * b(15.7, 12.4, 14.9)).min(1.0));
                }
            }
        }
        let vol = Volume::new(d, dims, [1.0; 3]).unwrap();
        let cam = ViewCamera::new(VolumeBox::new(dims, [1.0; 3]).unwrap(), [0.37, -0.61, 0.7], None, 48).unwrap();
        let s = Sampling::Uniform { step_vox: 1.0 };
        let tol = 0.005f32;
        let (mut plain, mut peaks) = (Vec::new(), Vec::new());
        let (mut missed_plain, mut missed_peaks, mut rays) = (0, 0, 0);
        for iy in 0..48 {
            for ix in 0..48 {
                cast_pixel(&vol, &cam, s, true, None, ix, iy, &mut plain);
                cast_pixel(&vol, &cam, s, true, Some(tol), ix, iy, &mut peaks);
                let Some((ray, _, _)) = pixel_ray(&vol, &cam, ix, iy) else {
                    continue;
                };
                assert!(peaks.windows(2).all(|w| w[0].t < w[1].t), "knots out of order");
                // Every sample is kept, and every added knot is a point of the field.
                let mut j = 0;
                for k in &peaks {
                    if j < plain.len() && plain[j] == *k {
                        j += 1;
                    } else {
                        assert!((k.s - vol.sample(ray.at(k.t as f64))).abs() < 1e-4, "{k:?} is off the field");
                    }
                }
                assert_eq!(j, plain.len(), "a sample was lost");
                let top = exact_min_max(&vol, &cam, ix, iy, [f32::INFINITY, f32::NEG_INFINITY])[1];
                if top < 0.1 {
                    continue;
                }
                rays += 1;
                let max = |k: &[Knot]| k.iter().map(|k| k.s).fold(f32::MIN, f32::max);
                missed_plain += (top - max(&plain) > tol) as usize;
                missed_peaks += (top - max(&peaks) > tol) as usize;
            }
        }
        assert!(
            rays > 50 && missed_plain > rays / 4,
            "the test must have peaks the steps miss ({missed_plain} of {rays})"
        );
        assert!(
            missed_peaks * 20 < missed_plain,
            "peaks still missed on {missed_peaks} of {rays} rays (steps alone: {missed_plain})"
        );
    }

    #[test]
    fn the_peak_beside_the_highest_sample_is_always_found() {
        // Single bright voxels over a noisy background: their trilinear peaks are kinks, which
        // coarse steps cut and the secant screen can pass over. Where the ray's maximum lies
        // beside its highest sample, the knots reach it.
        let dims = [20, 18, 22];
        let mut rng = crate::spline::testing::Rng(99);
        let d: Vec<f32> = (0..dims[0] * dims[1] * dims[2])
            .map(|_| {
                if rng.unit() < 0.01 {
                    0.7 + 0.3 * rng.unit() as f32
                } else {
                    0.3 * rng.unit() as f32
                }
            })
            .collect();
        let vol = Volume::new(d, dims, [1.0; 3]).unwrap();
        let cam = ViewCamera::new(VolumeBox::new(dims, [1.0; 3]).unwrap(), [0.41, -0.58, 0.7], None, 40).unwrap();
        let s = Sampling::Uniform { step_vox: 1.0 };
        let tol = 0.005f32;
        let (mut plain, mut peaks) = (Vec::new(), Vec::new());
        let (mut beside, mut cut) = (0, 0);
        for iy in 0..40 {
            for ix in 0..40 {
                cast_pixel(&vol, &cam, s, true, None, ix, iy, &mut plain);
                cast_pixel(&vol, &cam, s, true, Some(tol), ix, iy, &mut peaks);
                let Some((ray, t_in, t_out)) = pixel_ray(&vol, &cam, ix, iy) else {
                    continue;
                };
                let eps_t = 1e-9 * (t_out - t_in).max(1.0);
                let Some((tm, vm)) = peak_between(&vol, &ray, t_in, t_out, eps_t, f64::NEG_INFINITY) else {
                    continue;
                };
                let k = (0..plain.len()).fold(0, |b, i| if plain[i].s > plain[b].s { i } else { b });
                let (ta, tb) = (plain[k.saturating_sub(1)].t as f64, plain[(k + 1).min(plain.len() - 1)].t as f64);
                if tm > ta && tm < tb {
                    beside += 1;
                    cut += (vm as f32 - plain[k].s > 0.05) as usize;
                    let got = peaks.iter().map(|k| k.s).fold(f32::MIN, f32::max);
                    assert!(got >= vm as f32 - tol - 1e-6, "pixel ({ix}, {iy}): knots reach {got}, the ray {vm}");
                }
            }
        }
        assert!(
            beside > 400 && cut > 50,
            "the test must have cut peaks beside the top samples ({cut} of {beside})"
        );
    }
}
