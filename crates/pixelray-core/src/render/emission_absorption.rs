//! Emission–absorption (seed §8.3.1.3, eq. 5) along the LS-PRI spline, front to back.
//!
//! Each linear segment is integrated with self-attenuation by substeps: enough that no
//! substep crosses more than one TF table cell and none has an optical depth above 0.05
//! (bounded with the range-max table), evaluated at substep midpoints. Constant segments are
//! exact in one step. This is the accuracy path; pre-integrated tables come with the
//! projections issue.

use super::Rgba;
use crate::pri::LsPri;
use crate::spline::Knot;
use crate::tf::RangeMax;
use rayon::prelude::*;

const MAX_OPTICAL_DEPTH: f64 = 0.05;
const MAX_SUBSTEPS: f64 = 65536.0;
const OPAQUE_T: f64 = 1e-5;

/// Composite one spline; returns premultiplied RGBA.
pub fn composite_spline(knots: &[Knot], rm: &RangeMax) -> Rgba {
    if knots.is_empty() {
        return [0.0; 4];
    }
    let table = rm.table();
    let density = table.density_scale as f64;
    let cells = (table.len() - 1) as f64;
    let (mut r, mut g, mut b, mut tr) = (0.0f64, 0.0f64, 0.0f64, 1.0f64);
    for w in knots.windows(2) {
        let (k0, k1) = (w[0], w[1]);
        let l = (k1.t - k0.t) as f64;
        if l <= 0.0 {
            continue;
        }
        let ds = (k1.s - k0.s) as f64;
        let kmax = density * rm.max_alpha(k0.s, k1.s) as f64;
        if kmax <= 0.0 {
            continue;
        }
        let n = (ds.abs() * cells)
            .ceil()
            .max((kmax * l / MAX_OPTICAL_DEPTH).ceil())
            .clamp(1.0, MAX_SUBSTEPS);
        let dl = l / n;
        let ni = n as usize;
        for j in 0..ni {
            let s = k0.s as f64 + ds * ((j as f64 + 0.5) / n);
            let c = table.sample(s as f32);
            let alpha = 1.0 - (-(c[3] as f64) * density * dl).exp();
            let wgt = tr * alpha;
            r += wgt * c[0] as f64;
            g += wgt * c[1] as f64;
            b += wgt * c[2] as f64;
            tr *= 1.0 - alpha;
        }
        if tr < OPAQUE_T {
            break;
        }
    }
    [r as f32, g as f32, b as f32, (1.0 - tr) as f32]
}

pub fn emission_absorption(ls: &LsPri, rm: &RangeMax) -> Vec<Rgba> {
    let per_pixel = ls.per_pixel();
    per_pixel.par_iter().map(|k| composite_spline(k, rm)).collect()
}
