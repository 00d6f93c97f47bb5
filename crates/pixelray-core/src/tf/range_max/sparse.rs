//! Sparse table: `levels[k][i]` is the arg-max over entries `[i, i + 2^k)`; a query covers
//! `[i, j]` with two overlapping power-of-two windows (O(1), n·⌈log₂ n⌉ entries).

use super::{better, EntryIndex, TieRule};

#[derive(Debug, Clone)]
pub struct SparseIndex {
    tie: TieRule,
    levels: Vec<Vec<u32>>,
}

impl SparseIndex {
    pub fn new(key: &[f32], tie: TieRule) -> Self {
        let n = key.len();
        let mut levels = vec![(0..n as u32).collect::<Vec<_>>()];
        let mut w = 1;
        while 2 * w <= n {
            let prev = levels.last().expect("level 0 exists");
            let cur: Vec<u32> = (0..=n - 2 * w).map(|i| better(key, tie, prev[i], prev[i + w])).collect();
            levels.push(cur);
            w *= 2;
        }
        SparseIndex { tie, levels }
    }
}

impl EntryIndex for SparseIndex {
    fn argmax(&self, key: &[f32], i: usize, j: usize) -> u32 {
        let len = j - i + 1;
        let k = (usize::BITS - 1 - len.leading_zeros()) as usize;
        let l = &self.levels[k];
        // The left window's winner never lies right of the right window's (same tie rule).
        better(key, self.tie, l[i], l[j + 1 - (1 << k)])
    }
    fn update(&mut self, key: &[f32], lo: usize, hi: usize) {
        for k in 1..self.levels.len() {
            let half = 1usize << (k - 1);
            let w = 2 * half;
            let (done, rest) = self.levels.split_at_mut(k);
            let prev = &done[k - 1];
            let cur = &mut rest[0];
            let a = (lo + 1).saturating_sub(w);
            let b = hi.min(cur.len() - 1);
            for i in a..=b {
                cur[i] = better(key, self.tie, prev[i], prev[i + half]);
            }
        }
    }
    fn bytes(&self) -> usize {
        self.levels.iter().map(|l| l.len() * 4).sum()
    }
}
