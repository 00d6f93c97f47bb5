//! The per-pixel hooks every mode implements ([`Accumulator`]), and the loops that feed
//! them: over a stored view's PRIs, or over knots generated per pixel. The fast paths a mode
//! may add on byte levels and lanes are [`FastPaths`] (`fast_paths.rs`).

use super::*;

/// Per-pixel hooks of the shared loop (vispy's before_loop / in_loop / after_loop): the
/// reference every mode implements, and all a reader needs to follow a mode's result. The
/// loops over byte levels and lanes call [`FastPaths`], whose hooks default to these.
pub(crate) trait Accumulator {
    /// Before the first segment, with the pixel's `(min, max)` from the MM-PRI and all its
    /// knots (the RLS-PRI's, when it is read: they keep the spline's scalar range).
    fn begin(&mut self, _mm: [f32; 2], _knots: &[Knot]) {}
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
    /// A gap between two RLS runs (ray parts whose scalars were all met before).
    fn gap(&mut self) -> bool {
        true
    }
    fn finish(&mut self) -> Rgba;
}

/// Code generic over an accumulator type (Rust closures cannot be generic).
/// `rls_ok`: the accumulator gives the same result on the RLS-PRI.
pub(crate) trait AccumulatorUser {
    type Out;
    fn run<A: FastPaths, F: Fn() -> A + Sync>(self, rls_ok: bool, make: F) -> Self::Out;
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
    fn run<A: FastPaths, F: Fn() -> A + Sync>(self, rls_ok: bool, make: F) {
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
    fn run<A: FastPaths, F: Fn() -> A + Sync>(self, _rls_ok: bool, make: F) -> Vec<Rgba> {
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
