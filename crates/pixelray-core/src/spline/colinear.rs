//! Exact colinear-run removal (ε = 0): drop a knot when it lies on the line through its
//! original neighbours (to f32 rounding). No error is introduced.

use super::Knot;

pub fn colinear(knots: &[Knot], out: &mut Vec<Knot>) {
    out.clear();
    if knots.len() <= 2 {
        out.extend_from_slice(knots);
        return;
    }
    out.push(knots[0]);
    for w in knots.windows(3) {
        let (a, b, c) = (w[0], w[1], w[2]);
        let (ta, tb, tc) = (a.t as f64, b.t as f64, c.t as f64);
        let on_line = (a.s as f64 + (c.s as f64 - a.s as f64) * (tb - ta) / (tc - ta) - b.s as f64).abs() <= 1e-7;
        if !on_line {
            out.push(b);
        }
    }
    out.push(knots[knots.len() - 1]);
}
