//! What a TF edit builds for the MM modes (`mip`, `mop`, `minip`): the range-min table of
//! `minip`, and on few scalar levels the result of every level pair ([`LevelTable`]).

use super::*;

pub(crate) struct MmTables {
    rmin: Option<RangeMaxTable>,
    /// On few levels: the premultiplied result for every level pair.
    pub(super) level_table: Option<(usize, LevelTable)>,
}

/// The kind of range-max table an MM mode queries: with a level table it asks only
/// `levels` short queries, which the seed's sample table (built in O(n)) answers faster than
/// building an O(1)-query table would.
pub(super) fn table_kind(s: &Settings) -> TableKind {
    if s.mode.uses_mm() && s.table_levels().is_some() {
        TableKind::Sample
    } else {
        TableKind::Sparse
    }
}

impl MmTables {
    pub(super) fn new(rm: &RangeMaxTable, s: &Settings) -> Result<Self> {
        let rmin = match s.mode {
            Mode::Minip => Some(RangeMaxTable::new_min_of_kind(rm.table().clone(), s.tie, table_kind(s))?),
            _ => None,
        };
        let grey = |c: [f32; 4]| [c[3], c[3], c[3], 1.0];
        let level_table = s.table_levels().map(|l| match (s.mode, &rmin) {
            (Mode::Mop, _) => (l, level_table(rm, l, |c| [c[0] * c[3], c[1] * c[3], c[2] * c[3], c[3]])),
            (Mode::Minip, Some(rmin)) => (l, level_table(rmin, l, grey)),
            _ => (l, level_table(rm, l, grey)),
        });
        Ok(MmTables { rmin, level_table })
    }
    /// The premultiplied result for one non-empty `(min, max)` pair.
    #[inline]
    pub(super) fn classify(&self, rm: &RangeMaxTable, mode: Mode, lo: f32, hi: f32) -> Rgba {
        if let Some((l, table)) = &self.level_table {
            return table.at(level_index(lo, *l), level_index(hi, *l), *l);
        }
        match mode {
            Mode::Mip => mip::mip(rm, lo, hi),
            Mode::Mop => mop::mop(rm, lo, hi),
            _ => minip::minip(self.rmin.as_ref().expect("built for minip"), lo, hi),
        }
    }
}

/// The result of an MM mode for every pair of scalar levels `i ≤ j`: row `i` is a running
/// range-max from level `i`, extended level by level with the range-max of `[s_{j−1}, s_j]`,
/// so ties resolve as in the direct query. Every result is then one of `2L − 1` candidates
/// (the `L` level samples and the `L − 1` gaps), so the table keeps the candidates' colours
/// and, per pair (the upper triangle, row by row, [`pair_index`]), which one wins: two bytes
/// a pair, which a TF edit writes and a render reads from cache.
pub(super) struct LevelTable {
    /// Premultiplied results: level `i`'s sample at `i`, the gap `[s_{j−1}, s_j]` at `L − 1 + j`.
    pub(super) cand: Vec<Rgba>,
    pub(super) win: Vec<u16>,
}

pub(super) fn level_table(rm: &RangeMaxTable, l: usize, f: impl Fn([f32; 4]) -> Rgba) -> LevelTable {
    let s = |i: usize| i as f32 / (l - 1) as f32;
    let start: Vec<[f32; 4]> = (0..l).map(|i| rm.table().sample(s(i))).collect();
    let gaps: Vec<[f32; 4]> = (1..l).map(|j| rm.query(s(j - 1), s(j))).collect();
    let tie = rm.tie();
    let key = |c: &[f32; 4]| if rm.is_min() { -c[3] } else { c[3] };
    let mut win = vec![0u16; pair_count(l)];
    // The rows of the upper triangle (j ≥ i), in parallel: a TF edit waits for this table.
    let mut rows = Vec::with_capacity(l);
    let mut rest = &mut win[..];
    for i in 0..l {
        let (row, tail) = rest.split_at_mut(l - i);
        rows.push(row);
        rest = tail;
    }
    rows.into_par_iter().enumerate().for_each(|(i, row)| {
        let (mut best, mut at) = (start[i], i as u16);
        row[0] = at;
        for j in i + 1..l {
            let g = gaps[j - 1];
            if crate::tf::wins(key(&g), key(&best), tie) {
                (best, at) = (g, (l - 1 + j) as u16);
            }
            row[j - i] = at;
        }
    });
    let cand = start.iter().chain(&gaps).map(|&c| f(c)).collect();
    LevelTable { cand, win }
}

impl LevelTable {
    #[inline]
    pub(super) fn at(&self, i: usize, j: usize, l: usize) -> Rgba {
        self.cand[self.win[pair_index(i, j, l)] as usize]
    }
    /// Every pixel from its level pair ([`level_pairs`]): one read of two bytes and one of a
    /// small candidate table, in chunks large enough to amortise the threads.
    pub(super) fn render<P: OutPixel>(&self, pairs: &[u32], out: &mut [P]) {
        let cand: Vec<P> = self.cand.iter().map(|&c| P::from_rgba(c)).collect();
        const CHUNK: usize = 16384;
        out.par_chunks_mut(CHUNK).zip(pairs.par_chunks(CHUNK)).for_each(|(o, p)| {
            for (o, &p) in o.iter_mut().zip(p) {
                *o = if p == NO_PAIR {
                    P::CLEAR
                } else {
                    cand[self.win[p as usize] as usize]
                };
            }
        });
    }
}
