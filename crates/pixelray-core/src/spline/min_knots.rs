//! The minimum-knot simplification under the bottom-up constraint (endpoints on original
//! knots, every original knot within `ε`): a shortest path over the ray by dynamic
//! programming. For each knot `i` the reachable ends `j` are found with a slope cone that is
//! abandoned as soon as it is empty. Used as the lower bound in the benchmark.

use super::{cone, Knot};

pub fn min_knots(knots: &[Knot], eps: f32, out: &mut Vec<Knot>) {
    out.clear();
    let n = knots.len();
    if n <= 2 {
        out.extend_from_slice(knots);
        return;
    }
    // Slightly looser than `within`'s tolerance so that this stays a lower bound of the
    // other methods under float rounding.
    let eps = eps as f64 + 1.5e-6;
    // best[j] = fewest segments from 0 to j; prev[j] = the knot before j on that path.
    let mut best = vec![usize::MAX; n];
    let mut prev = vec![0usize; n];
    best[0] = 0;
    for i in 0..n - 1 {
        let bi = best[i];
        if bi == usize::MAX {
            continue;
        }
        // i -> i+1 is always valid.
        if bi + 1 < best[i + 1] {
            best[i + 1] = bi + 1;
            prev[i + 1] = i;
        }
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for j in i + 2..n {
            let (cl, ch) = cone(knots[i], knots[j - 1], eps);
            lo = lo.max(cl);
            hi = hi.min(ch);
            if lo > hi {
                break;
            }
            let dt = (knots[j].t as f64 - knots[i].t as f64).max(1e-30);
            let m = (knots[j].s as f64 - knots[i].s as f64) / dt;
            if m >= lo && m <= hi && bi + 1 < best[j] {
                best[j] = bi + 1;
                prev[j] = i;
            }
        }
    }
    let mut path = vec![n - 1];
    let mut j = n - 1;
    while j != 0 {
        j = prev[j];
        path.push(j);
    }
    out.extend(path.iter().rev().map(|&i| knots[i]));
}
