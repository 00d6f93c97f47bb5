//! The seed's bottom-up pairwise-merge simplification (§8.5, after Duchaineau's terrain
//! simplification in 1D).
//!
//! Pass over the current segments in non-overlapping pairs `(i, i+1)`, `i` even; merge a pair
//! into one segment (dropping its middle knot) when every *original* knot between its outer
//! knots lies within `ε` of the merged segment. Repeat until a pass merges nothing. Knots are
//! always original knots, so endpoints never over- or undershoot (Fig. 17).
//!
//! One refinement over the seed's text: with the pairing always starting at segment 0, a
//! spline can stop with two neighbouring segments that would merge but never form a pair
//! (the parity of the pairs is fixed by earlier merges). So when a pass merges nothing, one
//! pass with the pairs shifted by one segment is tried; the algorithm stops when both fail.
//!
//! [`bottom_up_ordered`] is the same merge with the same test, done one merge at a time,
//! cheapest first (the merge whose farthest original knot is nearest to the merged segment).
//! Its merge order does not depend on `ε` (ε only decides where it stops), so its knot count
//! can never grow with `ε` — a guarantee the pass-based version does not have.

use super::{within, Knot};

pub fn bottom_up(knots: &[Knot], eps: f32, out: &mut Vec<Knot>) {
    out.clear();
    if knots.len() <= 2 {
        out.extend_from_slice(knots);
        return;
    }
    let eps = eps as f64;
    // Current spline as indices into the original knots.
    let mut cur: Vec<usize> = (0..knots.len()).collect();
    let mut next: Vec<usize> = Vec::with_capacity(knots.len());
    let mut shift = 0usize;
    loop {
        next.clear();
        let nseg = cur.len() - 1;
        let mut merged = false;
        let mut i = 0;
        if shift == 1 && nseg > 0 {
            next.push(cur[0]);
            i = 1;
        }
        while i < nseg {
            next.push(cur[i]);
            if i + 1 < nseg {
                let (a, c) = (cur[i], cur[i + 2]);
                if within(knots[a], knots[c], &knots[a + 1..c], eps) {
                    merged = true;
                } else {
                    next.push(cur[i + 1]);
                }
                i += 2;
            } else {
                i += 1;
            }
        }
        next.push(cur[nseg]);
        std::mem::swap(&mut cur, &mut next);
        if merged {
            shift = 0;
        } else if shift == 0 {
            shift = 1;
        } else {
            break;
        }
    }
    out.extend(cur.iter().map(|&i| knots[i]));
}

/// Largest vertical distance of `knots[a+1..c]` from the segment `knots[a]`–`knots[c]`.
fn merge_cost(knots: &[Knot], a: usize, c: usize) -> f64 {
    let (ka, kc) = (knots[a], knots[c]);
    let (ta, sa) = (ka.t as f64, ka.s as f64);
    let dt = kc.t as f64 - ta;
    let m = if dt > 0.0 { (kc.s as f64 - sa) / dt } else { 0.0 };
    knots[a + 1..c]
        .iter()
        .map(|k| ((sa + m * (k.t as f64 - ta)) - k.s as f64).abs())
        .fold(0.0, f64::max)
}

/// Cheapest-first bottom-up merging (see the module notes); monotone in `ε`.
pub fn bottom_up_ordered(knots: &[Knot], eps: f32, out: &mut Vec<Knot>) {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    out.clear();
    let n = knots.len();
    if n <= 2 {
        out.extend_from_slice(knots);
        return;
    }
    let tol = eps as f64 + 1e-6;
    let mut prev: Vec<usize> = (0..n).map(|i| i.wrapping_sub(1)).collect();
    let mut next: Vec<usize> = (1..=n).collect();
    let mut alive = vec![true; n];
    let mut stamp = vec![0u32; n];
    // (cost bits, knot, stamp): f64 costs are ≥ 0, so their bit patterns order like the values.
    // Only merges within `tol` enter the heap: a knot's cost changes only when a neighbour
    // goes, and it is recomputed (and pushed if it fits) then, so the pops are still the
    // cheapest merges in order.
    let mut heap: BinaryHeap<Reverse<(u64, usize, u32)>> = (1..n - 1)
        .filter_map(|j| {
            let c = merge_cost(knots, j - 1, j + 1);
            (c <= tol).then_some(Reverse((c.to_bits(), j, 0u32)))
        })
        .collect::<Vec<_>>()
        .into();
    while let Some(Reverse((_, j, st))) = heap.pop() {
        if !alive[j] || st != stamp[j] {
            continue;
        }
        alive[j] = false;
        let (a, c) = (prev[j], next[j]);
        next[a] = c;
        prev[c] = a;
        for k in [a, c] {
            if k != 0 && k != n - 1 {
                stamp[k] += 1;
                let cost = merge_cost(knots, prev[k], next[k]);
                if cost <= tol {
                    heap.push(Reverse((cost.to_bits(), k, stamp[k])));
                }
            }
        }
    }
    out.extend((0..n).filter(|&i| alive[i]).map(|i| knots[i]));
}
