//! The seed's interval tree table (§7.2.1.3): a complete binary tree over the entries in
//! breadth-first order (children of node `i` at `2i + 1`, `2i + 2`; leaves padded to a power
//! of two), each node holding the arg-max of its half-interval. A query walks down, splitting
//! the interval at node midpoints, collects the nodes it covers exactly (list R, in entry
//! order) and takes the best of them: O(log n), 2n − 1 nodes.

use super::{better, EntryIndex, TieRule};

const NONE: u32 = u32::MAX;

#[derive(Debug, Clone)]
pub struct TreeIndex {
    tie: TieRule,
    leaves: usize,
    node: Vec<u32>,
}

impl TreeIndex {
    pub fn new(key: &[f32], tie: TieRule) -> Self {
        let n = key.len();
        let p = n.next_power_of_two();
        let mut t = TreeIndex {
            tie,
            leaves: p,
            node: vec![NONE; 2 * p - 1],
        };
        t.update(key, 0, n - 1);
        t
    }
    #[inline]
    fn join(&self, key: &[f32], a: u32, b: u32) -> u32 {
        match (a, b) {
            (NONE, x) | (x, NONE) => x,
            _ => better(key, self.tie, a, b),
        }
    }
}

impl EntryIndex for TreeIndex {
    fn argmax(&self, key: &[f32], i: usize, j: usize) -> u32 {
        // Depth-first, left before right, so R comes out in entry order.
        let mut best = NONE;
        let mut stack: [(usize, usize, usize, usize, usize); 64] = [(0, 0, 0, 0, 0); 64];
        let mut sp = 0;
        stack[sp] = (0, 0, self.leaves - 1, i, j);
        sp += 1;
        while sp > 0 {
            sp -= 1;
            let (nd, l, r, qi, qj) = stack[sp];
            if qi == l && qj == r {
                best = self.join(key, best, self.node[nd]);
                continue;
            }
            let m = (l + r) / 2;
            // Push right first so that left is handled first.
            if qj > m {
                stack[sp] = (2 * nd + 2, m + 1, r, qi.max(m + 1), qj);
                sp += 1;
            }
            if qi <= m {
                stack[sp] = (2 * nd + 1, l, m, qi, qj.min(m));
                sp += 1;
            }
        }
        best
    }
    fn update(&mut self, key: &[f32], lo: usize, hi: usize) {
        let base = self.leaves - 1;
        for e in lo..=hi {
            self.node[base + e] = e as u32;
        }
        let (mut l, mut r) = (base + lo, base + hi);
        while l > 0 {
            l = (l - 1) / 2;
            r = (r - 1) / 2;
            for nd in l..=r {
                self.node[nd] = self.join(key, self.node[2 * nd + 1], self.node[2 * nd + 2]);
            }
        }
    }
    fn bytes(&self) -> usize {
        self.node.len() * 4
    }
}
