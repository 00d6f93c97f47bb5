//! Range-max tables `T_max(s1, s2)` (seed §7.2): the largest opacity of the TF on `[s1, s2]`
//! and, for MOP, the RGBA where it is reached, with the user's tie rule (§7.3.1).
//!
//! A uniform TF table (`T_const`) is read with linear interpolation, so the maximum on
//! `[s1, s2]` is at `s1`, at `s2` or at an entry strictly between. [`RangeMaxTable`] does the
//! two end points itself and asks an *entry index* for the arg-max over the entries between:
//!
//! | kind | query | entries |
//! |---|---|---|
//! | [`TableKind::Sample`] (seed's sample table: samples + local-maxima array) | O(log m + k) | n + m |
//! | [`TableKind::Interval`] (seed's interval table) | O(1) | (n² + n) / 2 |
//! | [`TableKind::Tree`] (seed's interval tree, breadth-first) | O(log n) | 2n − 1 |
//! | [`TableKind::Sparse`] (sparse table, beyond the seed; the default) | O(1) | n·⌈log₂ n⌉ |
//! | [`TableKind::Grid2d`] (n × n texture a GPU samples, beyond the seed) | O(1) | n² |
//!
//! Every index can be updated in place when the TF changes on a sub-range of entries
//! (seed §7.2.3); the tests check each update equals a full rebuild. The knot-list form
//! (`T_lin`, §7.2.2) is [`SplineRangeMax`].
//!
//! Minimum-intensity projection uses the same machinery over negated opacities
//! ([`RangeMaxTable::new_min`]).

mod grid2d;
mod interval;
mod sample;
mod sparse;
mod spline;
mod tree;

pub use spline::SplineRangeMax;

use super::TfTable;
use crate::{Error, Result};

/// Which scalar wins when several reach the same maximum opacity (seed §7.3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TieRule {
    Smaller,
    Larger,
}

impl TieRule {
    pub const ALL: [TieRule; 2] = [TieRule::Smaller, TieRule::Larger];
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "smaller" => Ok(TieRule::Smaller),
            "larger" => Ok(TieRule::Larger),
            _ => Err(Error::InvalidParameter(format!(
                "unknown tie rule '{s}' (expected smaller or larger)"
            ))),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            TieRule::Smaller => "smaller",
            TieRule::Larger => "larger",
        }
    }
}

/// The entry-index structures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TableKind {
    Sample,
    Interval,
    Tree,
    Sparse,
    Grid2d,
}

impl TableKind {
    pub const ALL: [TableKind; 5] = [
        TableKind::Sample,
        TableKind::Interval,
        TableKind::Tree,
        TableKind::Sparse,
        TableKind::Grid2d,
    ];
    pub fn name(self) -> &'static str {
        match self {
            TableKind::Sample => "sample",
            TableKind::Interval => "interval",
            TableKind::Tree => "tree",
            TableKind::Sparse => "sparse",
            TableKind::Grid2d => "grid2d",
        }
    }
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL.iter().copied().find(|k| k.name() == s).ok_or_else(|| {
            Error::InvalidParameter(format!(
                "unknown range-max table '{s}' (expected sample, interval, tree, sparse or grid2d)"
            ))
        })
    }
    /// Entries (not bytes) the index of an `n`-entry table holds, as the seed's Table 1 counts.
    pub fn entries(self, n: usize) -> u64 {
        let n = n as u64;
        match self {
            TableKind::Sample => n, // plus the maxima array, at most n / 2
            TableKind::Interval => (n * n + n) / 2,
            TableKind::Tree => 2 * n.next_power_of_two() - 1,
            TableKind::Sparse => n * (64 - n.leading_zeros() as u64),
            TableKind::Grid2d => n * n,
        }
    }
}

/// Most index entries a table may hold (a 2 GiB interval table for 65,536 entries is refused).
pub const MAX_INDEX_ENTRIES: u64 = 1 << 28;

/// Whether the candidate `j` met later (larger scalar) replaces the current best `i`.
#[inline]
pub fn wins(cand: f32, best: f32, tie: TieRule) -> bool {
    match tie {
        TieRule::Smaller => cand > best,
        TieRule::Larger => cand >= best,
    }
}

/// The winner of entries `i < j` under the tie rule.
#[inline]
pub(crate) fn better(key: &[f32], tie: TieRule, i: u32, j: u32) -> u32 {
    if wins(key[j as usize], key[i as usize], tie) {
        j
    } else {
        i
    }
}

/// An arg-max index over the entries of a key array.
pub(crate) trait EntryIndex: Send + Sync + std::fmt::Debug {
    /// Arg-max entry over `[i, j]` (inclusive, `i ≤ j`), ties by the rule.
    fn argmax(&self, key: &[f32], i: usize, j: usize) -> u32;
    /// `key` changed on entries `[lo, hi]`: bring the index up to date.
    fn update(&mut self, key: &[f32], lo: usize, hi: usize);
    fn bytes(&self) -> usize;
}

fn make_index(kind: TableKind, key: &[f32], tie: TieRule) -> Result<Box<dyn EntryIndex>> {
    let n = key.len();
    if kind.entries(n) > MAX_INDEX_ENTRIES {
        return Err(Error::InvalidParameter(format!(
            "a {} table over {n} entries would hold {} entries (at most {MAX_INDEX_ENTRIES}); use a smaller table or another kind",
            kind.name(),
            kind.entries(n)
        )));
    }
    Ok(match kind {
        TableKind::Sample => Box::new(sample::SampleIndex::new(key, tie)),
        TableKind::Interval => Box::new(interval::IntervalIndex::new(key, tie)),
        TableKind::Tree => Box::new(tree::TreeIndex::new(key, tie)),
        TableKind::Sparse => Box::new(sparse::SparseIndex::new(key, tie)),
        TableKind::Grid2d => Box::new(grid2d::Grid2dIndex::new(key, tie)),
    })
}

/// `T_max(s1, s2)` over a uniform TF table.
#[derive(Debug)]
pub struct RangeMaxTable {
    table: TfTable,
    tie: TieRule,
    kind: TableKind,
    /// Opacity (or its negation for a range-min table) per entry.
    key: Vec<f32>,
    negate: bool,
    index: Box<dyn EntryIndex>,
}

impl Clone for RangeMaxTable {
    fn clone(&self) -> Self {
        // Rebuilding is exact and cheap next to everything that clones a table.
        let mut t = Self::build(self.table.clone(), self.tie, self.kind, self.negate).expect("same table builds again");
        t.key.clone_from(&self.key);
        t
    }
}

impl RangeMaxTable {
    /// A range-max table of `kind` (the default kind is [`TableKind::Sparse`]).
    pub fn new(table: TfTable, tie: TieRule, kind: TableKind) -> Result<Self> {
        Self::build(table, tie, kind, false)
    }
    /// The sparse table, which every kind equals.
    pub fn sparse(table: TfTable, tie: TieRule) -> Self {
        Self::build(table, tie, TableKind::Sparse, false).expect("a sparse table always fits")
    }
    /// The range-*min* of the opacity (MinIP), ties by the same rule.
    pub fn new_min(table: TfTable, tie: TieRule) -> Self {
        Self::build(table, tie, TableKind::Sparse, true).expect("a sparse table always fits")
    }
    /// The range-min with an index of `kind`.
    pub fn new_min_of_kind(table: TfTable, tie: TieRule, kind: TableKind) -> Result<Self> {
        Self::build(table, tie, kind, true)
    }
    fn build(table: TfTable, tie: TieRule, kind: TableKind, negate: bool) -> Result<Self> {
        let key: Vec<f32> = table.rgba.iter().map(|c| if negate { -c[3] } else { c[3] }).collect();
        let index = make_index(kind, &key, tie)?;
        Ok(RangeMaxTable {
            table,
            tie,
            kind,
            key,
            negate,
            index,
        })
    }
    pub fn table(&self) -> &TfTable {
        &self.table
    }
    pub fn kind(&self) -> TableKind {
        self.kind
    }
    pub fn tie(&self) -> TieRule {
        self.tie
    }
    /// Whether this is a range-min table.
    pub fn is_min(&self) -> bool {
        self.negate
    }
    /// Bytes of the index plus the sample array (RGBA f32 per entry).
    pub fn bytes(&self) -> usize {
        self.index.bytes() + self.table.len() * 16
    }
    /// Replace entries `[lo, hi]` of the TF table by `new` (same size) and update the index
    /// incrementally (seed §7.2.3). `new` must differ from the old table only on `[lo, hi]`.
    pub fn update(&mut self, new: &TfTable, lo: usize, hi: usize) -> Result<()> {
        if new.len() != self.table.len() || lo > hi || hi >= new.len() {
            return Err(Error::InvalidParameter(format!(
                "an update needs a table of {} entries and a range inside it, got {} entries and [{lo}, {hi}]",
                self.table.len(),
                new.len()
            )));
        }
        self.table.rgba[lo..=hi].copy_from_slice(&new.rgba[lo..=hi]);
        self.table.density_scale = new.density_scale;
        for e in lo..=hi {
            let a = self.table.rgba[e][3];
            self.key[e] = if self.negate { -a } else { a };
        }
        self.index.update(&self.key, lo, hi);
        Ok(())
    }
    /// Arg-max entry over `[i, j]` (tests and benchmarks).
    pub fn argmax_entries(&self, i: usize, j: usize) -> u32 {
        self.index.argmax(&self.key, i, j)
    }
    /// The RGBA (not premultiplied) where the largest opacity on `[s1, s2]` is reached (the
    /// smallest for a range-min table).
    pub fn query(&self, s1: f32, s2: f32) -> [f32; 4] {
        let (s1, s2) = if s1 <= s2 { (s1, s2) } else { (s2, s1) };
        let n1 = (self.table.len() - 1) as f32;
        let a = self.table.sample(s1);
        let b = self.table.sample(s2);
        let key = |c: &[f32; 4]| if self.negate { -c[3] } else { c[3] };
        let lo = (s1.clamp(0.0, 1.0) * n1).floor() as usize + 1;
        let hi = ((s2.clamp(0.0, 1.0) * n1).ceil() as usize).saturating_sub(1);
        // Candidates in scalar order: s1, the entries strictly inside, s2.
        let mut best = a;
        if lo <= hi {
            let e = self.table.rgba[self.index.argmax(&self.key, lo, hi) as usize];
            if wins(key(&e), key(&best), self.tie) {
                best = e;
            }
        }
        if wins(key(&b), key(&best), self.tie) {
            best = b;
        }
        best
    }
    /// The maximum (or minimum) opacity only.
    #[inline]
    pub fn max_alpha(&self, s1: f32, s2: f32) -> f32 {
        self.query(s1, s2)[3]
    }
}

#[cfg(test)]
mod tests {
    use super::super::{TfPoint, TransferFunction};
    use super::*;
    use crate::testing::{check, interval, table, tf};
    use proptest::prelude::*;

    /// Brute force over the piecewise-linear table: candidates s1, every entry strictly
    /// inside, s2, in scalar order.
    fn brute(t: &TfTable, s1: f32, s2: f32, tie: TieRule, negate: bool) -> [f32; 4] {
        let n1 = (t.len() - 1) as f32;
        let key = |c: [f32; 4]| if negate { -c[3] } else { c[3] };
        let mut best = t.sample(s1);
        for (i, &e) in t.rgba.iter().enumerate() {
            if (i as f32) > s1 * n1 && (i as f32) < s2 * n1 && wins(key(e), key(best), tie) {
                best = e;
            }
        }
        let b = t.sample(s2);
        if wins(key(b), key(best), tie) {
            best = b;
        }
        best
    }

    fn brute_entries(key: &[f32], tie: TieRule, i: usize, j: usize) -> u32 {
        let mut b = i as u32;
        for e in i + 1..=j {
            b = better(key, tie, b, e as u32);
        }
        b
    }

    #[test]
    fn every_kind_matches_brute_force_with_tie_rules() {
        let queries = prop::collection::vec((interval(), any::<prop::sample::Index>(), any::<prop::sample::Index>()), 40);
        check(120, (table(2..302), queries), |(table, queries)| {
            let n = table.len();
            for tie in [TieRule::Smaller, TieRule::Larger] {
                for kind in TableKind::ALL {
                    let rm = RangeMaxTable::new(table.clone(), tie, kind).unwrap();
                    for ((s1, s2), a, b) in &queries {
                        prop_assert_eq!(
                            rm.query(*s1, *s2),
                            brute(&table, *s1, *s2, tie, false),
                            "{:?} {:?} [{}, {}]",
                            kind,
                            tie,
                            s1,
                            s2
                        );
                        let (i, j) = (a.index(n).min(b.index(n)), a.index(n).max(b.index(n)));
                        prop_assert_eq!(
                            rm.argmax_entries(i, j),
                            brute_entries(&rm.key, tie, i, j),
                            "{:?} {:?} [{}, {}]",
                            kind,
                            tie,
                            i,
                            j
                        );
                    }
                }
            }
            Ok(())
        });
    }

    #[test]
    fn range_min_matches_brute_force() {
        check(50, (table(2..202), prop::collection::vec(interval(), 40)), |(table, queries)| {
            for tie in [TieRule::Smaller, TieRule::Larger] {
                let rm = RangeMaxTable::new_min(table.clone(), tie);
                for &(s1, s2) in &queries {
                    prop_assert_eq!(rm.query(s1, s2), brute(&table, s1, s2, tie, true));
                }
            }
            Ok(())
        });
    }

    #[test]
    fn incremental_update_equals_rebuild() {
        let edit = (table(2..262), any::<prop::sample::Index>(), any::<prop::sample::Index>(), tf());
        check(80, edit, |(old, a, b, other)| {
            let n = old.len();
            let (lo, hi) = (a.index(n).min(b.index(n)), a.index(n).max(b.index(n)));
            // Another TF's entries over [lo, hi]: a TF edit.
            let other = other.table(n).unwrap();
            let mut new = old.clone();
            new.rgba[lo..=hi].copy_from_slice(&other.rgba[lo..=hi]);
            for tie in [TieRule::Smaller, TieRule::Larger] {
                for kind in TableKind::ALL {
                    let mut inc = RangeMaxTable::new(old.clone(), tie, kind).unwrap();
                    inc.update(&new, lo, hi).unwrap();
                    let full = RangeMaxTable::new(new.clone(), tie, kind).unwrap();
                    for i in 0..n {
                        for j in (i..n).step_by(1 + n / 40) {
                            prop_assert_eq!(
                                inc.argmax_entries(i, j),
                                full.argmax_entries(i, j),
                                "{:?} {:?} edit [{},{}] query [{},{}]",
                                kind,
                                tie,
                                lo,
                                hi,
                                i,
                                j
                            );
                        }
                    }
                }
            }
            Ok(())
        });
    }

    #[test]
    fn oversized_tables_are_refused_with_a_sentence() {
        let t = TransferFunction::new(vec![TfPoint { s: 0.0, rgba: [1.0; 4] }], 1.0)
            .unwrap()
            .table(65536)
            .unwrap();
        let e = RangeMaxTable::new(t, TieRule::Smaller, TableKind::Interval).unwrap_err();
        assert!(e.to_string().contains("interval table over 65536 entries"), "{e}");
    }
}
