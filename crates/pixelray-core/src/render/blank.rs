//! Where the scalar range of a pixel's knots alone decides its result (the TF is clear, or
//! below a threshold, there): the blank tests.

use super::*;

/// A range-max function as the blank tests ask it: on scalars, and, where it can, directly on
/// two levels among `m` (no conversion from scalars).
pub(crate) trait RangeFn {
    fn scalars(&self, a: f32, b: f32) -> f32;
    #[inline]
    fn levels(&self, _lo: u8, _hi: u8, _m: usize) -> Option<f32> {
        None
    }
}

impl<F: Fn(f32, f32) -> f32> RangeFn for F {
    #[inline]
    fn scalars(&self, a: f32, b: f32) -> f32 {
        self(a, b)
    }
}

impl RangeFn for Opacity<'_> {
    #[inline]
    fn scalars(&self, a: f32, b: f32) -> f32 {
        self.max_alpha(a, b)
    }
    #[inline]
    fn levels(&self, lo: u8, hi: u8, m: usize) -> Option<f32> {
        match self {
            Opacity::Levels(l) if l.levels() == m => Some(l.max(lo, hi)),
            _ => None,
        }
    }
}

/// Whether `f` (a range-max query) stays at or below `limit` (below it, `strict`) on the
/// scalar range of `knots`, which decides. On scalars it is tried first on the MM-PRI's pair
/// (no pass over the knots where that already fails); on the view's per-pixel level ranges,
/// which `f` reads directly, the knots' range is one query.
#[inline]
pub(crate) fn below(mm: [f32; 2], knots: KnotRange, limit: f32, strict: bool, f: &impl RangeFn) -> bool {
    let ok = |v: f32| if strict { v < limit } else { v <= limit };
    if MmPri::is_empty_pixel(mm) {
        return false;
    }
    if let KnotRange::Levels([lo, hi], m) = knots {
        if let Some(v) = f.levels(lo, hi, m) {
            return lo <= hi && ok(v);
        }
    }
    if !ok(f.scalars(mm[0], mm[1])) {
        return false;
    }
    let r = knots.get();
    r[0] <= r[1] && ok(f.scalars(r[0], r[1]))
}

/// A pixel's knots, for the scalar range of them that [`Accumulator::blank`] asks for: their
/// scalars, or their smallest and largest byte level among `m` (made once per view).
#[derive(Clone, Copy)]
pub(crate) enum KnotRange<'a> {
    Knots(&'a [Knot]),
    Levels([u8; 2], usize),
}

impl KnotRange<'_> {
    /// The smallest and largest scalar (`(+inf, −inf)` for no knots); on levels, the levels'
    /// scalars `l / (m − 1)`, which the level tables read back as the same levels.
    #[inline]
    pub fn get(self) -> [f32; 2] {
        match self {
            KnotRange::Knots(k) => crate::pri::mm::min_max(k),
            KnotRange::Levels([lo, hi], m) => {
                if lo > hi {
                    return [f32::INFINITY, f32::NEG_INFINITY];
                }
                let g = (m - 1) as f32;
                [lo as f32 / g, hi as f32 / g]
            }
        }
    }
}

/// The largest opacity on a scalar range, as the spline modes ask for it: a range-max query,
/// or, on the levels of the renderer's tables, two reads of a [`LevelMax`] (the same value).
#[derive(Clone, Copy)]
pub(crate) enum Opacity<'a> {
    Query(&'a RangeMaxTable),
    Levels(&'a LevelMax),
}

impl Opacity<'_> {
    /// The number of levels it reads on, if it reads on levels.
    #[inline]
    pub fn levels(&self) -> Option<usize> {
        match self {
            Opacity::Levels(l) => Some(l.levels()),
            Opacity::Query(_) => None,
        }
    }
    #[inline]
    pub fn max_alpha(&self, a: f32, b: f32) -> f32 {
        match *self {
            Opacity::Query(rm) => rm.max_alpha(a, b),
            Opacity::Levels(l) => l.max_on(a, b),
        }
    }
    /// On `m` levels, the ranges of two levels or more where the opacity is zero, ready for
    /// sixteen tests at once, where they are a few intervals ([`FastPaths::blank_levels`]).
    pub fn clear_cells(&self, m: usize) -> Option<ClearMask16> {
        match self {
            Opacity::Levels(l) if l.levels() == m => l.clear_cells().map(|iv| iv.mask16()),
            _ => None,
        }
    }
}
