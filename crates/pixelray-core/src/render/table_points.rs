//! The TF table's entries inside a segment's scalar range: where a piecewise-linear table
//! can kink.

use super::*;

/// The table entries strictly inside the scalar range of `a→b`, as points `(t, s, rgba)` in
/// traversal order, with the two ends: where the piecewise-linear table can have a kink.
pub(crate) fn table_points(table: &crate::tf::TfTable, a: Knot, b: Knot, f: impl FnMut(f32, f32, [f32; 4]) -> bool) {
    table_points_among(table, None, a, b, f)
}

/// [`table_points`] with only the entries of `among` (increasing) inside the range, when
/// given: between two of them the table is monotone in every channel a caller looks at.
pub(crate) fn table_points_among(
    table: &crate::tf::TfTable,
    among: Option<&[u32]>,
    a: Knot,
    b: Knot,
    mut f: impl FnMut(f32, f32, [f32; 4]) -> bool,
) {
    if !f(a.t, a.s, table.sample(a.s)) {
        return;
    }
    let n1 = (table.len() - 1) as f32;
    let (x0, x1) = (a.s.clamp(0.0, 1.0) * n1, b.s.clamp(0.0, 1.0) * n1);
    let ds = b.s - a.s;
    let mut at = |e: usize| {
        let s = e as f32 / n1;
        let t = a.t + (b.t - a.t) * ((s - a.s) / ds);
        f(t, s, table.rgba[e])
    };
    // The entries strictly inside, as the range [lo, hi] in scalar order.
    let (lo, hi, up) = if x1 > x0 {
        (x0.floor() as usize + 1, (x1.ceil() as usize).saturating_sub(1), true)
    } else if x1 < x0 {
        (x1.floor() as usize + 1, (x0.ceil() as usize).saturating_sub(1), false)
    } else {
        (1, 0, true)
    };
    let hi = hi.min(table.len() - 1);
    if lo <= hi {
        let go = match among {
            None if up => (lo..=hi).all(&mut at),
            None => (lo..=hi).rev().all(&mut at),
            Some(list) => {
                let (i0, i1) = (
                    list.partition_point(|&e| (e as usize) < lo),
                    list.partition_point(|&e| (e as usize) <= hi),
                );
                let inside = list[i0..i1].iter().map(|&e| e as usize);
                if up {
                    inside.clone().all(&mut at)
                } else {
                    inside.rev().all(&mut at)
                }
            }
        };
        if !go {
            return;
        }
    }
    f(b.t, b.s, table.sample(b.s));
}

/// The entries where the table's opacity turns: where the sign (−, 0, +) of its change from
/// the entry before differs from that of its change to the entry after. Between two of them
/// (and the ends) the opacity is monotone.
pub(crate) fn alpha_turns(table: &crate::tf::TfTable) -> Vec<u32> {
    let a: Vec<f32> = table.rgba.iter().map(|c| c[3]).collect();
    let sign = |d: f32| (d > 0.0) as i8 - (d < 0.0) as i8;
    (1..a.len().saturating_sub(1))
        .filter(|&e| sign(a[e] - a[e - 1]) != sign(a[e + 1] - a[e]))
        .map(|e| e as u32)
        .collect()
}
