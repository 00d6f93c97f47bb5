//! The seed's interval table (§7.2.1.2): the arg-max of every entry interval, ordered by
//! length and then by start, so interval `[i, j]` of length `L = j − i + 1` sits at
//! `(L − 1)(n + 1) − (L − 1)L/2 + i`. O(1) query, (n² + n)/2 entries of 2 bytes.

use super::{better, EntryIndex, TieRule};

#[derive(Debug, Clone)]
pub struct IntervalIndex {
    tie: TieRule,
    n: usize,
    arg: Vec<u16>,
}

#[inline]
fn offset(n: usize, len: usize) -> usize {
    let l = len - 1;
    l * (n + 1) - l * len / 2
}

impl IntervalIndex {
    pub fn new(key: &[f32], tie: TieRule) -> Self {
        let n = key.len();
        let mut t = IntervalIndex {
            tie,
            n,
            arg: vec![0; n * (n + 1) / 2],
        };
        t.fill(key, 0, n - 1);
        t
    }
    /// Recompute every interval that meets entries `[lo, hi]`, shortest first: an interval of
    /// length L is its first L − 1 entries (already done) joined with its last entry.
    fn fill(&mut self, key: &[f32], lo: usize, hi: usize) {
        let n = self.n;
        for i in lo..=hi {
            self.arg[i] = i as u16;
        }
        for len in 2..=n {
            let (o, op) = (offset(n, len), offset(n, len - 1));
            let a = (lo + 1).saturating_sub(len);
            let b = hi.min(n - len);
            for i in a..=b {
                let prev = self.arg[op + i] as u32;
                self.arg[o + i] = better(key, self.tie, prev, (i + len - 1) as u32) as u16;
            }
        }
    }
}

impl EntryIndex for IntervalIndex {
    fn argmax(&self, _key: &[f32], i: usize, j: usize) -> u32 {
        self.arg[offset(self.n, j - i + 1) + i] as u32
    }
    fn update(&mut self, key: &[f32], lo: usize, hi: usize) {
        self.fill(key, lo, hi);
    }
    fn bytes(&self) -> usize {
        self.arg.len() * 2
    }
}
