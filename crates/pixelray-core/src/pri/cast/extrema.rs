//! The trilinear field's extrema along a ray: a cell's cubic and its critical points, the
//! exact (min, max) of a whole ray (the MM-PRI with `exact_mm`) and the peak between two knots.

use super::*;

/// Exact `(min, max)` of the trilinear scalar along pixel `(ix, iy)`'s ray, or
/// `(+inf, -inf)` when it misses. Walks the cells the ray crosses; inside a cell the scalar
/// is a cubic in `t`, whose extrema are at the cell faces or at the roots of its derivative.
/// Constant blocks of the min–max grid are answered by their value. This is what the MM-PRI
/// stores: the maximum of a trilinear field sits at voxel corners and kinks that uniform
/// steps miss by a first-order error (seed §7.1: "the function extrema ... lie on knot
/// locations" holds for the linear-cell model, not for trilinear cells).
///
/// `known` is a range already reached on the ray (e.g. the knots'): blocks and cells whose
/// grid values lie inside it cannot widen it (trilinear values stay within the corner values)
/// and are skipped, which leaves only a few cells to solve.
pub fn exact_min_max(vol: &Volume, cam: &ViewCamera, ix: usize, iy: usize, known: [f32; 2]) -> [f32; 2] {
    let mut mm = known;
    let Some((ray, t_in, t_out)) = pixel_ray(vol, cam, ix, iy) else {
        return mm;
    };
    let dims = vol.dims();
    let grid = vol.grid();
    let upd = |mm: &mut [f32; 2], v: f32| {
        mm[0] = mm[0].min(v);
        mm[1] = mm[1].max(v);
    };
    let ncell = [dims[0].max(2) - 1, dims[1].max(2) - 1, dims[2].max(2) - 1];
    let eps_t = 1e-9 * (t_out - t_in).max(1.0);
    upd(&mut mm, vol.sample(ray.at(t_in)));
    upd(&mut mm, vol.sample(ray.at(t_out)));
    let mut t = t_in;
    while t < t_out - eps_t {
        let (c, t_exit) = cell_after(&ray, t, eps_t, ncell, t_out);
        let b = [c[0] / BLOCK_CELLS, c[1] / BLOCK_CELLS, c[2] / BLOCK_CELLS];
        let fb = grid.flat(b);
        if grid.constant[fb] || (grid.min[fb] >= mm[0] && grid.max[fb] <= mm[1]) {
            if grid.constant[fb] {
                upd(&mut mm, grid.min[fb]);
            }
            let te = ray.block_exit(b, dims).min(t_out);
            t = if te > t + eps_t { te } else { t_exit.max(t + eps_t * 8.0) };
            continue;
        }
        let t1 = t_exit.max(t + eps_t * 8.0).min(t_out);
        if cell_extrema(vol, &ray, c, t, t1, &mut mm) {
            upd(&mut mm, vol.sample(ray.at(t1)));
        }
        t = t1;
    }
    mm
}

/// The grid values at the corners of cell `c`, `c000, c100, c010, c001, c110, c101, c011, c111`.
#[inline]
pub(super) fn cell_corners(vol: &Volume, c: [usize; 3]) -> [f64; 8] {
    let g = |x: usize, y: usize, z: usize| vol.at(c[0] + x, c[1] + y, c[2] + z) as f64;
    [
        g(0, 0, 0),
        g(1, 0, 0),
        g(0, 1, 0),
        g(0, 0, 1),
        g(1, 1, 0),
        g(1, 0, 1),
        g(0, 1, 1),
        g(1, 1, 1),
    ]
}

/// The interior critical points `(t, value)` of the trilinear scalar along the ray in cell
/// `c` on `(t0, t1)` (NaN where there is none), and the scalar as a cubic in `τ = t − t0`
/// there (`f0 + f1 τ + f2 τ² + f3 τ³`: its value at the cell's far face too, without
/// sampling the grid again).
pub(super) fn cell_critical_points(ray: &Ray, c: [usize; 3], corners: &[f64; 8], t0: f64, t1: f64) -> ([(f64, f64); 2], [f64; 4]) {
    let none = [(f64::NAN, f64::NAN); 2];
    let [c000, c100, c010, c001, c110, c101, c011, c111] = *corners;
    let a1 = c100 - c000;
    let a2 = c010 - c000;
    let a3 = c001 - c000;
    let a4 = c110 - c100 - c010 + c000;
    let a5 = c101 - c100 - c001 + c000;
    let a6 = c011 - c010 - c001 + c000;
    let a7 = c111 - c110 - c101 - c011 + c100 + c010 + c001 - c000;
    // Local coordinates u = pu + du·τ (τ = t - t0); f(τ) = f0 + f1 τ + f2 τ² + f3 τ³, whose
    // f1 is the gradient at p along d and f2, f3 the mixed terms.
    let [pu, pv, pw] = [
        ray.o[0] + t0 * ray.d[0] - c[0] as f64,
        ray.o[1] + t0 * ray.d[1] - c[1] as f64,
        ray.o[2] + t0 * ray.d[2] - c[2] as f64,
    ];
    let [du, dv, dw] = ray.d;
    let (b4, b5, b6) = (a4 + a7 * pw, a5 + a7 * pv, a6 + a7 * pu);
    let fu = a1 + a4 * pv + b5 * pw;
    let fv = a2 + b4 * pu + a6 * pw;
    let fw = a3 + a5 * pu + b6 * pv;
    let f = [
        c000 + pu * (a1 + pv * b4 + a5 * pw) + pv * (a2 + a6 * pw) + a3 * pw,
        fu * du + fv * dv + fw * dw,
        du * dv * b4 + du * dw * b5 + dv * dw * b6,
        a7 * du * dv * dw,
    ];
    if a4 == 0.0 && a5 == 0.0 && a6 == 0.0 && a7 == 0.0 {
        return (none, f); // linear in the cell: extrema at the faces
    }
    // f' = 3 f3 τ² + 2 f2 τ + f1.
    let (qa, qb, qc) = (3.0 * f[3], 2.0 * f[2], f[1]);
    let len = t1 - t0;
    let mut roots = [f64::NAN; 2];
    if qa.abs() < 1e-14 {
        if qb.abs() > 1e-14 {
            roots[0] = -qc / qb;
        }
    } else {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            let q = -0.5 * (qb + qb.signum() * sq);
            roots[0] = q / qa;
            if q != 0.0 {
                roots[1] = qc / q;
            }
        }
    }
    let mut out = none;
    for (o, r) in out.iter_mut().zip(roots) {
        if r > 0.0 && r < len {
            *o = (t0 + r, cubic(&f, r));
        }
    }
    (out, f)
}

/// The cubic `f0 + f1 τ + f2 τ² + f3 τ³` at `τ`.
#[inline(always)]
pub(super) fn cubic(f: &[f64; 4], r: f64) -> f64 {
    f[0] + r * (f[1] + r * (f[2] + r * f[3]))
}

/// Widen `mm` by the interior extrema of the trilinear cubic in cell `c` on `[t0, t1]`.
/// False when the cell's corners lie within `mm`, so nothing in the cell can widen it.
pub(super) fn cell_extrema(vol: &Volume, ray: &Ray, c: [usize; 3], t0: f64, t1: f64, mm: &mut [f32; 2]) -> bool {
    let corners = cell_corners(vol, c);
    let lo = corners.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = corners.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if lo >= mm[0] as f64 && hi <= mm[1] as f64 {
        return false; // cannot widen the range
    }
    for (t, v) in cell_critical_points(ray, c, &corners, t0, t1).0 {
        if t.is_finite() {
            mm[0] = mm[0].min(v as f32);
            mm[1] = mm[1].max(v as f32);
        }
    }
    true
}

/// The highest point of the trilinear scalar on `(ta, tb)` if it is above `floor`: at an
/// interior critical point of a cell's cubic or at a cell face (the scalar has a kink there).
/// Cells whose corners all lie at or below `floor` are passed over.
pub(super) fn peak_between(vol: &Volume, ray: &Ray, ta: f64, tb: f64, eps_t: f64, floor: f64) -> Option<(f64, f64)> {
    let sm = vol.sampler();
    let mut best: Option<(f64, f64)> = None;
    let mut take = |t: f64, v: f64| {
        if v > best.map_or(floor, |b| b.1) {
            best = Some((t, v));
        }
    };
    for_cells(ray, ta, tb, eps_t, vol.ncell(), |c, t, te| {
        let (k, _, hi) = sm.corners_range(c);
        if hi as f64 > floor {
            let (points, f) = cell_critical_points(ray, c, &k.map(f64::from), t, te);
            for (tc, v) in points {
                if tc.is_finite() {
                    take(tc, v);
                }
            }
            if te < tb - eps_t {
                take(te, cubic(&f, te - t));
            }
        }
        true
    });
    best
}
