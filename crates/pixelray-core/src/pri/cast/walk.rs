//! The cells a ray crosses (a 3D DDA over the grid's cells), for the exact extrema and the
//! peak search.

use super::*;

/// The cell containing the ray just after `t` and the t where the ray leaves it.
#[inline]
pub(super) fn cell_after(ray: &Ray, t: f64, eps_t: f64, ncell: [usize; 3], t_end: f64) -> ([usize; 3], f64) {
    let tm = t + eps_t * 4.0;
    let mut c = [0usize; 3];
    let mut t_exit = t_end;
    for a in 0..3 {
        let p = ray.o[a] + tm * ray.d[a];
        let ci = (p.max(0.0) as usize).min(ncell[a] - 1);
        c[a] = ci;
        let d = ray.d[a];
        if d > 1e-15 {
            t_exit = t_exit.min(((ci + 1) as f64 - ray.o[a]) * ray.inv[a]);
        } else if d < -1e-15 {
            t_exit = t_exit.min((ci as f64 - ray.o[a]) * ray.inv[a]);
        }
    }
    (c, t_exit)
}

/// The cells the ray crosses on `[t0, t1]`, front to back, each with the stretch `(ta, tb)`
/// of the ray inside it (a 3D DDA over the grid's cells; stretches shorter than a few
/// `eps_t`, where the ray passes an edge or corner, are left out: their values are the
/// neighbours' face values). `f` returns false to stop.
#[inline(always)]
pub(super) fn for_cells(ray: &Ray, t0: f64, t1: f64, eps_t: f64, ncell: [usize; 3], mut f: impl FnMut([usize; 3], f64, f64) -> bool) {
    if t0 >= t1 - eps_t {
        return;
    }
    let (mut c, _) = cell_after(ray, t0, eps_t, ncell, t1);
    // Per axis, where the ray leaves the cell (the plane's t, not stepped: no drift).
    let exit = |a: usize, ca: usize| -> f64 {
        let d = ray.d[a];
        if d > 1e-15 {
            ((ca + 1) as f64 - ray.o[a]) * ray.inv[a]
        } else if d < -1e-15 {
            (ca as f64 - ray.o[a]) * ray.inv[a]
        } else {
            f64::INFINITY
        }
    };
    let mut next = [exit(0, c[0]), exit(1, c[1]), exit(2, c[2])];
    let mut t = t0;
    loop {
        let ax = first_min3(&next);
        let last = next[ax] >= t1 - eps_t;
        let te = if last { t1 } else { next[ax] };
        if te > t + 8.0 * eps_t && !f(c, t, te) {
            return;
        }
        if last {
            return;
        }
        t = t.max(te);
        // Step into the next cell along `ax`; leaving the grid ends the walk.
        if !step_index(&mut c[ax], ray.d[ax] > 0.0, ncell[ax]) {
            return;
        }
        next[ax] = exit(ax, c[ax]);
    }
}

/// The index of the smallest of three (the first of equal ones), by conditional moves: which
/// axis a diagonal ray crosses next follows no pattern a branch predictor could learn.
#[inline(always)]
pub(super) fn first_min3(v: &[f64; 3]) -> usize {
    let a = (v[1] < v[0]) as usize;
    let m = if v[1] < v[0] { v[1] } else { v[0] };
    if v[2] < m {
        2
    } else {
        a
    }
}

/// Move index `i` one up (or down) in `0..n`; false where that leaves the range.
#[inline(always)]
pub(super) fn step_index(i: &mut usize, up: bool, n: usize) -> bool {
    if up {
        if *i + 1 >= n {
            return false;
        }
        *i += 1;
    } else {
        if *i == 0 {
            return false;
        }
        *i -= 1;
    }
    true
}

/// Widen `mm` by the trilinear scalar's extrema on `[t0, t1]`, cell by cell. Values in a cell
/// (its faces too) stay within its corners' range, so only the cells whose corners reach
/// outside `mm` are solved.
pub(super) fn walk_cells(vol: &Volume, ray: &Ray, t0: f64, t1: f64, eps_t: f64, mm: &mut [f32; 2]) {
    let sm = vol.sampler();
    for_cells(ray, t0, t1, eps_t, vol.ncell(), |c, ta, tb| {
        let (k, lo, hi) = sm.corners_range(c);
        if lo < mm[0] || hi > mm[1] {
            let (points, f) = cell_critical_points(ray, c, &k.map(f64::from), ta, tb);
            for (t, v) in points {
                if t.is_finite() {
                    mm[0] = mm[0].min(v as f32);
                    mm[1] = mm[1].max(v as f32);
                }
            }
            let v = cubic(&f, tb - ta) as f32;
            mm[0] = mm[0].min(v);
            mm[1] = mm[1].max(v);
        }
        true
    });
}

/// Widen `mm` by the trilinear scalar's extrema on the ray's stretches in non-constant blocks
/// (`spans`, as the block walk lists them): a block whose grid values lie inside `mm` cannot
/// widen it, so only the others are walked cell by cell.
pub(super) fn walk_spans(vol: &Volume, ray: &Ray, spans: &[BlockSpan], eps_t: f64, mm: &mut [f32; 2]) {
    let grid = vol.grid();
    for sp in spans {
        let inside = sp.block != u32::MAX && {
            let fb = sp.block as usize;
            grid.min[fb] >= mm[0] && grid.max[fb] <= mm[1]
        };
        if !inside {
            walk_cells(vol, ray, sp.t0, sp.t1, eps_t, mm);
        }
    }
}
