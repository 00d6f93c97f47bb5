//! The antipodal view: the orthographic view along `−d` with the same up vector as the view
//! along `d` sees the same rays, each reversed, and its image mirrored left to right.
//!
//! With `right = d × up`, the view along `−d` has `right' = −right`, so its pixel `(ix, iy)`
//! lies on the line of pixel `(N − 1 − ix, iy)` of the view along `d` (both origins are at
//! the same image-plane offset, on opposite sides of the bounding sphere), and a depth `t'`
//! along `−d` is the depth `D − t` along `d`, `D = 2R` the bounding-sphere diameter
//! ([`crate::geom::ViewCamera`]). So the MM-PRI of the antipode is the MM-PRI mirrored, and
//! each pixel's LS-PRI is its mirror pixel's spline with its knots in reverse order at
//! `D − t`. The icosahedral and octahedral view spheres are antipodally symmetric at every
//! level, so a store holds one view of each pair (docs/store-format.md, format version 3).

use super::{knot_offsets, tile_order, LsPri, MmPri};
use crate::spline::Knot;
use rayon::prelude::*;

/// The MM-PRI of the antipodal view: each row reversed.
pub fn antipode_mm(mm: &MmPri) -> MmPri {
    let n = mm.image_px;
    let mut values = Vec::with_capacity(mm.values.len());
    for row in mm.values.chunks_exact(n.max(1)) {
        values.extend(row.iter().rev());
    }
    MmPri { image_px: n, values }
}

/// The LS-PRI (or any knot lists in the LS-PRI's layout, such as an RLS-PRI's) of the
/// antipodal view in a bounding sphere of diameter `depth`: the counts mirrored, and in the
/// tile-major order of the mirrored image each pixel's knots reversed at `depth − t`
/// (clamped at 0, where float rounding would put a knot just before the image plane).
/// Parallel over pixels in blocks; the result does not depend on the thread count.
pub fn antipode_ls(ls: &LsPri, depth: f32) -> LsPri {
    let (n, tile) = (ls.image_px, ls.tile_px);
    let src_off = knot_offsets(&ls.counts, n, tile);
    let mirror = |p: usize| p - p % n + (n - 1 - p % n);
    let counts: Vec<u32> = (0..n * n).map(|p| ls.counts[mirror(p)]).collect();
    let order = tile_order(n, tile);
    // Blocks of pixels in the new tile-major order; each fills its own contiguous knot range.
    const BLOCK: usize = 4096;
    let total = ls.knots.len();
    let mut knots: Vec<Knot> = vec![Knot { t: 0.0, s: 0.0 }; total];
    let mut parts = Vec::with_capacity(order.len().div_ceil(BLOCK));
    let mut rest = &mut knots[..];
    for pixels in order.chunks(BLOCK) {
        let len: usize = pixels.iter().map(|&p| counts[p as usize] as usize).sum();
        let (head, tail) = rest.split_at_mut(len);
        parts.push((pixels, head));
        rest = tail;
    }
    parts.into_par_iter().for_each(|(pixels, out)| {
        let mut k = 0;
        for &p in pixels {
            let src = mirror(p as usize);
            let o = src_off[src] as usize;
            let spline = &ls.knots[o..o + ls.counts[src] as usize];
            for (dst, kn) in out[k..k + spline.len()].iter_mut().zip(spline.iter().rev()) {
                *dst = Knot {
                    t: (depth - kn.t).max(0.0),
                    s: kn.s,
                };
            }
            k += spline.len();
        }
    });
    LsPri {
        image_px: n,
        tile_px: tile,
        counts,
        knots,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{ViewCamera, VolumeBox};
    use crate::pri::{cast_view, CastParams, Sampling};
    use crate::spline::Simplifier;
    use crate::volume::Volume;

    fn blobs(n: usize) -> Volume {
        let mut data = vec![0f32; n * n * n];
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let r = |c: [f32; 3]| ((x as f32 - c[0]).powi(2) + (y as f32 - c[1]).powi(2) + (z as f32 - c[2]).powi(2)).sqrt();
                    let a = (1.0 - r([6.0, 8.0, 9.0]) / 5.0).max(0.0);
                    let b = 0.6 * (1.0 - r([13.0, 11.0, 7.0]) / 4.0).max(0.0);
                    data[(z * n + y) * n + x] = a.max(b) + 0.1 * (x as f32 / n as f32);
                }
            }
        }
        Volume::new(data, [n, n, n], [1.0, 1.0, 1.0]).unwrap()
    }

    #[test]
    fn twice_is_the_identity() {
        let vol = blobs(20);
        let cam = ViewCamera::new(VolumeBox::new([20, 20, 20], [1.0; 3]).unwrap(), [0.3, -0.5, 0.8], None, 23).unwrap();
        let p = cast_view(
            &vol,
            &cam,
            &CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::BottomUp, 0.01, 8).unwrap(),
        )
        .unwrap();
        let d = cam.depth() as f32;
        let back = antipode_ls(&antipode_ls(&p.ls, d), d);
        assert_eq!(back.counts, p.ls.counts);
        for (a, b) in back.knots.iter().zip(&p.ls.knots) {
            assert!((a.t - b.t).abs() < 1e-4 && a.s == b.s, "{a:?} {b:?}");
        }
        assert_eq!(antipode_mm(&antipode_mm(&p.mm)), p.mm);
    }

    #[test]
    fn the_antipode_holds_the_opposite_view_s_rays() {
        // Cast along d and along −d: the MM-PRI of one is the other's mirrored (exact extrema
        // of the same lines), and each derived spline stays within the cast's ε of the
        // opposite view's own, pointwise along the ray.
        let vol = blobs(20);
        let b = VolumeBox::new([20, 20, 20], [1.0; 3]).unwrap();
        let params = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::BottomUp, 0.01, 8).unwrap();
        for d in [[0.3, -0.5, 0.8], [1.0, 0.0, 0.0], [0.05, 0.02, -1.0]] {
            let cam = ViewCamera::new(b, d, None, 21).unwrap();
            let opp = ViewCamera::new(b, [-d[0], -d[1], -d[2]], None, 21).unwrap();
            assert!(cam.up.iter().zip(&opp.up).all(|(a, b)| (a - b).abs() < 1e-12));
            let (p, q) = (cast_view(&vol, &cam, &params).unwrap(), cast_view(&vol, &opp, &params).unwrap());
            let mm = antipode_mm(&p.mm);
            for (a, b) in mm.values.iter().zip(&q.mm.values) {
                assert_eq!(MmPri::is_empty_pixel(*a), MmPri::is_empty_pixel(*b));
                if !MmPri::is_empty_pixel(*a) {
                    assert!((a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4, "{a:?} {b:?}");
                }
            }
            let ls = antipode_ls(&p.ls, cam.depth() as f32);
            let (mine, theirs) = (ls.per_pixel(), q.ls.per_pixel());
            for (a, b) in mine.iter().zip(&theirs) {
                assert_eq!(a.is_empty(), b.is_empty());
                if a.len() < 2 || b.len() < 2 {
                    continue;
                }
                assert!(a.windows(2).all(|w| w[0].t <= w[1].t));
                assert!((a[0].t - b[0].t).abs() < 0.6 && (a[a.len() - 1].t - b[b.len() - 1].t).abs() < 0.6);
                // Both approximate the same function within ε (+ sampling): compare at b's knots.
                for k in b.iter() {
                    if let Some(v) = eval(a, k.t) {
                        assert!((v - k.s).abs() < 0.05, "at t {}: {v} against {}", k.t, k.s);
                    }
                }
            }
        }
    }

    fn eval(spline: &[Knot], t: f32) -> Option<f32> {
        let i = spline.windows(2).position(|w| w[0].t <= t && t <= w[1].t)?;
        let (a, b) = (spline[i], spline[i + 1]);
        Some(if b.t > a.t {
            a.s + (b.s - a.s) * (t - a.t) / (b.t - a.t)
        } else {
            a.s
        })
    }
}
