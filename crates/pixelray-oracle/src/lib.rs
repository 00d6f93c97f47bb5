//! pixelray-oracle: a deliberately naive ray marcher, the ground truth for tests.
//!
//! It shares no code with `pixelray-core`: its own ray set-up (from the camera definition in
//! DESIGN.md §3), box clipping, float64 trilinear interpolation, TF evaluation from the knot
//! list and a dense fixed step. Slow on purpose; parallel over rows only to keep tests short.

use rayon::prelude::*;

/// The view-sample camera, as plain numbers.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    /// Unit view direction and unit up (orthogonal); right = direction × up.
    pub direction: [f64; 3],
    pub up: [f64; 3],
    pub image_px: usize,
}

/// A TF knot: scalar and RGBA (opacity level in `a`; extinction = a × density).
#[derive(Debug, Clone, Copy)]
pub struct TfKnot {
    pub s: f64,
    pub rgba: [f64; 4],
}

/// A depth weight over normalised depth `u = t / diameter`, evaluated exactly in f64.
#[derive(Debug, Clone, PartialEq)]
pub enum Depth {
    Ramp {
        near: f64,
        far: f64,
    },
    Exponential {
        density: f64,
    },
    /// Linear spline through `(u, d)` points, constant beyond its ends.
    Spline(Vec<(f64, f64)>),
}

impl Depth {
    /// From its kind and numbers: `ramp` (near, far), `exponential` (density) or `spline`
    /// (u0, d0, u1, d1, ...).
    pub fn parse(kind: &str, p: &[f64]) -> Result<Depth, String> {
        Ok(match (kind, p.len()) {
            ("ramp", 2) => Depth::Ramp { near: p[0], far: p[1] },
            ("exponential", 1) => Depth::Exponential { density: p[0] },
            ("spline", n) if n >= 2 && n % 2 == 0 => Depth::Spline(p.chunks(2).map(|c| (c[0], c[1])).collect()),
            _ => return Err(format!("the oracle has no depth function '{kind}' with {} numbers", p.len())),
        })
    }
    fn eval(&self, u: f64) -> f64 {
        match self {
            Depth::Ramp { near, far } => near + (far - near) * u,
            Depth::Exponential { density } => (-density * u).exp(),
            Depth::Spline(p) => {
                if u <= p[0].0 {
                    return p[0].1;
                }
                for w in p.windows(2) {
                    if u < w[1].0 {
                        return w[0].1 + (w[1].1 - w[0].1) * (u - w[0].0) / (w[1].0 - w[0].0);
                    }
                }
                p[p.len() - 1].1
            }
        }
    }
}

/// Projections, defined on the dense samples of the original volume (see the core's
/// `render` module for the definitions).
#[derive(Debug, Clone, PartialEq)]
pub enum Mode {
    Mip,
    /// Colour at the maximum opacity; `true` = the larger scalar wins ties.
    Mop {
        larger: bool,
    },
    Minip,
    /// `d` at the sample of maximum intensity (the largest `d` among equal maxima) × it.
    DsmipSimple(Depth),
    /// The maximum of `d · intensity` over the samples.
    Dsmip(Depth),
    /// First local maximum at or above the threshold, front to back: the running peak where
    /// the intensity first falls `prominence` below it (with 0, where it stops rising); the
    /// global maximum when none reaches the threshold.
    Lmip {
        threshold: f64,
        prominence: f64,
    },
    Emission,
    Absorption,
    EmissionAbsorption,
    Average,
}

impl Mode {
    /// The mode by name; `larger`: MOP's ties go to the larger scalar; `depth` for the
    /// depth-shaded modes, `threshold` and `prominence` for lmip.
    pub fn parse(name: &str, larger: bool, depth: Depth, threshold: f64, prominence: f64) -> Result<Mode, String> {
        Ok(match name {
            "mip" => Mode::Mip,
            "mop" => Mode::Mop { larger },
            "minip" => Mode::Minip,
            "dsmip_simple" => Mode::DsmipSimple(depth),
            "dsmip" => Mode::Dsmip(depth),
            "lmip" => Mode::Lmip { threshold, prominence },
            "emission" => Mode::Emission,
            "absorption" => Mode::Absorption,
            "average" => Mode::Average,
            "emission_absorption" => Mode::EmissionAbsorption,
            _ => return Err(format!("the oracle has no mode '{name}'")),
        })
    }
}

pub struct Oracle<'a> {
    pub data: &'a [f32],
    pub camera: Camera,
    pub tf: &'a [TfKnot],
    pub density: f64,
    /// Step in voxels of the smallest spacing.
    pub step_vox: f64,
}

fn tf_eval(tf: &[TfKnot], s: f64) -> [f64; 4] {
    if s < tf[0].s {
        return tf[0].rgba;
    }
    for i in 1..tf.len() {
        if s < tf[i].s {
            let (a, b) = (tf[i - 1], tf[i]);
            let w = (s - a.s) / (b.s - a.s);
            let mut o = [0.0; 4];
            for (c, oc) in o.iter_mut().enumerate() {
                *oc = a.rgba[c] + (b.rgba[c] - a.rgba[c]) * w;
            }
            return o;
        }
    }
    tf[tf.len() - 1].rgba
}

impl<'a> Oracle<'a> {
    fn value(&self, p: [f64; 3]) -> f64 {
        let [nx, ny, nz] = self.camera.dims;
        let n = [nx, ny, nz];
        let mut i0 = [0usize; 3];
        let mut i1 = [0usize; 3];
        let mut f = [0.0f64; 3];
        for a in 0..3 {
            let c = p[a].max(0.0).min((n[a] - 1) as f64);
            let fl = c.floor();
            i0[a] = fl as usize;
            i1[a] = (i0[a] + 1).min(n[a] - 1);
            f[a] = c - fl;
        }
        let at = |x: usize, y: usize, z: usize| self.data[x + nx * (y + ny * z)] as f64;
        let mut v = 0.0;
        for (dz, wz) in [(i0[2], 1.0 - f[2]), (i1[2], f[2])] {
            for (dy, wy) in [(i0[1], 1.0 - f[1]), (i1[1], f[1])] {
                for (dx, wx) in [(i0[0], 1.0 - f[0]), (i1[0], f[0])] {
                    v += wx * wy * wz * at(dx, dy, dz);
                }
            }
        }
        v
    }

    /// Render the whole image: row-major RGBA, premultiplied.
    pub fn render(&self, mode: Mode) -> Vec<[f64; 4]> {
        let n = self.camera.image_px;
        (0..n * n).into_par_iter().map(|p| self.pixel(p % n, p / n, &mode)).collect()
    }

    /// One pixel (column `ix`, row `iy` from the top).
    pub fn pixel(&self, ix: usize, iy: usize, mode: &Mode) -> [f64; 4] {
        let cam = &self.camera;
        let sp = cam.spacing;
        let ext = [
            (cam.dims[0] - 1) as f64 * sp[0],
            (cam.dims[1] - 1) as f64 * sp[1],
            (cam.dims[2] - 1) as f64 * sp[2],
        ];
        let radius = 0.5 * (ext[0] * ext[0] + ext[1] * ext[1] + ext[2] * ext[2]).sqrt();
        let d = cam.direction;
        let u = cam.up;
        let r = [d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0]];
        let px = 2.0 * radius / n_f(cam.image_px);
        let x = (ix as f64 + 0.5 - 0.5 * n_f(cam.image_px)) * px;
        let y = (0.5 * n_f(cam.image_px) - (iy as f64 + 0.5)) * px;
        let mut o = [0.0; 3];
        for a in 0..3 {
            o[a] = 0.5 * ext[a] - radius * d[a] + x * r[a] + y * u[a];
        }
        // Clip to the box by testing each step: naive on purpose.
        let h = self.step_vox * sp[0].min(sp[1]).min(sp[2]);
        let steps = (2.0 * radius / h).ceil() as usize;
        let inside = |t: f64| {
            (0..3).all(|a| {
                let w = o[a] + t * d[a];
                w >= -1e-9 * ext[a].max(1.0) && w <= ext[a] * (1.0 + 1e-12) + 1e-9
            })
        };
        let (mut best, mut best_s, mut any) = ([0.0f64; 4], 0.0f64, false);
        let (mut cr, mut cg, mut cb, mut tr) = (0.0, 0.0, 0.0, 1.0);
        let (mut lo_a, mut hi_a, mut hi_w, mut best_p) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64, 0.0f64);
        let (mut tau, mut count) = (0.0f64, 0usize);
        let (mut above, mut peak, mut found) = (false, 0.0f64, false);
        let diameter = 2.0 * radius;
        for k in 0..steps {
            // Midpoint of each step for integration; the same points for maxima.
            let t = (k as f64 + 0.5) * h;
            if !inside(t) {
                continue;
            }
            let w = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
            let s = self.value([w[0] / sp[0], w[1] / sp[1], w[2] / sp[2]]);
            let c = tf_eval(self.tf, s);
            let a = c[3];
            count += 1;
            match mode {
                Mode::Mip | Mode::Mop { .. } => {
                    let larger = matches!(mode, Mode::Mop { larger: true });
                    let better = !any || a > best[3] || (a == best[3] && ((larger && s > best_s) || (!larger && s < best_s)));
                    if better {
                        best = c;
                        best_s = s;
                    }
                }
                Mode::Minip => lo_a = lo_a.min(a),
                Mode::DsmipSimple(dep) => {
                    let wgt = dep.eval(t / diameter);
                    if a > hi_a {
                        hi_a = a;
                        hi_w = wgt;
                    } else if a == hi_a {
                        hi_w = hi_w.max(wgt);
                    }
                }
                Mode::Dsmip(dep) => best_p = best_p.max(a * dep.eval(t / diameter)),
                Mode::Lmip { threshold, prominence } => {
                    hi_a = hi_a.max(a);
                    if !found {
                        if above {
                            if a > peak {
                                peak = a;
                            } else if peak - a >= *prominence {
                                found = true;
                            }
                        } else if a >= *threshold {
                            above = true;
                            peak = a;
                        }
                    }
                }
                Mode::Emission => {
                    let g = a * self.density * h;
                    cr += g * c[0];
                    cg += g * c[1];
                    cb += g * c[2];
                }
                Mode::Absorption => tau += a * self.density * h,
                Mode::Average => tau += a,
                Mode::EmissionAbsorption => {
                    let alpha = 1.0 - (-a * self.density * h).exp();
                    cr += tr * alpha * c[0];
                    cg += tr * alpha * c[1];
                    cb += tr * alpha * c[2];
                    tr *= 1.0 - alpha;
                }
            }
            any = true;
        }
        if !any {
            return [0.0; 4];
        }
        let grey = |v: f64| [v, v, v, 1.0];
        match mode {
            Mode::Mip => grey(best[3]),
            Mode::Mop { .. } => [best[0] * best[3], best[1] * best[3], best[2] * best[3], best[3]],
            Mode::Minip => grey(lo_a),
            Mode::DsmipSimple(_) => grey(hi_a * hi_w),
            Mode::Dsmip(_) => grey(best_p),
            Mode::Lmip { .. } => grey(if above { peak } else { hi_a }),
            Mode::Emission => [cr, cg, cb, cr.max(cg).max(cb).clamp(0.0, 1.0)],
            Mode::Absorption => [0.0, 0.0, 0.0, 1.0 - (-tau).exp()],
            Mode::Average => grey(tau / count as f64),
            Mode::EmissionAbsorption => [cr, cg, cb, 1.0 - tr],
        }
    }
}

fn n_f(n: usize) -> f64 {
    n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_volume_has_analytic_transmittance() {
        // A slab of constant scalar seen straight on: 1 - T = 1 - exp(-kappa * L).
        let dims = [9, 9, 9];
        let data = vec![0.5f32; 9 * 9 * 9];
        let tf = [
            TfKnot {
                s: 0.0,
                rgba: [1.0, 1.0, 1.0, 0.2],
            },
            TfKnot {
                s: 1.0,
                rgba: [1.0, 1.0, 1.0, 0.2],
            },
        ];
        let o = Oracle {
            data: &data,
            camera: Camera {
                dims,
                spacing: [1.0; 3],
                direction: [0.0, 0.0, 1.0],
                up: [0.0, 1.0, 0.0],
                image_px: 4,
            },
            tf: &tf,
            density: 1.0,
            step_vox: 0.01,
        };
        let p = o.pixel(1, 1, &Mode::EmissionAbsorption);
        let expect = 1.0 - (-0.2f64 * 8.0).exp();
        assert!((p[3] - expect).abs() < 2e-3, "{} vs {expect}", p[3]);
        assert!((p[0] - expect).abs() < 2e-3);
    }
}
