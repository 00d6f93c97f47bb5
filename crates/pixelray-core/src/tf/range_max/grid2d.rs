//! A full n × n arg-max grid, `grid[i·n + j]` for `i ≤ j`: what a GPU samples as one 2D
//! integer texture (one texel fetch per query). Row `i` is a running arg-max from entry `i`.

use super::{better, EntryIndex, TieRule};

#[derive(Debug, Clone)]
pub struct Grid2dIndex {
    tie: TieRule,
    n: usize,
    arg: Vec<u16>,
}

impl Grid2dIndex {
    pub fn new(key: &[f32], tie: TieRule) -> Self {
        let n = key.len();
        let mut g = Grid2dIndex {
            tie,
            n,
            arg: vec![0; n * n],
        };
        for i in 0..n {
            g.row_from(key, i, i, None);
        }
        g
    }
    /// Recompute row `i` from column `j0` on. Past the edited entries `[lo, hi]` a row can
    /// stop at the first unchanged value that is not itself an edited entry: from there on
    /// it depends only on unchanged keys.
    fn row_from(&mut self, key: &[f32], i: usize, j0: usize, edited: Option<(usize, usize)>) {
        let n = self.n;
        let row = &mut self.arg[i * n..(i + 1) * n];
        let mut j = j0;
        if j == i {
            row[i] = i as u16;
            j += 1;
        }
        while j < n {
            let v = better(key, self.tie, row[j - 1] as u32, j as u32) as u16;
            if let Some((lo, hi)) = edited {
                if j > hi && row[j] == v && !(lo..=hi).contains(&(v as usize)) {
                    return;
                }
            }
            row[j] = v;
            j += 1;
        }
    }
}

impl EntryIndex for Grid2dIndex {
    fn argmax(&self, _key: &[f32], i: usize, j: usize) -> u32 {
        self.arg[i * self.n + j] as u32
    }
    fn update(&mut self, key: &[f32], lo: usize, hi: usize) {
        for i in 0..=hi {
            self.row_from(key, i, i.max(lo), Some((lo, hi)));
        }
    }
    fn bytes(&self) -> usize {
        self.arg.len() * 2
    }
}
