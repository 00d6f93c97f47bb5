//! RLS-PRI (seed §8.2.4): walking a spline front to back, the scalars met so far always form
//! one interval `[lo, hi]` (the function is continuous). A segment's part inside that interval
//! cannot change a local-MIP or decreasing-depth-shaded-MIP result, so only the part beyond
//! `hi` or below `lo` is kept (clipped at the crossing). Kept segments that touch form runs.

use crate::spline::Knot;

#[derive(Debug, Clone, PartialEq)]
pub struct RlsPri {
    pub image_px: usize,
    pub tile_px: usize,
    pub counts: Vec<u32>,
    /// Knots of every run, tile-major like the LS-PRI.
    pub knots: Vec<Knot>,
    /// 1 where a knot starts a new run.
    pub run_start: Vec<u8>,
}

impl RlsPri {
    /// An RLS-PRI from its knot lists (as an LS-PRI holds them) and its run-start flags.
    pub fn from_runs(lists: crate::pri::LsPri, run_start: Vec<u8>) -> RlsPri {
        let crate::pri::LsPri {
            image_px,
            tile_px,
            counts,
            knots,
        } = lists;
        RlsPri {
            image_px,
            tile_px,
            counts,
            knots,
            run_start,
        }
    }
}

impl RlsPri {
    /// The RLS-PRI of an LS-PRI: each pixel's spline [`reduce`]d, in the same tile-major order.
    /// The RLS-PRI is a function of the LS-PRI alone, so a store need not hold it
    /// (docs/store-format.md, format version 2). Parallel over pixels in blocks; the result
    /// does not depend on the thread count.
    pub fn of_ls(ls: &crate::pri::LsPri) -> RlsPri {
        use rayon::prelude::*;
        let n = ls.image_px;
        let order = crate::pri::tile_order(n, ls.tile_px);
        let mut start = Vec::with_capacity(order.len() + 1);
        let mut acc = 0usize;
        start.push(0);
        for &p in &order {
            acc += ls.counts[p as usize] as usize;
            start.push(acc);
        }
        // Blocks of pixels in tile-major order, reduced in parallel, then joined in order.
        const BLOCK: usize = 4096;
        let blocks: Vec<(Vec<u32>, Vec<Knot>, Vec<u8>)> = (0..order.len().div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let (lo, hi) = (b * BLOCK, ((b + 1) * BLOCK).min(order.len()));
                let (mut counts, mut knots, mut runs) = (Vec::with_capacity(hi - lo), Vec::new(), Vec::new());
                for i in lo..hi {
                    let before = knots.len();
                    reduce(&ls.knots[start[i]..start[i + 1]], &mut knots, &mut runs);
                    counts.push((knots.len() - before) as u32);
                }
                (counts, knots, runs)
            })
            .collect();
        let mut counts = vec![0u32; n * n];
        let total: usize = blocks.iter().map(|b| b.1.len()).sum();
        let (mut knots, mut run_start) = (Vec::with_capacity(total), Vec::with_capacity(total));
        for (b, (c, k, r)) in blocks.into_iter().enumerate() {
            for (j, v) in c.into_iter().enumerate() {
                counts[order[b * BLOCK + j] as usize] = v;
            }
            knots.extend(k);
            run_start.extend(r);
        }
        RlsPri {
            image_px: n,
            tile_px: ls.tile_px,
            counts,
            knots,
            run_start,
        }
    }
}

/// Append the RLS runs of one spline to `knots` / `run_start`.
pub fn reduce(spline: &[Knot], knots: &mut Vec<Knot>, run_start: &mut Vec<u8>) {
    let Some(&first) = spline.first() else { return };
    knots.push(first);
    run_start.push(1);
    let (mut lo, mut hi) = (first.s, first.s);
    let mut last_t = first.t;
    for w in spline.windows(2) {
        let (a, b) = (w[0], w[1]);
        let start = if b.s > hi {
            let start = clip(a, b, hi);
            hi = b.s;
            start
        } else if b.s < lo {
            let start = clip(a, b, lo);
            lo = b.s;
            start
        } else {
            continue;
        };
        if start.t != last_t {
            knots.push(start);
            run_start.push(1);
        }
        knots.push(b);
        run_start.push(0);
        last_t = b.t;
    }
}

/// The point of segment `a→b` where the scalar crosses `level` (or `a` if it starts beyond).
fn clip(a: Knot, b: Knot, level: f32) -> Knot {
    let ds = b.s - a.s;
    if ds == 0.0 || (level - a.s) * ds <= 0.0 {
        return a;
    }
    let w = ((level - a.s) / ds).clamp(0.0, 1.0);
    Knot {
        t: a.t + (b.t - a.t) * w,
        s: level,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(t: f32, s: f32) -> Knot {
        Knot { t, s }
    }

    #[test]
    fn keeps_only_new_scalars() {
        // Up to 0.8, down to 0.2, up to 1.0.
        let sp = [k(0.0, 0.5), k(1.0, 0.8), k(2.0, 0.2), k(3.0, 1.0)];
        let (mut kn, mut rs) = (Vec::new(), Vec::new());
        reduce(&sp, &mut kn, &mut rs);
        // Run 1: 0.5 → 0.8 (0..1) then 0.8 → 0.5 dropped, 0.5 → 0.2 kept from t = 1.5.
        // 0.2 → 0.8 dropped, 0.8 → 1.0 kept from t = 2.75.
        assert_eq!(
            kn,
            vec![k(0.0, 0.5), k(1.0, 0.8), k(1.5, 0.5), k(2.0, 0.2), k(2.75, 0.8), k(3.0, 1.0)]
        );
        assert_eq!(rs, vec![1, 0, 1, 0, 1, 0]);
    }

    #[test]
    fn the_rls_pri_of_an_ls_pri_is_what_the_cast_builds() {
        // Derived from the LS-PRI alone, the RLS-PRI equals the one the cast made with it,
        // tiles (of 8 px on a 30 px image: partial tiles too) and pixel order included.
        use crate::geom::ViewCamera;
        use crate::pri::{cast_view, CastParams, Sampling};
        use crate::spline::Simplifier;
        use crate::volume::Volume;
        let dims = [11, 9, 13];
        let data: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|i| (0.5 + 0.4 * ((i as f32) * 0.7).sin() * ((i / 11) as f32 * 0.3).cos()).clamp(0.0, 1.0))
            .collect();
        let vol = Volume::new(data, dims, [1.0, 1.1, 0.9]).unwrap();
        let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.02, 8).unwrap();
        for d in [[0.3, -0.5, 0.8], [-1.0, 0.0, 0.0]] {
            let cam = ViewCamera::new(vol.vbox, d, None, 30).unwrap();
            let v = cast_view(&vol, &cam, &p).unwrap();
            assert!(
                v.rls.knots.len() > 500 && v.rls.knots.len() < v.ls.knots.len(),
                "{} of {}",
                v.rls.knots.len(),
                v.ls.knots.len()
            );
            assert_eq!(RlsPri::of_ls(&v.ls), v.rls);
        }
    }

    #[test]
    fn monotone_spline_is_unchanged() {
        let sp = [k(0.0, 0.1), k(1.0, 0.4), k(2.5, 0.9)];
        let (mut kn, mut rs) = (Vec::new(), Vec::new());
        reduce(&sp, &mut kn, &mut rs);
        assert_eq!(kn, sp.to_vec());
        assert_eq!(rs, vec![1, 0, 0]);
    }

    #[test]
    fn scalar_range_is_preserved() {
        use proptest::prelude::*;
        crate::testing::check(300, crate::testing::ray(), |sp| {
            let (mut kn, mut rs) = (Vec::new(), Vec::new());
            reduce(&sp, &mut kn, &mut rs);
            let r = |v: &[Knot]| v.iter().fold((f32::MAX, f32::MIN), |(a, b), k| (a.min(k.s), b.max(k.s)));
            prop_assert_eq!(r(&kn), r(&sp));
            prop_assert!(kn.len() <= sp.len() * 2);
            prop_assert!(kn.windows(2).all(|w| w[0].t <= w[1].t));
            prop_assert_eq!(rs.len(), kn.len());
            Ok(())
        });
    }
}
