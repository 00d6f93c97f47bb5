//! The two layers a store keeps an LS-PRI in (docs/store-format.md, "Layers"), so that a client
//! draws a coarse image of every spline mode from the first part of a view's bytes.
//!
//! The **base layer** of a pixel's spline is its re-simplification at a coarser `ε_b` by the
//! bottom-up merges (seed §8.5), which keep knots of the list they simplify: a subset of the
//! spline's knots, itself a spline within `ε + ε_b` of the ray. The **refinement layer** is the
//! rest of the knots. Each layer is coded as an LS-PRI is (depth codes as differences along each
//! pixel's list of that layer), and the spline is the two lists merged by depth, a base knot
//! first where a base and a refinement knot share a depth code. [`base_layer`] moves into the
//! base every refinement knot that would otherwise come out behind a base knot of its code, so
//! the merge gives back the spline exactly.

use crate::spline::{turning_points, Knot, Simplifier};
use crate::{Error, Result};
use rayon::prelude::*;

/// Knots per block of pixels handled as one parallel task.
const BLOCK: usize = 1 << 16;

fn check_counts(n: usize, counts: &[u32], what: &str) -> Result<()> {
    let total: u64 = counts.iter().map(|&c| c as u64).sum();
    if total != n as u64 {
        return Err(Error::InvalidParameter(format!(
            "the {what} counts hold {total} knots, the list {n}"
        )));
    }
    Ok(())
}

/// Blocks of whole pixels of about [`BLOCK`] knots of `counts`: (first pixel, end pixel).
fn pixel_blocks(counts: &[u32]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let (mut p0, mut since) = (0usize, 0usize);
    for (p, &c) in counts.iter().enumerate() {
        if since >= BLOCK {
            out.push((p0, p));
            (p0, since) = (p, 0);
        }
        since += c as usize;
    }
    out.push((p0, counts.len()));
    out
}

/// `v` cut into consecutive slices of the lengths `lens`.
fn cut<T>(mut v: &mut [T], lens: impl Iterator<Item = usize>) -> Vec<&mut [T]> {
    let mut out = Vec::new();
    for l in lens {
        let (head, tail) = v.split_at_mut(l);
        out.push(head);
        v = tail;
    }
    out
}

/// Which knots form the base layer: `knots` are the pixels' lists (`counts` knots each, in
/// increasing depth) and `t_codes` their depth codes (differences along each list, as the store
/// holds them). The base of a list is its bottom-up simplification at `eps`, keeping the
/// turning points of swings of at least `pin_swing` exactly where given (as the build keeps the
/// significant extrema), plus every refinement knot whose depth code equals that of the next
/// base knot. Lists of up to two knots are all base. Parallel over blocks of pixels.
pub fn base_layer(knots: &[Knot], counts: &[u32], t_codes: &[u32], eps: f32, pin_swing: Option<f32>) -> Result<Vec<bool>> {
    check_counts(knots.len(), counts, "knot")?;
    if t_codes.len() != knots.len() {
        return Err(Error::InvalidParameter(format!(
            "{} depth codes for {} knots",
            t_codes.len(),
            knots.len()
        )));
    }
    if !(eps.is_finite() && eps >= 0.0) {
        return Err(Error::InvalidParameter(format!("base layer ε {eps} must be finite and at least 0")));
    }
    let blocks = pixel_blocks(counts);
    let starts: Vec<usize> = blocks
        .iter()
        .scan(0usize, |k, &(p0, p1)| {
            let s = *k;
            *k += counts[p0..p1].iter().map(|&c| c as usize).sum::<usize>();
            Some(s)
        })
        .collect();
    let mut mask = vec![false; knots.len()];
    let lens = blocks
        .iter()
        .map(|&(p0, p1)| counts[p0..p1].iter().map(|&c| c as usize).sum::<usize>());
    let parts = cut(&mut mask, lens);
    parts
        .into_par_iter()
        .zip(blocks.par_iter().zip(&starts))
        .for_each(|(m, (&(p0, p1), &k0))| {
            let (mut pins, mut out, mut piece, mut codes) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let mut at = 0usize;
            for &c in &counts[p0..p1] {
                let c = c as usize;
                let (list, mk) = (&knots[k0 + at..k0 + at + c], &mut m[at..at + c]);
                mark_base(list, eps, pin_swing, mk, (&mut pins, &mut out, &mut piece));
                // A refinement knot of the same code as the next base knot would merge behind it.
                let mut code = 0u64;
                codes.clear();
                codes.extend(t_codes[k0 + at..k0 + at + c].iter().map(|&d| {
                    code += d as u64;
                    code
                }));
                let mut next = None;
                for i in (0..c).rev() {
                    if mk[i] {
                        next = Some(codes[i]);
                    } else if next == Some(codes[i]) {
                        mk[i] = true;
                    }
                }
                at += c;
            }
        });
    Ok(mask)
}

type Scratch<'a> = (&'a mut Vec<u32>, &'a mut Vec<Knot>, &'a mut Vec<Knot>);

/// Mark in `mk` the knots of `list` its bottom-up simplification keeps.
fn mark_base(list: &[Knot], eps: f32, pin_swing: Option<f32>, mk: &mut [bool], (pins, out, piece): Scratch) {
    if list.len() <= 2 {
        mk.fill(true);
        return;
    }
    match pin_swing {
        Some(s) => turning_points(list, s, pins),
        None => pins.clear(),
    }
    Simplifier::BottomUp.apply_pinned(list, eps, pins, out, piece);
    // The kept knots are knots of the list, in its order.
    let mut j = 0;
    for o in out.iter() {
        while j < list.len() && list[j] != *o {
            j += 1;
        }
        if j == list.len() {
            // Not a subset (cannot happen with bottom-up merges): keep the whole list as base.
            mk.fill(true);
            return;
        }
        mk[j] = true;
        j += 1;
    }
}

/// One layer's codes: knots per pixel, depth codes (differences along its lists), scalar codes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LayerCodes<S> {
    pub counts: Vec<u32>,
    pub t: Vec<u32>,
    pub s: Vec<S>,
}

/// The base and refinement layers' codes of a spline list's codes (`t` differences along each
/// pixel's list, `s` scalar codes, `counts` per pixel), `base` marking the base knots.
pub fn split_codes<S: Copy>(t: &[u32], s: &[S], counts: &[u32], base: &[bool]) -> Result<(LayerCodes<S>, LayerCodes<S>)> {
    check_counts(t.len(), counts, "knot")?;
    if s.len() != t.len() || base.len() != t.len() {
        return Err(Error::InvalidParameter(format!(
            "{} depth codes, {} scalar codes, {} base flags",
            t.len(),
            s.len(),
            base.len()
        )));
    }
    let nb = base.iter().filter(|&&b| b).count();
    let mut b = LayerCodes {
        counts: Vec::with_capacity(counts.len()),
        t: Vec::with_capacity(nb),
        s: Vec::with_capacity(nb),
    };
    let nr = t.len() - nb;
    let mut r = LayerCodes {
        counts: Vec::with_capacity(counts.len()),
        t: Vec::with_capacity(nr),
        s: Vec::with_capacity(nr),
    };
    let mut at = 0usize;
    for &c in counts {
        let (mut code, mut last_b, mut last_r) = (0u64, 0u64, 0u64);
        let (b0, r0) = (b.t.len(), r.t.len());
        for k in at..at + c as usize {
            code += t[k] as u64;
            let (layer, last) = if base[k] { (&mut b, &mut last_b) } else { (&mut r, &mut last_r) };
            layer.t.push((code - *last) as u32);
            layer.s.push(s[k]);
            *last = code;
        }
        b.counts.push((b.t.len() - b0) as u32);
        r.counts.push((r.t.len() - r0) as u32);
        at += c as usize;
    }
    Ok((b, r))
}

/// The spline lists from the two layers' decoded knots (`base` of `base_counts` per pixel,
/// `refine` of `refine_counts`, pixels in the same order): each pixel's two lists merged by
/// depth, a base knot first at equal depths. Parallel over blocks of pixels.
pub fn merge_layers(base: &[Knot], base_counts: &[u32], refine: &[Knot], refine_counts: &[u32]) -> Result<Vec<Knot>> {
    check_counts(base.len(), base_counts, "base layer")?;
    check_counts(refine.len(), refine_counts, "refinement layer")?;
    if base_counts.len() != refine_counts.len() {
        return Err(Error::InvalidParameter(format!(
            "the base layer has {} pixels, the refinement layer {}",
            base_counts.len(),
            refine_counts.len()
        )));
    }
    let both: Vec<u32> = base_counts.iter().zip(refine_counts).map(|(&a, &b)| a + b).collect();
    let blocks = pixel_blocks(&both);
    let sum = |c: &[u32], p0: usize, p1: usize| c[p0..p1].iter().map(|&v| v as usize).sum::<usize>();
    let firsts: Vec<(usize, usize)> = blocks
        .iter()
        .scan((0usize, 0usize), |k, &(p0, p1)| {
            let s = *k;
            *k = (k.0 + sum(base_counts, p0, p1), k.1 + sum(refine_counts, p0, p1));
            Some(s)
        })
        .collect();
    let mut out = vec![Knot::default(); base.len() + refine.len()];
    let parts = cut(&mut out, blocks.iter().map(|&(p0, p1)| sum(&both, p0, p1)));
    parts
        .into_par_iter()
        .zip(blocks.par_iter().zip(&firsts))
        .for_each(|(o, (&(p0, p1), &(b0, r0)))| {
            let (mut i, mut j, mut w) = (b0, r0, 0usize);
            for p in p0..p1 {
                let (ie, je) = (i + base_counts[p] as usize, j + refine_counts[p] as usize);
                while i < ie || j < je {
                    let take_base = j == je || (i < ie && base[i].t <= refine[j].t);
                    o[w] = if take_base { base[i] } else { refine[j] };
                    if take_base {
                        i += 1;
                    } else {
                        j += 1;
                    }
                    w += 1;
                }
            }
        });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quant::{decode_knots, encode_depths};
    use crate::spline::testing::{random_ray, Rng};

    /// Random spline lists (some empty or short) and their codes.
    fn lists(rng: &mut Rng, pixels: usize) -> (Vec<u32>, Vec<Knot>) {
        let mut counts = Vec::new();
        let mut knots = Vec::new();
        for p in 0..pixels {
            let n = match p % 7 {
                0 => 0,
                1 => 1,
                2 => 2,
                _ => 3 + (rng.next_u64() % 60) as usize,
            };
            let ray = if n == 0 { Vec::new() } else { random_ray(rng, n) };
            counts.push(ray.len() as u32);
            knots.extend(ray);
        }
        (counts, knots)
    }

    #[test]
    fn layers_split_and_merge_back_to_the_spline_exactly() {
        let mut rng = Rng(7);
        // Enough knots for several parallel blocks.
        let (counts, knots) = lists(&mut rng, 12000);
        assert!(knots.len() > 2 * BLOCK);
        // A coarse depth quantum makes codes coincide within lists (the tie rule at work).
        for q in [1e-3, 0.75] {
            let t: Vec<f32> = knots.iter().map(|k| k.t).collect();
            let d = encode_depths(&t, &counts, q, u32::MAX as u64).unwrap();
            let s: Vec<u16> = knots.iter().map(|k| (k.s * 65535.0).round() as u16).collect();
            let mask = base_layer(&knots, &counts, &d, 0.05, Some(0.1)).unwrap();
            // At the coarse quantum, knots of a list share depth codes (a difference of 0).
            let ties = d.iter().zip(&mask).filter(|(&c, &m)| c == 0 && !m).count();
            assert_eq!(
                ties > 0,
                q > 0.5,
                "quantum {q}: {ties} refinement knots at the depth of the knot before"
            );
            let nb = mask.iter().filter(|&&b| b).count();
            assert!(nb < knots.len() * 3 / 4 && nb > 0, "{nb} of {} knots in the base", knots.len());
            let (b, r) = split_codes(&d, &s, &counts, &mask).unwrap();
            let full = decode_knots(&d, &s, &counts, q, 16).unwrap();
            let kb = decode_knots(&b.t, &b.s, &b.counts, q, 16).unwrap();
            let kr = decode_knots(&r.t, &r.s, &r.counts, q, 16).unwrap();
            assert_eq!(merge_layers(&kb, &b.counts, &kr, &r.counts).unwrap(), full, "quantum {q}");
        }
    }

    #[test]
    fn the_base_layer_is_a_spline_within_eps_of_the_full_one_with_its_ends_and_extrema() {
        let mut rng = Rng(11);
        let (counts, knots) = lists(&mut rng, 500);
        let d = encode_depths(&knots.iter().map(|k| k.t).collect::<Vec<_>>(), &counts, 1e-4, u32::MAX as u64).unwrap();
        let eps = 0.04;
        let mask = base_layer(&knots, &counts, &d, eps, Some(2.0 * eps)).unwrap();
        let (mut at, mut pins) = (0usize, Vec::new());
        for &c in &counts {
            let c = c as usize;
            let list = &knots[at..at + c];
            let base: Vec<Knot> = list.iter().zip(&mask[at..at + c]).filter(|(_, &m)| m).map(|(k, _)| *k).collect();
            if c > 0 {
                assert!(mask[at] && mask[at + c - 1], "a list's ends are base knots");
                assert!(crate::spline::max_vertical_error(list, &base) <= eps + 1e-6);
                turning_points(list, 2.0 * eps, &mut pins);
                assert!(
                    pins.iter().all(|&p| mask[at + p as usize]),
                    "the significant extrema are base knots"
                );
            }
            at += c;
        }
        assert!(base_layer(&knots, &counts, &d[1..], eps, None).is_err());
        assert!(base_layer(&knots, &counts, &d, f32::NAN, None).is_err());
        assert!(merge_layers(&knots, &counts, &knots[..0], &counts[..1]).is_err());
    }
}
