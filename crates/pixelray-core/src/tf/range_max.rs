//! Range-max over a TF table: `T_max(s1, s2)`, the largest opacity on `[s1, s2]` and, for MOP,
//! the colour where it is reached (seed ch. 7). The table is read as piecewise linear, so the
//! maximum is at `s1`, at `s2` or at an entry strictly between; the entries are answered by a
//! sparse table (O(1) query, n·log n entries). The seed's other tables come with the
//! projections issue.

use super::TfTable;

/// Which scalar wins when several reach the same maximum opacity (seed §7.3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TieRule {
    Smaller,
    Larger,
}

#[derive(Debug, Clone)]
pub struct RangeMax {
    table: TfTable,
    tie: TieRule,
    /// `levels[k][i]` = argmax entry index over `[i, i + 2^k)`.
    levels: Vec<Vec<u32>>,
}

impl RangeMax {
    pub fn new(table: TfTable, tie: TieRule) -> Self {
        let n = table.len();
        let mut levels = vec![(0..n as u32).collect::<Vec<_>>()];
        let mut w = 1;
        while 2 * w <= n {
            let prev = levels.last().unwrap();
            let cur: Vec<u32> = (0..=n - 2 * w).map(|i| better(&table, tie, prev[i], prev[i + w])).collect();
            levels.push(cur);
            w *= 2;
        }
        RangeMax { table, tie, levels }
    }
    pub fn table(&self) -> &TfTable {
        &self.table
    }
    /// Argmax entry over entries `[i, j]` (inclusive, `i ≤ j`).
    fn query_entries(&self, i: usize, j: usize) -> u32 {
        let len = j - i + 1;
        let k = usize::BITS as usize - 1 - len.leading_zeros() as usize;
        let l = &self.levels[k];
        better(&self.table, self.tie, l[i], l[j + 1 - (1 << k)])
    }
    /// Maximum opacity on `[s1, s2]` and the RGBA (not premultiplied) where it is reached.
    pub fn query(&self, s1: f32, s2: f32) -> [f32; 4] {
        let (s1, s2) = if s1 <= s2 { (s1, s2) } else { (s2, s1) };
        let n1 = (self.table.len() - 1) as f32;
        let a = self.table.sample(s1);
        let b = self.table.sample(s2);
        let lo = (s1.clamp(0.0, 1.0) * n1).floor() as usize + 1;
        let hi = (s2.clamp(0.0, 1.0) * n1).ceil() as usize;
        let hi = hi.saturating_sub(1);
        // Candidates in scalar order: s1, interior entries, s2.
        let mut best = a;
        if lo <= hi {
            let e = self.table.rgba[self.query_entries(lo, hi) as usize];
            if wins(e[3], best[3], self.tie) {
                best = e;
            }
        }
        if wins(b[3], best[3], self.tie) {
            best = b;
        }
        best
    }
    /// Maximum opacity only (MIP).
    #[inline]
    pub fn max_alpha(&self, s1: f32, s2: f32) -> f32 {
        self.query(s1, s2)[3]
    }
}

/// Whether a candidate met later (larger scalar) replaces the current best.
#[inline]
fn wins(cand: f32, best: f32, tie: TieRule) -> bool {
    match tie {
        TieRule::Smaller => cand > best,
        TieRule::Larger => cand >= best,
    }
}

#[inline]
fn better(t: &TfTable, tie: TieRule, i: u32, j: u32) -> u32 {
    // i < j always.
    if wins(t.rgba[j as usize][3], t.rgba[i as usize][3], tie) {
        j
    } else {
        i
    }
}

#[cfg(test)]
mod tests {
    use super::super::{TfPoint, TransferFunction};
    use super::*;
    use crate::spline::testing::Rng;

    fn brute(t: &TfTable, s1: f32, s2: f32, tie: TieRule) -> [f32; 4] {
        // Dense walk over the piecewise-linear table; candidates are the ends and entries.
        let n1 = (t.len() - 1) as f32;
        let mut cands = vec![s1];
        for i in 0..t.len() {
            let s = i as f32 / n1;
            if s > s1 && s < s2 && (i as f32) > s1 * n1 && (i as f32) < s2 * n1 {
                cands.push(s);
            }
        }
        cands.push(s2);
        let mut best = t.sample(cands[0]);
        for &c in &cands[1..] {
            let i = (c * n1).round() as usize;
            let v = if c != s1 && c != s2 { t.rgba[i] } else { t.sample(c) };
            if wins(v[3], best[3], tie) {
                best = v;
            }
        }
        best
    }

    #[test]
    fn matches_brute_force_with_tie_rules() {
        let mut rng = Rng(42);
        for case in 0..200 {
            let n = 2 + (rng.next_u64() % 300) as usize;
            // Quantised opacities make ties common.
            let pts: Vec<TfPoint> = (0..8)
                .map(|i| TfPoint {
                    s: i as f32 / 7.0,
                    rgba: [
                        rng.unit() as f32,
                        rng.unit() as f32,
                        rng.unit() as f32,
                        ((rng.unit() * 4.0).floor() / 4.0) as f32,
                    ],
                })
                .collect();
            let table = TransferFunction::new(pts, 1.0).unwrap().table(n).unwrap();
            for tie in [TieRule::Smaller, TieRule::Larger] {
                let rm = RangeMax::new(table.clone(), tie);
                for _ in 0..50 {
                    let (a, b) = (rng.unit() as f32, rng.unit() as f32);
                    let (s1, s2) = (a.min(b), a.max(b));
                    let q = rm.query(s1, s2);
                    let e = brute(&table, s1, s2, tie);
                    assert!((q[3] - e[3]).abs() < 1e-6, "case {case} {tie:?}: {q:?} vs {e:?}");
                    for c in 0..3 {
                        assert!((q[c] - e[c]).abs() < 1e-5, "case {case} {tie:?} colour: {q:?} vs {e:?}");
                    }
                }
            }
        }
    }
}
