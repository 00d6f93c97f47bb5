//! Uniform steps block by block over the min–max grid: runs of constant blocks keep their
//! first and last knot, cubes of blocks of one kind are leapt over.

use super::*;

/// A ray's geometry against the block grid.
pub(super) struct Walk<'a> {
    ray: &'a Ray,
    ncell: [usize; 3],
    nb: [usize; 3],
    up: [bool; 3],
    moving: [bool; 3],
}

impl<'a> Walk<'a> {
    fn new(ray: &'a Ray, ncell: [usize; 3], nb: [usize; 3]) -> Self {
        let d = ray.d;
        Walk {
            ray,
            ncell,
            nb,
            up: [d[0] > 1e-15, d[1] > 1e-15, d[2] > 1e-15],
            moving: [d[0].abs() > 1e-15, d[1].abs() > 1e-15, d[2].abs() > 1e-15],
        }
    }
    /// Where the ray leaves blocks `lo..=hi` along axis `a`.
    #[inline(always)]
    fn face(&self, a: usize, lo: usize, hi: usize) -> f64 {
        if !self.moving[a] {
            return f64::INFINITY;
        }
        let plane = if self.up[a] {
            ((hi + 1) * BLOCK_CELLS).min(self.ncell[a])
        } else {
            lo * BLOCK_CELLS
        };
        (plane as f64 - self.ray.o[a]) * self.ray.inv[a]
    }
    /// The block at `t`, and per axis the t where the ray leaves it.
    #[inline(always)]
    fn locate(&self, t: f64) -> ([usize; 3], [f64; 3]) {
        let mut b = [0usize; 3];
        let mut next = [f64::INFINITY; 3];
        for a in 0..3 {
            let p = self.ray.o[a] + t * self.ray.d[a];
            b[a] = ((p.max(0.0) * (1.0 / BLOCK_CELLS as f64)) as usize).min(self.nb[a] - 1);
            next[a] = self.face(a, b[a], b[a]);
        }
        (b, next)
    }
}

/// Uniform knots `t_in + k·h` (and `t_out`), block by block along the ray (a 3D DDA over the
/// min–max grid). With `skip`, a run of constant blocks of one value keeps only its first
/// and last knot. With `mm`, the ray's stretches in non-constant blocks go to `mm.0` and the
/// values of the constant blocks it crosses widen `mm.1` (for the exact extrema).
pub(super) fn uniform_blocks(
    vol: &Volume,
    ray: &Ray,
    st: Steps,
    skip: bool,
    out: &mut Vec<Knot>,
    mut mm: Option<(&mut Vec<BlockSpan>, &mut [f32; 2])>,
) {
    let grid = vol.grid();
    let dims = vol.dims();
    let ncell = [dims[0].max(2) - 1, dims[1].max(2) - 1, dims[2].max(2) - 1];
    let nb = grid.blocks;
    // The step grid's origin (`t_in`) and the stretch walked (`t_a..t_b`): the same for the
    // whole ray, a part of it for a brick.
    let (t_in, h, k_end, eps_t) = (st.t0, st.h, st.k_end, st.eps_t);
    let (t_a, t_b) = (st.ta, st.tb);
    let inv_h = 1.0 / h;
    // The knot where the ray enters the brick, unless a step is (all but) there.
    if st.open_start && (st.k0 >= k_end || st.t(st.k0) - t_a > 1e-6 * h) {
        out.push(Knot {
            t: t_a as f32,
            s: vol.sample(ray.at(t_a)),
        });
    }
    let sm = vol.sampler();
    let w = Walk::new(ray, ncell, nb);
    let face = |a: usize, lo: usize, hi: usize| w.face(a, lo, hi);
    let locate = |t: f64| w.locate(t + 4.0 * eps_t);
    // The first step at or after `t` (from step `k` on).
    let step_at = |t: f64, k: usize| (((t - t_in) * inv_h).ceil().max(0.0) as usize).clamp(k, k_end);
    let (mut b, mut next) = locate(t_a.min(0.5 * (t_a + t_b) - 4.0 * eps_t));
    let mut t0 = t_a;
    let mut k = st.k0;
    // The value of the constant run the last knots end, and how many knots it has (1 or 2).
    let mut run: Option<(f32, u8)> = None;
    // The blocks are taken in stretches of one kind: non-constant (`None`) or constant with
    // one value. A stretch's steps are found, and its knots written, when it ends (at `ts`
    // its start and `t_end` its end, steps `k..k_end`): non-constant ones are sampled, and
    // constant ones keep their first and last step (joined to the run before them where it
    // has the same value).
    let close = |kind: Option<f32>,
                 ts: f64,
                 t_end: f64,
                 k: usize,
                 k_end: usize,
                 run: &mut Option<(f32, u8)>,
                 mm: &mut Option<(&mut Vec<BlockSpan>, &mut [f32; 2])>,
                 out: &mut Vec<Knot>| {
        let Some(c) = kind else {
            if k_end > k {
                *run = None;
                sample_steps(&sm, ray, t_in, h, k, k_end, out);
            }
            return;
        };
        if let Some((_, range)) = mm.as_mut() {
            if t_end > ts {
                range[0] = range[0].min(c);
                range[1] = range[1].max(c);
            }
        }
        if k_end > k {
            let tl = (t_in + (k_end - 1) as f64 * h) as f32;
            match *run {
                Some((v, 2)) if v == c => out.last_mut().expect("a run has knots").t = tl,
                Some((v, 1)) if v == c => {
                    out.push(Knot { t: tl, s: c });
                    *run = Some((c, 2));
                }
                _ => {
                    out.push(Knot {
                        t: (t_in + k as f64 * h) as f32,
                        s: c,
                    });
                    if k_end - 1 > k {
                        out.push(Knot { t: tl, s: c });
                        *run = Some((c, 2));
                    } else {
                        *run = Some((c, 1));
                    }
                }
            }
        }
    };
    // The stretch in progress: its kind and start (none before the first block).
    let mut cur: Option<(Option<f32>, f64)> = None;
    loop {
        let fb = grid.flat(b);
        let constant = skip && grid.constant[fb];
        let kind = if constant { Some(grid.min[fb]) } else { None };
        match cur {
            Some((ck, ts)) if ck != kind => {
                let k_end = step_at(t0, k);
                close(ck, ts, t0, k, k_end, &mut run, &mut mm, out);
                k = k_end;
                cur = Some((kind, t0));
            }
            None => cur = Some((kind, t0)),
            _ => {}
        }
        // Inside a cube of blocks of one kind, leap to where the ray leaves it: constant
        // with one value (while skipping them), or not constant (the whole stretch is
        // sampled; not while the exact extrema want each block's span).
        let leap = if grid.constant[fb] == constant && (constant || mm.is_none()) {
            grid.leap[fb] as usize
        } else {
            0
        };
        let ax = first_min3(&next);
        let t_next = if leap > 0 {
            let mut te = f64::INFINITY;
            for a in 0..3 {
                let lo = b[a].saturating_sub(leap);
                let hi = (b[a] + leap).min(nb[a] - 1);
                te = te.min(face(a, lo, hi));
            }
            te
        } else {
            next[ax]
        };
        let last = t_next >= t_b - eps_t;
        let t1 = t_next.min(t_b).max(t0);
        if !constant {
            if let Some((spans, _)) = mm.as_mut() {
                spans.push(BlockSpan { t0, t1, block: fb as u32 });
            }
        }
        if last {
            let (ck, ts) = cur.expect("a stretch is open");
            close(ck, ts, t1, k, k_end, &mut run, &mut mm, out);
            k = k_end;
            cur = None;
            break;
        }
        if leap > 0 {
            (b, next) = locate(t1);
            t0 = t1;
            continue;
        }
        // Step into the next block along `ax`; leaving the grid ends the walk.
        if !step_index(&mut b[ax], w.up[ax], nb[ax]) {
            let (ck, ts) = cur.take().expect("a stretch is open");
            let k_end = step_at(t1, k);
            close(ck, ts, t1, k, k_end, &mut run, &mut mm, out);
            k = k_end;
            break;
        }
        next[ax] = face(ax, b[ax], b[ax]);
        t0 = t1;
    }
    debug_assert!(cur.is_none());
    // Knots the walk did not reach (rounding at the far side of the box).
    if k < k_end {
        if let Some((spans, _)) = mm.as_mut() {
            spans.push(BlockSpan {
                t0,
                t1: t_b,
                block: u32::MAX,
            });
        }
        sample_steps(&sm, ray, t_in, h, k, k_end, out);
    }
    // The last knot at the end of the stretch, unless the last step is (all but) there; where
    // the ray goes on into another brick, also unless that brick's first step is.
    let after_last = k_end <= st.k0 || t_b - st.t(k_end - 1) > 1e-6 * h;
    let before_next = !st.open_end || st.t(k_end) - t_b > 1e-6 * h;
    if after_last && before_next && (t_b as f32) > out.last().map_or(f32::MIN, |k| k.t) {
        out.push(Knot {
            t: t_b as f32,
            s: vol.sample(ray.at(t_b)),
        });
    }
}
