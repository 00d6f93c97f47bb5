//! The per-pixel hooks every mode implements ([`Accumulator`]), and the loops that feed
//! them: over a stored view's PRIs, or over knots generated per pixel.

use super::*;

/// Per-pixel hooks of the shared loop (vispy's before_loop / in_loop / after_loop).
pub(crate) trait Accumulator {
    /// Before the first segment, with the pixel's `(min, max)` from the MM-PRI.
    /// Before the first segment, with the pixel's `(min, max)` from the MM-PRI and all its
    /// knots (the RLS-PRI's, when it is read: they keep the spline's scalar range).
    fn begin(&mut self, _mm: [f32; 2], _knots: &[Knot]) {}
    /// [`Self::begin`] with the knots' smallest and largest level among `m` (as a view keeps
    /// them, [`KnotLevels`]): the same state, without a pass over the knots where it needs
    /// their range.
    #[inline]
    fn begin_levels(&mut self, mm: [f32; 2], knots: &[Knot], _range: [u8; 2], _m: usize) {
        self.begin(mm, knots)
    }
    /// The pixel's result when the scalar range of its knots alone decides it (the TF is
    /// clear, or below the lmip threshold, on that range): the segments are not walked. `mm`
    /// is the MM-PRI's pair; the knots' own range decides (a simplifier with free knots can
    /// place one up to ε outside the MM range), see [`below`]. Only where that gives the same
    /// result (to float rounding: a test holds every accumulator to it).
    fn blank(&self, _mm: [f32; 2], _knots: KnotRange) -> Option<Rgba> {
        None
    }
    /// One segment, front to back; `false` stops the traversal.
    fn segment(&mut self, a: Knot, b: Knot) -> bool;
    /// Every segment of one run of knots, front to back; `false` stops the traversal. An
    /// accumulator may batch its table reads here (the same result as segment by segment).
    #[inline]
    fn run(&mut self, knots: &[Knot]) -> bool {
        knots.windows(2).all(|w| self.segment(w[0], w[1]))
    }
    /// [`Self::run`] with each knot's scalar level (on the levels the renderer's tables were
    /// made for) given as a byte: the same result.
    #[inline]
    fn run_levels(&mut self, knots: &[Knot], _levels: &[u8]) -> bool {
        self.run(knots)
    }
    /// [`Self::run_levels`] where every knot's scalar is exactly its level's
    /// ([`crate::tf::levels::level_scalar`]): an accumulator that needs only the scalars may
    /// read them from the bytes, not the knots. The same result.
    #[inline]
    fn run_exact_levels(&mut self, knots: &[Knot], levels: &[u8]) -> bool {
        self.run_levels(knots, levels)
    }
    /// [`Self::segment`] with the ends' scalar levels given as bytes (RLS runs on the levels
    /// of the renderer's tables): the same result.
    #[inline]
    fn segment_levels(&mut self, a: Knot, b: Knot, _la: u8, _lb: u8) -> bool {
        self.segment(a, b)
    }
    /// The clear ranges, where they decide on the levels alone which pixels
    /// [`Self::render_lanes`] must render: a pixel of under two knots is clear, and so is one
    /// that is not empty whose knots' levels lie in one of the ranges (it is [`Self::blank`],
    /// clear); the others are rendered. `None` where [`Self::blank`] decides pixel by pixel.
    fn clear_levels(&self) -> Option<ClearMask16> {
        None
    }
    /// Where [`Self::blank`] on `m` levels is the test "the pixel is not empty and its
    /// knots' level range is one the TF leaves clear": clear ranges (as
    /// [`LevelMax::clear_cells`] gives them: a pixel whose range lies in one is blank, one
    /// whose range does not is asked [`Self::blank`]) and the blank result, so that the loop
    /// makes sixteen pixels' tests at once. `None` where it is another test.
    fn blank_levels(&self, _m: usize) -> Option<(ClearMask16, Rgba)> {
        None
    }
    /// How many pixels [`Self::render_lanes`] renders together (at most [`MAX_LANES`]); 0
    /// where it does not.
    fn lanes(&self) -> usize {
        0
    }
    /// The pixels `px` (none of them blank, as [`Self::blank`] decides), [`Self::lanes`] at
    /// a time, each with the result of [`Self::run_levels`] and [`Self::finish`] on a new
    /// accumulator for that pixel alone, bit for bit; `out[j]` for `px[j]`.
    fn render_lanes(&self, _px: &[LevelPixel<'_>], _scratch: &mut LaneScratch, _out: &mut [Rgba]) {
        unreachable!("render_lanes without lanes")
    }
    /// A gap between two RLS runs (ray parts whose scalars were all met before).
    fn gap(&mut self) -> bool {
        true
    }
    /// The RLS runs of one pixel on the levels, front to back: knot `i` with `starts[i] != 0`
    /// begins a run (a [`Self::gap`] before it), else ends the segment from knot `i − 1`
    /// ([`Self::segment_levels`]); `false` stops the traversal. `exact`: every knot's scalar
    /// is exactly its level's (as for [`Self::run_exact_levels`]). The same result.
    #[inline]
    fn runs_levels(&mut self, knots: &[Knot], starts: &[u8], levels: &[u8], _exact: bool) -> bool {
        for i in 1..knots.len() {
            let go = if starts[i] != 0 {
                self.gap()
            } else {
                self.segment_levels(knots[i - 1], knots[i], levels[i - 1], levels[i])
            };
            if !go {
                return false;
            }
        }
        true
    }
    fn finish(&mut self) -> Rgba;
}

/// Code generic over an accumulator type (Rust closures cannot be generic).
/// `rls_ok`: the accumulator gives the same result on the RLS-PRI.
pub(crate) trait AccumulatorUser {
    type Out;
    fn run<A: Accumulator, F: Fn() -> A + Sync>(self, rls_ok: bool, make: F) -> Self::Out;
}

/// The per-pixel loop over a stored view's PRIs.
pub(super) struct StoredLoop<'a, P> {
    pub(super) mm: &'a MmPri,
    pub(super) ls: &'a LsPri,
    pub(super) rls: Option<&'a RlsPri>,
    pub(super) rls_off: Option<&'a [u64]>,
    pub(super) ls_off: Option<&'a [u64]>,
    /// The knots' levels, per knot and per pixel, of the LS- and RLS-PRI.
    pub(super) ls_levels: Option<LevelView<'a>>,
    pub(super) rls_levels: Option<LevelView<'a>>,
    /// The image written (row-major).
    pub(super) out: &'a mut [P],
}

/// A pixel of an output image: premultiplied RGBA in floats or in 8 bits ([`to_u8`]).
pub(crate) trait OutPixel: Send + Sync + Copy {
    const CLEAR: Self;
    fn from_rgba(c: Rgba) -> Self;
}

impl OutPixel for Rgba {
    const CLEAR: Self = [0.0; 4];
    #[inline]
    fn from_rgba(c: Rgba) -> Self {
        c
    }
}

impl OutPixel for [u8; 4] {
    const CLEAR: Self = [0; 4];
    #[inline]
    fn from_rgba(c: Rgba) -> Self {
        rgba8(c)
    }
}

impl<P: OutPixel> AccumulatorUser for StoredLoop<'_, P> {
    type Out = ();
    fn run<A: Accumulator, F: Fn() -> A + Sync>(self, rls_ok: bool, make: F) {
        match self.rls.filter(|_| rls_ok) {
            Some(r) => run(self.mm, self.ls, Some(r), self.rls_off, self.rls_levels, make, self.out),
            None => run(self.mm, self.ls, None, self.ls_off, self.ls_levels, make, self.out),
        }
    }
}

/// The per-pixel loop over knots made on the fly.
pub(super) struct GeneratedLoop<G> {
    pub(super) n: usize,
    pub(super) knots: G,
}

impl<G: Fn(usize, &mut Vec<Knot>) + Sync> AccumulatorUser for GeneratedLoop<G> {
    type Out = Vec<Rgba>;
    fn run<A: Accumulator, F: Fn() -> A + Sync>(self, _rls_ok: bool, make: F) -> Vec<Rgba> {
        let gen = &self.knots;
        (0..self.n * self.n)
            .into_par_iter()
            .map_init(Vec::new, |buf, p| {
                buf.clear();
                gen(p, buf);
                if buf.is_empty() {
                    return [0.0; 4];
                }
                let mm = crate::pri::mm::min_max(buf);
                let mut acc = make();
                if let Some(c) = acc.blank(mm, KnotRange::Knots(buf)) {
                    return c;
                }
                acc.begin(mm, buf);
                for w in buf.windows(2) {
                    if !acc.segment(w[0], w[1]) {
                        break;
                    }
                }
                acc.finish()
            })
            .collect()
    }
}
