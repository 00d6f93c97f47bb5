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
//!
//! Here: the sampling choice, a pixel's ray, its steps and the casts of a pixel or of a
//! ray's part in a brick. By concern: `blocks` (the walk over the min–max grid, leaping),
//! `steps` (the samples of a run of steps, scalar and AVX2), `peaks` (the tent screen and the
//! peak knots), `extrema` (a cell's cubic, exact extrema, the peak between two knots), `walk`
//! (the cells a ray crosses).

use crate::geom::{Vec3, ViewCamera};
use crate::spline::Knot;
use crate::volume::{Sampler, Volume, BLOCK_CELLS};

mod blocks;
mod extrema;
mod peaks;
mod steps;
#[cfg(test)]
mod tests;
mod walk;

use crate::{Error, Result};
use blocks::*;
pub use extrema::exact_min_max;
use extrema::*;
use peaks::*;
use steps::*;
use walk::*;

/// How one pixel's ray is cast: its sampling, whether constant blocks are leapt over
/// (exact), and the rise above a sampled maximum that earns the true peak a knot (`None`:
/// the samples only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayCast {
    pub sampling: Sampling,
    pub skip_empty: bool,
    pub peak_tol: Option<f32>,
}

impl RayCast {
    /// The knots at `sampling`'s points, constant blocks leapt over, no peaks added.
    pub fn samples(sampling: Sampling) -> Self {
        RayCast {
            sampling,
            skip_empty: true,
            peak_tol: None,
        }
    }
    /// The same with the true peaks that rise more than `tol` above a sampled maximum.
    pub fn with_peaks(self, tol: Option<f32>) -> Self {
        RayCast { peak_tol: tol, ..self }
    }
    /// The same, leaping over constant blocks or not.
    pub fn with_skip(self, skip_empty: bool) -> Self {
        RayCast { skip_empty, ..self }
    }
}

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

/// [`cast_pixel`] and the pixel's MM-PRI value in one walk: the knots' range, widened (with
/// `exact`) to the exact extrema of the trilinear field. Only the ray's stretches in blocks
/// whose range reaches outside the knots' are solved cell by cell; a trilinear value never
/// leaves the range of its cell's (so its block's) grid values.
#[allow(clippy::too_many_arguments)]
pub(crate) fn cast_pixel_mm(
    vol: &Volume,
    cam: &ViewCamera,
    rc: RayCast,
    exact: bool,
    ix: usize,
    iy: usize,
    out: &mut Vec<Knot>,
    scratch: &mut CastScratch,
) -> [f32; 2] {
    let RayCast {
        sampling,
        skip_empty,
        peak_tol,
    } = rc;
    let Sampling::Uniform { step_vox } = sampling else {
        cast_pixel_in(vol, cam, rc, ix, iy, out, &mut scratch.peaks);
        let mut v = super::mm::min_max(out);
        if exact && !out.is_empty() {
            return exact_min_max(vol, cam, ix, iy, v);
        }
        if let (Some(_), Some((ray, t_in, t_out))) = (peak_tol, pixel_ray(vol, cam, ix, iy)) {
            widen_to_extrema(vol, &ray, 1e-9 * (t_out - t_in).max(1.0), out, &mut v, &mut scratch.peaks);
        }
        return v;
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
        let mut mm = super::mm::min_max(out);
        if peak_tol.is_some() {
            widen_to_extrema(vol, &ray, eps_t, out, &mut mm, &mut scratch.peaks);
        }
        return mm;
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
    walk_spans(vol, &ray, &scratch.spans, eps_t, &mut mm);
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
    if peak_tol.is_some() && !exact {
        widen_to_extrema(vol, &ray, eps_t, out, &mut mm, &mut scratch.peaks);
    }
    if exact && !out.is_empty() {
        if let Sampling::Uniform { .. } = sampling {
            walk_spans(vol, &ray, &scratch.spans, eps_t, &mut mm);
        } else {
            walk_cells(vol, &ray, st.ta, st.tb, eps_t, &mut mm);
        }
    }
    mm
}

/// Cast pixel `(ix, iy)` as `rc` says and write its original knots into `out` (cleared
/// first; left empty when the ray misses the volume). With `rc.peak_tol`, the true peaks
/// beside the samples' local maxima that rise more than it above them are added (the build
/// uses ε/2, [`super::CastParams::peak_tol`]).
pub fn cast_pixel(vol: &Volume, cam: &ViewCamera, rc: RayCast, ix: usize, iy: usize, out: &mut Vec<Knot>) {
    cast_pixel_in(vol, cam, rc, ix, iy, out, &mut PeakScratch::default());
}

/// [`cast_pixel`] with reusable buffers (a cast loop's, so that no pixel allocates).
fn cast_pixel_in(vol: &Volume, cam: &ViewCamera, rc: RayCast, ix: usize, iy: usize, out: &mut Vec<Knot>, peaks: &mut PeakScratch) {
    let RayCast {
        sampling,
        skip_empty,
        peak_tol,
    } = rc;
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
