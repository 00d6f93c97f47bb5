//! The greedy simplifiers the seed compares against (§8.5).

use super::{cone, Knot};

/// Lokovic & Veach: grow a segment from its origin while some line through the origin stays
/// within `ε` of every knot visited (a shrinking slope cone); when the next knot would empty
/// the cone, end the segment at the last knot's depth with the cone's middle slope, so the new
/// knot may sit up to `ε` off the original scalar. That knot is the next origin.
pub fn lokovic_veach(knots: &[Knot], eps: f32, out: &mut Vec<Knot>) {
    lokovic_veach_pinned(knots, eps, &[], out)
}

/// [`lokovic_veach`] where the knots at the indices `pins` (increasing) keep their exact
/// values: a segment ends at a pinned knot on the line through it whenever that line stays
/// within `ε` of the knots it spans, and otherwise one knot before it, so that the next
/// segment (a single step) reaches it exactly.
pub fn lokovic_veach_pinned(knots: &[Knot], eps: f32, pins: &[u32], out: &mut Vec<Knot>) {
    out.clear();
    let n = knots.len();
    if n <= 2 {
        out.extend_from_slice(knots);
        return;
    }
    let eps = eps as f64;
    let mut origin = knots[0];
    let (mut ot, mut os) = (origin.t as f64, origin.s as f64);
    out.push(origin);
    // The slope cone [lo, hi] of the lines through the origin within ε of the knots so far.
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut j = 1;
    let mut pins = pins.iter().map(|&p| p as usize).skip_while(|&p| p == 0);
    let mut pin = pins.next().unwrap_or(usize::MAX);
    // Every segment ends at knot j − 1 (the last one that fit).
    while j < n {
        if j == pin {
            // A pin ends the segment on itself if the line to it stays within the cone.
            let k = knots[j];
            let m = (k.s as f64 - os) / (k.t as f64 - ot).max(1e-30);
            if lo <= m && m <= hi {
                origin = k;
                (ot, os) = (k.t as f64, k.s as f64);
                out.push(origin);
                lo = f64::NEG_INFINITY;
                hi = f64::INFINITY;
                j += 1;
                pin = pins.next().unwrap_or(usize::MAX);
                continue;
            }
        } else {
            // The knots up to the next pin, in one loop (a pin at the end keeps the last knot's
            // exact value too, as a brick's part needs to join the next).
            let stop = pin.min(n);
            let mut all_fit = true;
            for k in &knots[j..stop] {
                let dt = (k.t as f64 - ot).max(1e-30);
                let ds = k.s as f64 - os;
                // The knot's own cone [(ds − ε)/dt, (ds + ε)/dt] narrows [lo, hi]; written as
                // comparisons (maxsd/minsd, no NaN handling), so that the only branch is
                // whether the cone stays open (taken until the segment ends).
                let inv = 1.0 / dt;
                let (a, b) = ((ds - eps) * inv, (ds + eps) * inv);
                let nlo = if a > lo { a } else { lo };
                let nhi = if b < hi { b } else { hi };
                if nlo <= nhi {
                    lo = nlo;
                    hi = nhi;
                    j += 1;
                    continue;
                }
                all_fit = false;
                break;
            }
            if all_fit {
                continue;
            }
        }
        // End the segment at knot j − 1 with the middle slope of the cone (a pin that did
        // not fit is then one step away, which always fits).
        let k = knots[j - 1];
        let m = pick_slope(origin, k.t, lo, hi);
        let s = os + m * (k.t as f64 - ot);
        origin = Knot { t: k.t, s: s as f32 };
        (ot, os) = (origin.t as f64, origin.s as f64);
        out.push(origin);
        lo = f64::NEG_INFINITY;
        hi = f64::INFINITY;
    }
    let k = knots[n - 1];
    let m = if lo.is_finite() && hi.is_finite() {
        pick_slope(origin, k.t, lo, hi)
    } else {
        0.0
    };
    if out.last().map(|o| o.t) != Some(k.t) {
        let s = os + m * (k.t as f64 - ot);
        out.push(Knot { t: k.t, s: s as f32 });
    }
}

/// The middle of the slope cone `[lo, hi]`, moved (within the cone) so that the segment's
/// end value at `t_end` stays inside the scalar range [0, 1] where the cone allows it.
fn pick_slope(origin: Knot, t_end: f32, lo: f64, hi: f64) -> f64 {
    let dt = (t_end as f64 - origin.t as f64).max(1e-30);
    let mid = 0.5 * (lo + hi);
    // Where the middle slope ends well inside [0, 1] (by far more than the bounds below are
    // rounded), neither clamp moves it: the common case, without two divisions on the
    // chain from one segment to the next.
    let end = origin.s as f64 + mid * dt;
    if end > 1e-9 && end < 1.0 - 1e-9 {
        return mid;
    }
    let (r0, r1) = ((0.0 - origin.s as f64) / dt, (1.0 - origin.s as f64) / dt);
    mid.clamp(r0, r1).clamp(lo, hi)
}

/// Srivastava: like Lokovic–Veach but every knot is an original knot. From an anchor, visit
/// the following knots in order until one cannot be the segment's end (some knot in between
/// would be more than `ε` off); the knot before it ends the segment and anchors the next.
pub fn srivastava(knots: &[Knot], eps: f32, out: &mut Vec<Knot>) {
    out.clear();
    if knots.len() <= 2 {
        out.extend_from_slice(knots);
        return;
    }
    let eps64 = eps as f64 + 1e-6;
    let n = knots.len();
    let mut a = 0usize;
    out.push(knots[0]);
    while a < n - 1 {
        let mut end = a + 1;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut j = a + 2;
        while j < n {
            // Cone of the knots strictly between a and j.
            let (cl, ch) = cone(knots[a], knots[j - 1], eps64);
            lo = lo.max(cl);
            hi = hi.min(ch);
            let dt = (knots[j].t as f64 - knots[a].t as f64).max(1e-30);
            let m = (knots[j].s as f64 - knots[a].s as f64) / dt;
            if m >= lo && m <= hi {
                end = j;
                j += 1;
            } else {
                break;
            }
        }
        out.push(knots[end]);
        a = end;
    }
}
