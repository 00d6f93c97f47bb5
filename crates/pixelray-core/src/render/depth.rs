//! Depth functions `d(u)` for depth-shaded MIP (seed §8.2.1–8.2.2), over normalised depth
//! `u = t / D` with `D` the bounding-sphere diameter (0 at the image plane, 1 at the far end).

use crate::{Error, Result};

#[derive(Debug, Clone, PartialEq)]
pub enum DepthFunction {
    /// `d(u) = near + (far − near)·u`.
    Ramp { near: f32, far: f32 },
    /// `d(u) = exp(−density·u)`; used as a 64-piece linear spline by `dsmip`.
    Exponential { density: f32 },
    /// A linear spline through `(u, d)` points (constant beyond its ends).
    Spline(Vec<(f32, f32)>),
}

/// Pieces of the linear spline that stands for an exponential.
pub const EXP_PIECES: usize = 64;

/// The default depth function: a ramp from 1 at the front to 0.2 at the back.
pub const DEFAULT_RAMP: (f32, f32) = (1.0, 0.2);

impl Default for DepthFunction {
    fn default() -> Self {
        DepthFunction::Ramp {
            near: DEFAULT_RAMP.0,
            far: DEFAULT_RAMP.1,
        }
    }
}

impl DepthFunction {
    /// Its kind (`ramp`, `exponential`, `spline`) and numbers, as the bindings and the registry
    /// name them: (near, far), (density) or (u0, d0, u1, d1, ...).
    pub fn kind_params(&self) -> (&'static str, Vec<f32>) {
        match self {
            DepthFunction::Ramp { near, far } => ("ramp", vec![*near, *far]),
            DepthFunction::Exponential { density } => ("exponential", vec![*density]),
            DepthFunction::Spline(p) => ("spline", p.iter().flat_map(|&(u, d)| [u, d]).collect()),
        }
    }
    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidParameter(format!("depth function: {m}")));
        match self {
            DepthFunction::Ramp { near, far } => {
                if !(near.is_finite() && far.is_finite() && *near >= 0.0 && *far >= 0.0) {
                    return bad(format!("ramp ends {near}, {far} must be finite and ≥ 0"));
                }
            }
            DepthFunction::Exponential { density } => {
                if !(density.is_finite() && *density >= 0.0) {
                    return bad(format!("exponential density {density} must be finite and ≥ 0"));
                }
            }
            DepthFunction::Spline(p) => {
                if p.is_empty() {
                    return bad("a spline needs at least one point".into());
                }
                for (i, &(u, d)) in p.iter().enumerate() {
                    if !(u.is_finite() && d.is_finite() && (0.0..=1.0).contains(&u) && d >= 0.0) {
                        return bad(format!("point {i} ({u}, {d}) needs u in [0, 1] and a finite d ≥ 0"));
                    }
                    if i > 0 && u < p[i - 1].0 {
                        return bad(format!("points are not sorted by depth (point {i})"));
                    }
                }
            }
        }
        Ok(())
    }
    /// The exact value (the oracle's definition).
    pub fn eval(&self, u: f32) -> f32 {
        match self {
            DepthFunction::Ramp { near, far } => near + (far - near) * u,
            DepthFunction::Exponential { density } => (-density * u).exp(),
            DepthFunction::Spline(p) => eval_points(p, u),
        }
    }
    /// The linear spline the renderers use.
    pub fn points(&self) -> Vec<(f32, f32)> {
        match self {
            DepthFunction::Ramp { near, far } => vec![(0.0, *near), (1.0, *far)],
            DepthFunction::Exponential { .. } => (0..=EXP_PIECES)
                .map(|i| i as f32 / EXP_PIECES as f32)
                .map(|u| (u, self.eval(u)))
                .collect(),
            DepthFunction::Spline(p) => p.clone(),
        }
    }
    /// Non-increasing in depth: the front-most maximum wins, so traversal can stop early and
    /// the RLS-PRI gives the same image.
    pub fn is_decreasing(&self) -> bool {
        self.points().windows(2).all(|w| w[1].1 <= w[0].1)
    }
}

/// A depth function as its linear spline, with the queries the renderers need.
#[derive(Debug, Clone)]
pub struct DepthSpline {
    pub points: Vec<(f32, f32)>,
    pub decreasing: bool,
    /// A two-point spline: its points, and whether its depth span is exactly 1 (a ramp from
    /// 0 to 1, where the division by the span changes nothing).
    ramp: Option<([(f32, f32); 2], bool)>,
}

pub(crate) fn eval_points(p: &[(f32, f32)], u: f32) -> f32 {
    let i = p.partition_point(|q| q.0 <= u);
    if i == 0 {
        return p[0].1;
    }
    if i == p.len() {
        return p[p.len() - 1].1;
    }
    let (a, b) = (p[i - 1], p[i]);
    if b.0 <= a.0 {
        return b.1;
    }
    a.1 + (b.1 - a.1) * (u - a.0) / (b.0 - a.0)
}

impl DepthSpline {
    pub fn new(d: &DepthFunction) -> Self {
        let points = d.points();
        let ramp = match points[..] {
            [a, b] => Some(([a, b], b.0 - a.0 == 1.0)),
            _ => None,
        };
        DepthSpline {
            decreasing: d.is_decreasing(),
            points,
            ramp,
        }
    }
    #[inline(always)]
    pub fn eval(&self, u: f32) -> f32 {
        // A ramp (two points) without the search: the same arithmetic as `eval_points`.
        if let Some(([a, b], unit)) = self.ramp {
            // Inside a unit span (neither end nor NaN): the branch below, taken first.
            if unit && u >= a.0 && u < b.0 {
                return a.1 + (b.1 - a.1) * (u - a.0);
            }
            return if u < a.0 || u.is_nan() {
                a.1
            } else if u >= b.0 || b.0 <= a.0 {
                b.1
            } else if unit {
                a.1 + (b.1 - a.1) * (u - a.0)
            } else {
                a.1 + (b.1 - a.1) * (u - a.0) / (b.0 - a.0)
            };
        }
        eval_points(&self.points, u)
    }
    pub fn max_on(&self, u0: f32, u1: f32) -> f32 {
        let (u0, u1) = (u0.min(u1), u0.max(u1));
        let mut m = self.eval(u0).max(self.eval(u1));
        for &(u, d) in &self.points {
            if u > u0 && u < u1 {
                m = m.max(d);
            }
        }
        m
    }
    /// The knots strictly inside `(u0, u1)`, in order.
    /// Whether no knot lies strictly inside `(u0, u1)` (`d` is linear there): what
    /// [`Self::knots_inside`] finds empty, without a search for a two-point spline.
    #[inline]
    /// The two points of a ramp whose depth span is exactly 1, if it is one.
    pub fn unit_ramp(&self) -> Option<[(f32, f32); 2]> {
        self.ramp.filter(|r| r.1).map(|r| r.0)
    }
    pub fn linear_on(&self, u0: f32, u1: f32) -> bool {
        match self.ramp {
            Some(([a, b], _)) => {
                let inside = |u: f32| u0 < u && u < u1;
                !(inside(a.0) || inside(b.0))
            }
            None => self.knots_inside(u0, u1).next().is_none(),
        }
    }
    pub fn knots_inside(&self, u0: f32, u1: f32) -> impl Iterator<Item = f32> + '_ {
        let a = self.points.partition_point(|q| q.0 <= u0);
        self.points[a..].iter().map(|q| q.0).take_while(move |&u| u < u1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_evaluates_as_the_general_spline_does() {
        let ramps = [(1.0f32, 0.2f32), (0.3, 0.9), (0.5, 0.5), (1.0, 0.0)].map(|(near, far)| DepthFunction::Ramp { near, far });
        // Two points whose depth span is not 1 (the ramps' is).
        let spans = [(0.2f32, 0.9f32, 0.7f32, 0.1f32), (0.0, 0.3, 0.45, 0.8)]
            .map(|(u0, d0, u1, d1)| DepthFunction::Spline(vec![(u0, d0), (u1, d1)]));
        for f in ramps.iter().chain(&spans) {
            let d = DepthSpline::new(f);
            let (near, far) = (d.points[0].1, d.points[1].1);
            for i in -20..=1020 {
                let u = i as f32 / 1000.0;
                assert_eq!(d.eval(u).to_bits(), eval_points(&d.points, u).to_bits(), "ramp {near}→{far} at {u}");
            }
            assert_eq!(d.eval(f32::NAN), eval_points(&d.points, f32::NAN));
        }
        // A step: two points at the same depth.
        let d = DepthSpline::new(&DepthFunction::Spline(vec![(0.4, 1.0), (0.4, 0.2)]));
        for u in [0.0f32, 0.39, 0.4, 0.41, 1.0] {
            assert_eq!(d.eval(u), eval_points(&d.points, u), "step at {u}");
        }
    }

    #[test]
    fn linear_on_is_no_knot_inside() {
        let fs = [
            DepthFunction::Ramp { near: 1.0, far: 0.2 },
            DepthFunction::Spline(vec![(0.2, 0.9), (0.7, 0.1)]),
            DepthFunction::Spline(vec![(0.4, 1.0), (0.4, 0.2)]),
            DepthFunction::Spline(vec![(0.1, 1.0), (0.5, 0.6), (0.9, 0.0)]),
        ];
        for f in &fs {
            let d = DepthSpline::new(f);
            for i in -2..=12 {
                for j in i..=12 {
                    let (u0, u1) = (i as f32 / 10.0, j as f32 / 10.0);
                    assert_eq!(
                        d.linear_on(u0, u1),
                        d.knots_inside(u0, u1).next().is_none(),
                        "{f:?} on ({u0}, {u1})"
                    );
                }
            }
        }
    }
}
