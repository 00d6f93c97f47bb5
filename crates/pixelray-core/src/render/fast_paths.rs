//! [`FastPaths`]: what a mode may add to its [`Accumulator`] for the loops on few scalar
//! levels (8-bit stores: each knot's level as a byte, each pixel's level range) and for
//! rendering several pixels at once in vector lanes. Every hook defaults to the reference
//! hooks, so that a mode opts in with `impl FastPaths for M {}` and adds only what it
//! speeds up; each must give the reference's result (a test walks every mode both ways).

use super::*;

pub(crate) trait FastPaths: Accumulator {
    /// [`Accumulator::begin`] with the knots' smallest and largest level among `m` (as a view
    /// keeps them, [`KnotLevels`]): the same state, without a pass over the knots where it
    /// needs their range.
    #[inline]
    fn begin_levels(&mut self, mm: [f32; 2], knots: &[Knot], _range: [u8; 2], _m: usize) {
        self.begin(mm, knots)
    }
    /// [`Accumulator::run`] with each knot's scalar level (on the levels the renderer's tables
    /// were made for) given as a byte: the same result.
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
    /// [`Accumulator::segment`] with the ends' scalar levels given as bytes (RLS runs on the
    /// levels of the renderer's tables): the same result.
    #[inline]
    fn segment_levels(&mut self, a: Knot, b: Knot, _la: u8, _lb: u8) -> bool {
        self.segment(a, b)
    }
    /// The clear ranges, where they decide on the levels alone which pixels
    /// [`Self::render_lanes`] must render: a pixel of under two knots is clear, and so is one
    /// that is not empty whose knots' levels lie in one of the ranges (it is
    /// [`Accumulator::blank`], clear); the others are rendered. `None` where
    /// [`Accumulator::blank`] decides pixel by pixel.
    fn clear_levels(&self) -> Option<ClearMask16> {
        None
    }
    /// Where [`Accumulator::blank`] on `m` levels is the test "the pixel is not empty and its
    /// knots' level range is one the TF leaves clear": clear ranges (as
    /// [`LevelMax::clear_cells`] gives them: a pixel whose range lies in one is blank, one
    /// whose range does not is asked [`Accumulator::blank`]) and the blank result, so that the
    /// loop makes sixteen pixels' tests at once. `None` where it is another test.
    fn blank_levels(&self, _m: usize) -> Option<(ClearMask16, Rgba)> {
        None
    }
    /// How many pixels [`Self::render_lanes`] renders together (at most [`MAX_LANES`]); 0
    /// where it does not.
    fn lanes(&self) -> usize {
        0
    }
    /// The pixels `px` (none of them blank, as [`Accumulator::blank`] decides),
    /// [`Self::lanes`] at a time, each with the result of [`Self::run_levels`] and
    /// [`Accumulator::finish`] on a new accumulator for that pixel alone, bit for bit; `out[j]`
    /// for `px[j]`.
    fn render_lanes(&self, _px: &[LevelPixel<'_>], _scratch: &mut LaneScratch, _out: &mut [Rgba]) {
        unreachable!("render_lanes without lanes")
    }
    /// The RLS runs of one pixel on the levels, front to back: knot `i` with `starts[i] != 0`
    /// begins a run (an [`Accumulator::gap`] before it), else ends the segment from knot
    /// `i − 1` ([`Self::segment_levels`]); `false` stops the traversal. `exact`: every knot's
    /// scalar is exactly its level's (as for [`Self::run_exact_levels`]). The same result.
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
}
