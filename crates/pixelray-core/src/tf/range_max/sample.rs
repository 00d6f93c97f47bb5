//! The seed's sample table (§7.2.1.1): the samples themselves plus a *maxima array* of the
//! entries that are local maxima (`T[i−1] < T[i] > T[i+1]`, or the left or right end of a
//! plateau). A query binary-searches the first local maximum inside the interval and scans
//! the ones up to its end, with the two end entries as further candidates.

use super::{better, EntryIndex, TieRule};

#[derive(Debug, Clone)]
pub struct SampleIndex {
    tie: TieRule,
    maxima: Vec<u32>,
}

fn is_local_max(key: &[f32], i: usize) -> bool {
    if i == 0 || i + 1 >= key.len() {
        return false; // only ever an interval end, which is a candidate anyway
    }
    let (a, b, c) = (key[i - 1], key[i], key[i + 1]);
    // A peak, or the left (rising into it) or right (falling out of it) end of a plateau.
    (a < b && c <= b) || (a == b && b > c)
}

impl SampleIndex {
    pub fn new(key: &[f32], tie: TieRule) -> Self {
        let maxima = (0..key.len()).filter(|&i| is_local_max(key, i)).map(|i| i as u32).collect();
        SampleIndex { tie, maxima }
    }
}

impl EntryIndex for SampleIndex {
    fn argmax(&self, key: &[f32], i: usize, j: usize) -> u32 {
        let mut best = i as u32;
        let start = self.maxima.partition_point(|&m| (m as usize) <= i);
        for &m in &self.maxima[start..] {
            if m as usize >= j {
                break;
            }
            best = better(key, self.tie, best, m);
        }
        if j > i {
            best = better(key, self.tie, best, j as u32);
        }
        best
    }
    fn update(&mut self, key: &[f32], lo: usize, hi: usize) {
        // Flags can change on the edited entries and their two neighbours.
        let a = lo.saturating_sub(1);
        let b = (hi + 1).min(key.len() - 1);
        let from = self.maxima.partition_point(|&m| (m as usize) < a);
        let to = self.maxima.partition_point(|&m| (m as usize) <= b);
        let fresh: Vec<u32> = (a..=b).filter(|&i| is_local_max(key, i)).map(|i| i as u32).collect();
        self.maxima.splice(from..to, fresh);
    }
    fn bytes(&self) -> usize {
        self.maxima.len() * 4
    }
}
