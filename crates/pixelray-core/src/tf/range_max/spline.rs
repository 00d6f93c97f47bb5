//! Range-max on the TF's knot list (`T_lin`, seed §7.2.2). The maximum of a linear spline on
//! `[s1, s2]` is at `s1`, at `s2` or at a knot strictly between; the knots that can be it
//! are the local maxima of the knot sequence (kept in a maxima array), found by a binary
//! search and a scan. At a step (two knots at one scalar) both values are knots, so the
//! answer is the supremum over the interval.

use super::{wins, TieRule};
use crate::tf::{TfPoint, TransferFunction};
use crate::{Error, Result};

#[derive(Debug, Clone)]
pub struct SplineRangeMax {
    tf: TransferFunction,
    tie: TieRule,
    /// Indices of knots that are local maxima (beyond the ends the TF is constant).
    maxima: Vec<u32>,
}

fn is_local_max(p: &[TfPoint], i: usize) -> bool {
    let a = |k: usize| p[k].rgba[3];
    let b = a(i);
    let prev = if i == 0 { b } else { a(i - 1) };
    let next = if i + 1 == p.len() { b } else { a(i + 1) };
    (prev < b && next <= b) || (prev == b && b > next) || p.len() == 1
}

impl SplineRangeMax {
    pub fn new(tf: TransferFunction, tie: TieRule) -> Self {
        let p = tf.points();
        let maxima = (0..p.len()).filter(|&i| is_local_max(p, i)).map(|i| i as u32).collect();
        SplineRangeMax { tf, tie, maxima }
    }
    pub fn transfer_function(&self) -> &TransferFunction {
        &self.tf
    }
    pub fn bytes(&self) -> usize {
        self.tf.points().len() * 20 + self.maxima.len() * 4
    }
    /// RGBA (not premultiplied) where the largest opacity on `[s1, s2]` is reached.
    pub fn query(&self, s1: f32, s2: f32) -> [f32; 4] {
        let (s1, s2) = if s1 <= s2 { (s1, s2) } else { (s2, s1) };
        let p = self.tf.points();
        let mut best = self.tf.eval(s1);
        let start = self.maxima.partition_point(|&m| p[m as usize].s <= s1);
        for &m in &self.maxima[start..] {
            let k = p[m as usize];
            if k.s >= s2 {
                break;
            }
            if wins(k.rgba[3], best[3], self.tie) {
                best = k.rgba;
            }
        }
        let b = self.tf.eval(s2);
        if wins(b[3], best[3], self.tie) {
            best = b;
        }
        best
    }
    /// The TF changed to `new` on the scalar range `[s_lo, s_hi]` (knots outside it are the
    /// same and in the same order): recompute the maxima flags of the knots there and of
    /// their neighbours, keep the rest (shifted by the change in knot count).
    pub fn update(&mut self, new: TransferFunction, s_lo: f32, s_hi: f32) -> Result<()> {
        let old = self.tf.points();
        let np = new.points();
        let old_in = |p: &[TfPoint]| (p.partition_point(|k| k.s < s_lo), p.partition_point(|k| k.s <= s_hi));
        let (oa, ob) = old_in(old);
        let (na, nb) = old_in(np);
        if oa != na || old.len() - ob != np.len() - nb || old[..oa] != np[..na] || old[ob..] != np[nb..] {
            return Err(Error::InvalidTransferFunction(format!(
                "the new transfer function differs from the old one outside [{s_lo}, {s_hi}]"
            )));
        }
        let shift = nb as i64 - ob as i64;
        // Flags change on [a, b) of the new knots: the edited ones and one neighbour each side.
        let a = na.saturating_sub(1);
        let b = (nb + 1).min(np.len());
        let ob1 = (ob + 1).min(old.len());
        let from = self.maxima.partition_point(|&m| (m as usize) < a);
        let to = self.maxima.partition_point(|&m| (m as usize) < ob1);
        let fresh: Vec<u32> = (a..b).filter(|&i| is_local_max(np, i)).map(|i| i as u32).collect();
        let tail: Vec<u32> = self.maxima[to..].iter().map(|&m| (m as i64 + shift) as u32).collect();
        self.maxima.truncate(from);
        self.maxima.extend(fresh);
        self.maxima.extend(tail.into_iter().filter(|&m| m as usize >= b));
        self.tf = new;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spline::testing::Rng;

    fn random_tf(rng: &mut Rng, k: usize) -> TransferFunction {
        let mut s: Vec<f32> = (0..k).map(|_| ((rng.unit() * 20.0).floor() / 20.0) as f32).collect();
        s.sort_by(f32::total_cmp);
        let pts = s
            .into_iter()
            .map(|s| TfPoint {
                s,
                rgba: [
                    rng.unit() as f32,
                    rng.unit() as f32,
                    rng.unit() as f32,
                    ((rng.unit() * 4.0).floor() / 4.0) as f32,
                ],
            })
            .collect();
        TransferFunction::new(pts, 1.0).unwrap()
    }

    fn brute(tf: &TransferFunction, s1: f32, s2: f32, tie: TieRule) -> [f32; 4] {
        let mut best = tf.eval(s1);
        for k in tf.points() {
            if k.s > s1 && k.s < s2 && wins(k.rgba[3], best[3], tie) {
                best = k.rgba;
            }
        }
        let b = tf.eval(s2);
        if wins(b[3], best[3], tie) {
            best = b;
        }
        best
    }

    #[test]
    fn matches_brute_force_and_bounds_dense_sampling() {
        let mut rng = Rng(77);
        for _ in 0..200 {
            let k = 1 + (rng.next_u64() % 12) as usize;
            let tf = random_tf(&mut rng, k);
            for tie in [TieRule::Smaller, TieRule::Larger] {
                let rm = SplineRangeMax::new(tf.clone(), tie);
                for _ in 0..30 {
                    let (s1, s2) = rng.interval();
                    let q = rm.query(s1, s2);
                    assert_eq!(q, brute(&tf, s1, s2, tie));
                    for i in 0..=64 {
                        let s = s1 + (s2 - s1) * i as f32 / 64.0;
                        assert!(tf.eval(s)[3] <= q[3] + 1e-6);
                    }
                }
            }
        }
    }

    #[test]
    fn update_equals_rebuild() {
        let mut rng = Rng(3);
        for _ in 0..200 {
            let k = 2 + (rng.next_u64() % 10) as usize;
            let old = random_tf(&mut rng, k);
            let (a, b) = (rng.unit() as f32, rng.unit() as f32);
            let (lo, hi) = (a.min(b), a.max(b));
            // Replace the knots inside [lo, hi] by fresh ones inside it.
            let k = (rng.next_u64() % 5) as usize + 1;
            let fresh = random_tf(&mut rng, k);
            let mut pts: Vec<TfPoint> = old.points().iter().copied().filter(|k| k.s < lo || k.s > hi).collect();
            pts.extend(
                fresh
                    .points()
                    .iter()
                    .map(|k| TfPoint {
                        s: lo + (hi - lo) * k.s,
                        ..*k
                    })
                    .filter(|k| k.s >= lo && k.s <= hi),
            );
            pts.sort_by(|x, y| x.s.total_cmp(&y.s));
            if pts.is_empty() {
                continue;
            }
            let new = TransferFunction::new(pts, 1.0).unwrap();
            for tie in [TieRule::Smaller, TieRule::Larger] {
                let mut inc = SplineRangeMax::new(old.clone(), tie);
                inc.update(new.clone(), lo, hi).unwrap();
                let full = SplineRangeMax::new(new.clone(), tie);
                assert_eq!(inc.maxima, full.maxima, "edit [{lo}, {hi}]");
            }
        }
    }
}
