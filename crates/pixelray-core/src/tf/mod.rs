//! Transfer functions (seed §6.2): RGBA over the normalised scalar `[0, 1]`.
//!
//! A [`TransferFunction`] is a knot list (`T_lin`); [`TfTable`] is its uniform sampling
//! (`T_const`, read with linear interpolation between entries). Colour is emitted radiance,
//! `a` is an opacity level in `[0, 1]`: the extinction coefficient per unit world length is
//! `a × density_scale` (sampling-rate independent, DESIGN.md §3). MIP shows `a` as grey.

pub mod levels;
pub mod pair_sums;
pub mod preint;
mod range_max;
pub use range_max::{wins, RangeMaxTable, SplineRangeMax, TableKind, TieRule, MAX_INDEX_ENTRIES};

use crate::{Error, Result};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TfPoint {
    pub s: f32,
    pub rgba: [f32; 4],
}

#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    points: Vec<TfPoint>,
    pub density_scale: f32,
}

impl TransferFunction {
    /// Knots must be non-empty, sorted by `s` (equal `s` makes a step), and all values in
    /// `[0, 1]`; `density_scale` finite and ≥ 0.
    pub fn new(points: Vec<TfPoint>, density_scale: f64) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::InvalidTransferFunction("it has no points".into()));
        }
        for (i, p) in points.iter().enumerate() {
            if !(p.s.is_finite() && (0.0..=1.0).contains(&p.s)) {
                return Err(Error::InvalidTransferFunction(format!(
                    "point {i} has scalar {} outside [0, 1]",
                    p.s
                )));
            }
            if let Some(v) = p.rgba.iter().find(|v| !(v.is_finite() && (0.0..=1.0).contains(*v))) {
                return Err(Error::InvalidTransferFunction(format!(
                    "point {i} has colour/opacity value {v} outside [0, 1]"
                )));
            }
            if i > 0 && p.s < points[i - 1].s {
                return Err(Error::InvalidTransferFunction(format!(
                    "points are not sorted by scalar (point {i} at {} comes after {})",
                    p.s,
                    points[i - 1].s
                )));
            }
        }
        if !(density_scale.is_finite() && density_scale >= 0.0) {
            return Err(Error::InvalidTransferFunction(format!(
                "density scale {density_scale} must be finite and ≥ 0"
            )));
        }
        Ok(TransferFunction {
            points,
            density_scale: density_scale as f32,
        })
    }
    pub fn points(&self) -> &[TfPoint] {
        &self.points
    }
    /// Piecewise-linear value at `s` (constant beyond the end points; right value at a step).
    pub fn eval(&self, s: f32) -> [f32; 4] {
        let p = &self.points;
        let i = p.partition_point(|q| q.s <= s);
        if i == 0 {
            return p[0].rgba;
        }
        if i == p.len() {
            return p[p.len() - 1].rgba;
        }
        let (a, b) = (p[i - 1], p[i]);
        let w = (s - a.s) / (b.s - a.s);
        let mut o = [0.0; 4];
        for (c, oc) in o.iter_mut().enumerate() {
            *oc = a.rgba[c] + (b.rgba[c] - a.rgba[c]) * w;
        }
        o
    }
    /// Uniform table of `n` entries at `s = i / (n - 1)`.
    pub fn table(&self, n: usize) -> Result<TfTable> {
        if !(2..=65536).contains(&n) {
            return Err(Error::InvalidTransferFunction(format!("table size {n} must be 2..65536")));
        }
        let rgba = (0..n).map(|i| self.eval(i as f32 / (n - 1) as f32)).collect();
        Ok(TfTable {
            rgba,
            density_scale: self.density_scale,
        })
    }
}

/// `T_const`: a uniform table read with linear interpolation.
#[derive(Debug, Clone, PartialEq)]
pub struct TfTable {
    pub rgba: Vec<[f32; 4]>,
    pub density_scale: f32,
}

impl TfTable {
    pub fn len(&self) -> usize {
        self.rgba.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rgba.is_empty()
    }
    #[inline]
    pub fn sample(&self, s: f32) -> [f32; 4] {
        let n1 = (self.rgba.len() - 1) as f32;
        let x = (s.clamp(0.0, 1.0)) * n1;
        let i = (x as usize).min(self.rgba.len() - 2);
        let w = x - i as f32;
        let (a, b) = (self.rgba[i], self.rgba[i + 1]);
        [
            a[0] + (b[0] - a[0]) * w,
            a[1] + (b[1] - a[1]) * w,
            a[2] + (b[2] - a[2]) * w,
            a[3] + (b[3] - a[3]) * w,
        ]
    }
}

/// Random TF tables for property tests.
#[cfg(test)]
pub(crate) mod testing {
    use super::{TfPoint, TfTable, TransferFunction};
    use crate::spline::testing::Rng;

    /// `n` entries from 2–11 evenly spaced knots of random colour; quantised opacities make
    /// ties, plateaus and turns common.
    pub(crate) fn random_table(rng: &mut Rng, n: usize) -> TfTable {
        let k = 2 + (rng.next_u64() % 10) as usize;
        let pts: Vec<TfPoint> = (0..k)
            .map(|i| TfPoint {
                s: i as f32 / (k - 1) as f32,
                rgba: [
                    rng.unit() as f32,
                    rng.unit() as f32,
                    rng.unit() as f32,
                    ((rng.unit() * 4.0).floor() / 4.0) as f32,
                ],
            })
            .collect();
        TransferFunction::new(pts, 1.0).unwrap().table(n).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: f32, a: f32) -> TfPoint {
        TfPoint {
            s,
            rgba: [1.0, 0.5, 0.0, a],
        }
    }

    #[test]
    fn eval_is_piecewise_linear_with_steps() {
        let tf = TransferFunction::new(vec![p(0.2, 0.0), p(0.4, 1.0), p(0.4, 0.5), p(1.0, 0.5)], 1.0).unwrap();
        assert_eq!(tf.eval(0.0)[3], 0.0);
        assert!((tf.eval(0.3)[3] - 0.5).abs() < 1e-6);
        assert_eq!(tf.eval(0.4)[3], 0.5);
        assert_eq!(tf.eval(0.9)[3], 0.5);
        let t = tf.table(11).unwrap();
        assert!((t.sample(0.3)[3] - 0.5).abs() < 1e-5);
    }

    #[test]
    fn malformed_tfs_are_errors() {
        assert!(TransferFunction::new(vec![], 1.0).is_err());
        assert!(TransferFunction::new(vec![p(0.5, 0.0), p(0.2, 0.0)], 1.0).is_err());
        assert!(TransferFunction::new(vec![p(1.5, 0.0)], 1.0).is_err());
        assert!(TransferFunction::new(vec![p(0.5, f32::NAN)], 1.0).is_err());
        assert!(TransferFunction::new(vec![p(0.5, 2.0)], 1.0).is_err());
        assert!(TransferFunction::new(vec![p(0.5, 0.1)], -1.0).is_err());
        let tf = TransferFunction::new(vec![p(0.5, 0.1)], 1.0).unwrap();
        assert!(tf.table(1).is_err());
    }
}
