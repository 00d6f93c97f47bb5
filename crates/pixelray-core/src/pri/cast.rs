//! The one ray-cast loop (seed §6.1). For a pixel it writes the original knots of the ray's
//! scalar function between `t_in` and `t_out`:
//!
//! * `Uniform`: knots at `t_in + k·h` (h = step × smallest spacing), trilinear values, plus a
//!   last knot at `t_out`;
//! * `Faces`: knots where the ray crosses the grid's cell faces (the planes through grid
//!   points), plus `t_in` and `t_out`.
//!
//! With `skip_empty`, inside a block of the min–max grid whose grid points all hold the same
//! value only the first and last knot are written: trilinear interpolation is that constant
//! in the whole block, so the dropped knots lie on the segment between the two kept ones and
//! every representation built from the knots is unchanged (a simplified spline within ε of
//! the kept knots is within ε of the dropped ones, since the error is linear in between).

use crate::geom::{ViewCamera, Vec3};
use crate::spline::Knot;
use crate::volume::{Volume, BLOCK_CELLS};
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
            if !(step_vox.is_finite() && step_vox >= 0.01 && step_vox <= 16.0) {
                return Err(Error::InvalidParameter(format!(
                    "step {step_vox} voxel must be in [0.01, 16]"
                )));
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
            let lo = (b[a] * BLOCK_CELLS) as f64;
            let hi = ((b[a] + 1) * BLOCK_CELLS).min(dims[a].max(2) - 1) as f64;
            let d = self.d[a];
            if d > 0.0 {
                t = t.min((hi - self.o[a]) / d);
            } else if d < 0.0 {
                t = t.min((lo - self.o[a]) / d);
            }
        }
        t
    }
}

/// Cast pixel `(ix, iy)` and write its original knots into `out` (cleared first; left empty
/// when the ray misses the volume).
pub fn cast_pixel(vol: &Volume, cam: &ViewCamera, sampling: Sampling, skip_empty: bool, ix: usize, iy: usize, out: &mut Vec<Knot>) {
    out.clear();
    let Some((t_in, t_out)) = cam.ray_interval(ix, iy) else { return };
    let o = cam.ray_origin(ix, iy);
    let sp = vol.vbox.spacing;
    let dir = cam.direction;
    let ray = Ray {
        o: [o[0] / sp[0], o[1] / sp[1], o[2] / sp[2]],
        d: [dir[0] / sp[0], dir[1] / sp[1], dir[2] / sp[2]],
    };
    let grid = vol.grid();
    let dims = vol.dims();
    match sampling {
        Sampling::Uniform { step_vox } => {
            let h = step_vox * vol.vbox.min_spacing();
            let kmax = ((t_out - t_in) / h + 1e-9).floor() as usize;
            let mut k = 0usize;
            while k <= kmax {
                let t = t_in + k as f64 * h;
                let p = ray.at(t);
                if skip_empty {
                    let b = grid.block_of(p);
                    let fb = grid.flat(b);
                    if grid.constant[fb] {
                        let c = grid.min[fb];
                        out.push(Knot { t: t as f32, s: c });
                        let te = ray.block_exit(b, dims);
                        let ke = (((te - t_in) / h).floor().max(0.0) as usize).min(kmax);
                        if ke > k {
                            out.push(Knot { t: (t_in + ke as f64 * h) as f32, s: c });
                        }
                        k = ke.max(k) + 1;
                        continue;
                    }
                }
                out.push(Knot { t: t as f32, s: vol.sample(p) });
                k += 1;
            }
            let tl = t_in + kmax as f64 * h;
            if t_out - tl > 1e-6 * h && (t_out as f32) > out.last().map_or(f32::MIN, |k| k.t) {
                out.push(Knot { t: t_out as f32, s: vol.sample(ray.at(t_out)) });
            }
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
            out.push(Knot { t: t as f32, s: vol.sample(ray.at(t)) });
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
                            out.push(Knot { t: t as f32, s: grid.min[fb] });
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
                    out.push(Knot { t: t as f32, s: vol.sample(ray.at(t)) });
                }
            }
            if (t_out as f32) > out.last().map_or(f32::MIN, |k| k.t) {
                out.push(Knot { t: t_out as f32, s: vol.sample(ray.at(t_out)) });
            }
        }
    }
}
