//! Brick-major casts (docs/scale.md): the build of a volume larger than memory.
//!
//! A **brick** is a box of the volume's grid points, held as its own [`Volume`] (so its min–max
//! grid and sampler are the cast loop's as they are): the points `origin .. origin + dims`
//! of the whole grid. Bricks are cut at multiples of a brick size in cells and keep the
//! points of their far faces, which the next brick along also holds (a one-voxel ghost
//! layer): every cell belongs to exactly one brick with all eight corners, so a trilinear
//! sample in it is the whole volume's.
//!
//! [`cast_brick`] casts, for one view sample, the part of every pixel's ray inside the brick:
//! the knots on the view's own step grid (`t_in + k·h` of the whole ray; a step belongs to
//! the brick whose stretch `[ta, tb)` of the ray holds it), plus a knot where the ray enters
//! or leaves the brick between two steps, the true peaks beside the part's maxima and the
//! part's (min, max). Two bricks that share a face compute its t from the same plane and the
//! same ray, so the stretches of one ray partition it exactly.
//!
//! [`merge_tile`] joins, for one image tile, the parts of each pixel's ray in depth order
//! (a knot at the same t as the previous part's last is dropped), simplifies the whole ray
//! (or takes parts already simplified in their bricks with their ends kept: every original
//! sample is within ε either way), builds the RLS-PRI and merges the ranges. A volume cast
//! as one brick gives the knots of [`super::cast_view`] exactly.

use super::cast::{cast_part, CastScratch, PixelRay, Steps};
use super::{rls, CastParams};
use crate::geom::{dot, sub, ViewCamera};
use crate::spline::{self, Knot};
use crate::volume::Volume;
use crate::{Error, Result};
use rayon::prelude::*;

/// The parts of one view's rays inside one brick, pixel by pixel in tile-major order (tiles
/// row-major, pixels row-major inside a tile), only pixels whose ray crosses the brick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PartialRays {
    /// Row-major pixel indices `iy * N + ix`.
    pub pixels: Vec<u32>,
    /// Knots per pixel.
    pub counts: Vec<u32>,
    pub knots: Vec<Knot>,
    /// The part's (min, max): the knots', or the exact extrema of the field on it.
    pub mm: Vec<[f32; 2]>,
    /// Knots the cast loop produced before any simplification.
    pub raw_knots: u64,
}

/// One brick's parts for one tile, borrowed (what [`merge_tile`] takes).
#[derive(Debug, Clone, Copy)]
pub struct PartRef<'a> {
    pub pixels: &'a [u32],
    pub counts: &'a [u32],
    pub knots: &'a [Knot],
    pub mm: &'a [[f32; 2]],
}

/// One tile of a view sample, merged from its bricks' parts: per pixel (row-major inside
/// the tile) the MM-PRI value and the LS-PRI and RLS-PRI knot lists, concatenated.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TilePri {
    /// The tile's rows and columns (edge tiles are cut to the image).
    pub shape: [usize; 2],
    pub mm: Vec<[f32; 2]>,
    pub ls_counts: Vec<u32>,
    pub ls_knots: Vec<Knot>,
    pub rls_counts: Vec<u32>,
    pub rls_knots: Vec<Knot>,
    pub rls_run_start: Vec<u8>,
    pub rays_hit: u64,
}

/// Pixel columns `x0..x1` and rows `y0..y1` of a view whose rays may cross the box of grid
/// points `lo..=hi` (voxel indices of the whole volume), or `None` when none can: the box's
/// corners projected on the image plane, widened by one pixel.
pub fn pixel_rect(cam: &ViewCamera, lo: [usize; 3], hi: [usize; 3]) -> Option<[usize; 4]> {
    let sp = cam.vbox.spacing;
    // In the whole view's pixels, then moved to the window's.
    let n = cam.window.full_px as f64;
    let (ox, oy) = (cam.window.x0 as f64, cam.window.y0 as f64);
    let p = cam.pixel_size();
    let c = cam.vbox.center();
    let (mut u0, mut u1, mut v0, mut v1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for corner in 0..8 {
        let pick = |a: usize| if corner >> a & 1 == 1 { hi[a] } else { lo[a] } as f64 * sp[a];
        let w = sub([pick(0), pick(1), pick(2)], c);
        // Pixel coordinates of the point (ix + ½ = x / p + N / 2, iy + ½ = N / 2 − y / p).
        let (u, v) = (dot(w, cam.right) / p + n * 0.5 - 0.5 - ox, n * 0.5 - dot(w, cam.up) / p - 0.5 - oy);
        (u0, u1, v0, v1) = (u0.min(u), u1.max(u), v0.min(v), v1.max(v));
    }
    let m = cam.image_px as f64;
    let clamp = |v: f64| v.clamp(0.0, m) as usize;
    let (x0, x1) = (clamp((u0 - 1.0).floor()), clamp((u1 + 2.0).floor()));
    let (y0, y1) = (clamp((v0 - 1.0).floor()), clamp((v1 + 2.0).floor()));
    (x1 > x0 && y1 > y0).then_some([x0, x1, y0, y1])
}

/// How many image tiles of `tile_px²` pixels of each view each box of grid points reaches
/// (the tiles of its [`pixel_rect`]): row-major `(box, view)`, `boxes` as `(lo, hi)`. A build
/// of a 4096³ volume asks this of 32768 bricks and 162 views once, to size its passes and
/// lay out its task graph.
pub fn tiles_reached(cams: &[ViewCamera], boxes: &[([usize; 3], [usize; 3])], tile_px: usize) -> Result<Vec<u32>> {
    if tile_px == 0 {
        return Err(Error::InvalidParameter("tile size must be positive".into()));
    }
    Ok(boxes
        .par_iter()
        .flat_map_iter(|&(lo, hi)| {
            cams.iter().map(move |cam| match pixel_rect(cam, lo, hi) {
                Some([x0, x1, y0, y1]) => ((x1.div_ceil(tile_px) - x0 / tile_px) * (y1.div_ceil(tile_px) - y0 / tile_px)) as u32,
                None => 0,
            })
        })
        .collect())
}

/// The stretch `[ta, tb]` of a ray inside the brick of grid points `lo..=hi` of a grid of
/// `dims` points, or `None`. Faces of the whole volume are left to the ray's own interval
/// `[t_in, t_out]`; the others are planes shared with the neighbouring brick, at the same t.
fn brick_stretch(pr: &PixelRay, lo: [usize; 3], hi: [usize; 3], dims: [usize; 3]) -> Option<(f64, f64)> {
    let (mut ta, mut tb) = (pr.t_in, pr.t_out);
    for a in 0..3 {
        let first = lo[a] == 0;
        let last = hi[a] + 1 >= dims[a];
        let d = pr.d[a];
        if d == 0.0 {
            let x = pr.o[a];
            if !((first || x >= lo[a] as f64) && (last || x < hi[a] as f64)) {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d;
        let at = |plane: usize| (plane as f64 - pr.o[a]) * inv;
        let (enter, leave) = if d > 0.0 { (first, last) } else { (last, first) };
        let (p_enter, p_leave) = if d > 0.0 { (lo[a], hi[a]) } else { (hi[a], lo[a]) };
        if !enter {
            ta = ta.max(at(p_enter));
        }
        if !leave {
            tb = tb.min(at(p_leave));
        }
    }
    (tb > ta).then_some((ta, tb))
}

/// Cast the parts of one view's rays inside the brick `vol`, whose first grid point is
/// `origin` in the whole volume (`cam` is the whole volume's camera). With `presimplify`, each
/// part is simplified in the brick (its ends and significant extrema kept exactly); else the
/// original knots are returned. Parallel over rows of tiles; the result does not depend on
/// the thread count.
pub fn cast_brick(vol: &Volume, origin: [usize; 3], cam: &ViewCamera, p: &CastParams, presimplify: bool) -> Result<PartialRays> {
    let dims = cam.vbox.dims;
    let bd = vol.dims();
    if vol.vbox.spacing != cam.vbox.spacing {
        return Err(Error::InvalidParameter("a brick's spacing differs from its volume's".into()));
    }
    if (0..3).any(|a| origin[a] + bd[a] > dims[a]) {
        return Err(Error::InvalidParameter(format!(
            "a brick of {bd:?} points at {origin:?} does not fit a volume of {dims:?}"
        )));
    }
    let lo = origin;
    let hi = [origin[0] + bd[0] - 1, origin[1] + bd[1] - 1, origin[2] + bd[2] - 1];
    let Some([x0, x1, y0, y1]) = pixel_rect(cam, lo, hi) else {
        return Ok(PartialRays::default());
    };
    let n = cam.image_px;
    let tp = p.tile_px;
    let h = match p.sampling {
        super::Sampling::Uniform { step_vox } => step_vox * cam.vbox.min_spacing(),
        super::Sampling::Faces => cam.vbox.min_spacing(),
    };
    // Jobs in tile-major order: for each tile the rect meets, each of its rows in the rect.
    let mut jobs = Vec::new();
    for ty in y0 / tp..y1.div_ceil(tp) {
        for tx in x0 / tp..x1.div_ceil(tp) {
            let (cx0, cx1) = ((tx * tp).max(x0), ((tx + 1) * tp).min(x1));
            for iy in (ty * tp).max(y0)..((ty + 1) * tp).min(y1) {
                jobs.push((iy, cx0, cx1));
            }
        }
    }
    let peak_tol = p.peak_tol();
    let rows: Vec<PartialRays> = jobs
        .into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new(), CastScratch::default(), Vec::new(), Vec::new()),
            |(raw, simp, scratch, pins, piece), (iy, cx0, cx1)| {
                let mut o = PartialRays::default();
                for ix in cx0..cx1 {
                    let Some(pr) = PixelRay::new(cam, ix, iy) else { continue };
                    let Some((ta, tb)) = brick_stretch(&pr, lo, hi, dims) else {
                        continue;
                    };
                    let st = Steps::part(pr.t_in, pr.t_out, h, ta, tb);
                    let v = cast_part(vol, origin, &pr, st, p.sampling, p.skip_empty, peak_tol, p.exact_mm, raw, scratch);
                    if raw.is_empty() {
                        continue;
                    }
                    o.raw_knots += raw.len() as u64;
                    let kept: &[Knot] = if presimplify {
                        simplify_part(p, raw, st.open_end, simp, pins, piece);
                        simp
                    } else {
                        raw
                    };
                    o.pixels.push((iy * n + ix) as u32);
                    o.counts.push(kept.len() as u32);
                    o.knots.extend_from_slice(kept);
                    o.mm.push(v);
                }
                o
            },
        )
        .collect();
    let mut out = PartialRays {
        raw_knots: rows.iter().map(|r| r.raw_knots).sum(),
        ..Default::default()
    };
    out.pixels.reserve(rows.iter().map(|r| r.pixels.len()).sum());
    out.knots.reserve(rows.iter().map(|r| r.knots.len()).sum());
    for r in rows {
        out.pixels.extend(r.pixels);
        out.counts.extend(r.counts);
        out.knots.extend(r.knots);
        out.mm.extend(r.mm);
    }
    Ok(out)
}

/// The build's simplification of one ray (or part): its significant extrema pinned where
/// enabled, as [`super::cast_view`] does.
fn simplify(p: &CastParams, raw: &[Knot], out: &mut Vec<Knot>, pins: &mut Vec<u32>, piece: &mut Vec<Knot>) {
    if let Some(swing) = p.pin_swing() {
        spline::turning_points(raw, swing, pins);
        p.simplifier.apply_pinned(raw, p.epsilon, pins, out, piece);
    } else {
        p.simplifier.apply(raw, p.epsilon, out);
    }
}

/// [`simplify`] for a brick's part of a ray: where the ray goes on in another brick (`open`),
/// its last knot is kept at its exact value too (the first always is), so that the next part
/// joins it and every original sample of both stays within ε of the joined spline.
fn simplify_part(p: &CastParams, raw: &[Knot], open: bool, out: &mut Vec<Knot>, pins: &mut Vec<u32>, piece: &mut Vec<Knot>) {
    match p.pin_swing() {
        Some(swing) => spline::turning_points(raw, swing, pins),
        None => pins.clear(),
    }
    if open && raw.len() >= 2 {
        pins.push(raw.len() as u32 - 1);
    }
    p.simplifier.apply_pinned(raw, p.epsilon, pins, out, piece);
}

/// Merge tile `tile` (row-major tile index) of an `image_px²` view from its bricks' parts
/// (see the module doc). `presimplified`: the parts were simplified in their bricks
/// ([`cast_brick`]'s `presimplify`), so they are joined as they are.
pub fn merge_tile(parts: &[PartRef<'_>], image_px: usize, tile: usize, p: &CastParams, presimplified: bool) -> Result<TilePri> {
    let tp = p.tile_px;
    let nt = image_px.div_ceil(tp);
    if tile >= nt * nt {
        return Err(Error::InvalidParameter(format!(
            "tile {tile} is outside a {image_px}² image of {tp}² tiles"
        )));
    }
    let (ty, tx) = (tile / nt, tile % nt);
    let (y0, x0) = (ty * tp, tx * tp);
    let (w, hgt) = (((tx + 1) * tp).min(image_px) - x0, ((ty + 1) * tp).min(image_px) - y0);
    // Every part's pixels, as (tile pixel, first t, part, index in the part, first knot, knots).
    let mut entries: Vec<(u32, f32, u32, u32, usize, u32)> = Vec::new();
    for (pi, part) in parts.iter().enumerate() {
        if part.counts.len() != part.pixels.len() || part.mm.len() != part.pixels.len() {
            return Err(Error::InvalidParameter(
                "a part's pixels, counts and ranges differ in length".into(),
            ));
        }
        let total: u64 = part.counts.iter().map(|&c| c as u64).sum();
        if total != part.knots.len() as u64 {
            return Err(Error::InvalidParameter("a part's counts do not add up to its knots".into()));
        }
        let mut off = 0usize;
        for (i, (&pix, &c)) in part.pixels.iter().zip(part.counts).enumerate() {
            let (iy, ix) = (pix as usize / image_px, pix as usize % image_px);
            if !(y0..y0 + hgt).contains(&iy) || !(x0..x0 + w).contains(&ix) {
                return Err(Error::InvalidParameter(format!("pixel {pix} is not in tile {tile}")));
            }
            if c > 0 {
                let local = ((iy - y0) * w + (ix - x0)) as u32;
                entries.push((local, part.knots[off].t, pi as u32, i as u32, off, c));
            }
            off += c as usize;
        }
    }
    entries.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
    // The entries of each tile pixel.
    let pixels = w * hgt;
    let mut start = vec![0usize; pixels + 1];
    for e in &entries {
        start[e.0 as usize + 1] += 1;
    }
    for i in 0..pixels {
        start[i + 1] += start[i];
    }
    struct Row {
        mm: Vec<[f32; 2]>,
        ls_counts: Vec<u32>,
        ls: Vec<Knot>,
        rls_counts: Vec<u32>,
        rls: Vec<Knot>,
        run_start: Vec<u8>,
        hit: u64,
    }
    let rows: Vec<Row> = (0..hgt)
        .into_par_iter()
        .map_init(
            || (Vec::new(), Vec::new(), Vec::new(), Vec::new()),
            |(ray, simp, pins, piece), r| {
                let mut o = Row {
                    mm: Vec::with_capacity(w),
                    ls_counts: Vec::with_capacity(w),
                    ls: Vec::new(),
                    rls_counts: Vec::with_capacity(w),
                    rls: Vec::new(),
                    run_start: Vec::new(),
                    hit: 0,
                };
                for px in r * w..(r + 1) * w {
                    ray.clear();
                    let mut mm = [f32::INFINITY, f32::NEG_INFINITY];
                    for &(_, _, pi, i, off, c) in &entries[start[px]..start[px + 1]] {
                        let part = &parts[pi as usize];
                        let m = part.mm[i as usize];
                        mm = [mm[0].min(m[0]), mm[1].max(m[1])];
                        for &k in &part.knots[off..off + c as usize] {
                            if ray.last().is_none_or(|l: &Knot| k.t > l.t) {
                                ray.push(k);
                            }
                        }
                    }
                    o.mm.push(mm);
                    o.hit += (!ray.is_empty()) as u64;
                    let kept: &[Knot] = if presimplified || ray.is_empty() {
                        ray
                    } else {
                        simplify(p, ray, simp, pins, piece);
                        simp
                    };
                    o.ls_counts.push(kept.len() as u32);
                    o.ls.extend_from_slice(kept);
                    if p.rls {
                        let before = o.rls.len();
                        rls::reduce(kept, &mut o.rls, &mut o.run_start);
                        o.rls_counts.push((o.rls.len() - before) as u32);
                    } else {
                        o.rls_counts.push(0);
                    }
                }
                o
            },
        )
        .collect();
    let mut out = TilePri {
        shape: [hgt, w],
        ..TilePri::default()
    };
    for r in rows {
        out.mm.extend(r.mm);
        out.ls_counts.extend(r.ls_counts);
        out.ls_knots.extend(r.ls);
        out.rls_counts.extend(r.rls_counts);
        out.rls_knots.extend(r.rls);
        out.rls_run_start.extend(r.run_start);
        out.rays_hit += r.hit;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::VolumeBox;
    use crate::pri::{cast_pixel, cast_view, RayCast, Sampling};
    use crate::spline::{max_vertical_error, Simplifier};

    /// A smooth field with empty (constant) margins and a sharp ridge, on an uneven grid.
    fn field(dims: [usize; 3]) -> Vec<f32> {
        let mut d = Vec::with_capacity(dims.iter().product());
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let (fx, fy, fz) = (x as f32, y as f32, z as f32);
                    let inside = x > 3 && y > 2 && z > 4 && x + 3 < dims[0] && y + 2 < dims[1];
                    let v = if inside {
                        0.5 + 0.3 * (fx * 0.37).sin() * (fy * 0.23 + fz * 0.31).cos() + if (x + y + z) % 11 == 0 { 0.15 } else { 0.0 }
                    } else {
                        0.0
                    };
                    d.push(v.clamp(0.0, 1.0));
                }
            }
        }
        d
    }

    /// The bricks of `brick` cells of a volume, each with its far faces (the ghost layer).
    fn bricks(data: &[f32], dims: [usize; 3], sp: [f64; 3], brick: usize) -> Vec<(Volume, [usize; 3])> {
        let cuts = |n: usize| -> Vec<(usize, usize)> {
            let cells = n.max(2) - 1;
            (0..cells.div_ceil(brick))
                .map(|i| (i * brick, ((i + 1) * brick).min(n - 1) + 1))
                .collect()
        };
        let mut out = Vec::new();
        for &(z0, z1) in &cuts(dims[2]) {
            for &(y0, y1) in &cuts(dims[1]) {
                for &(x0, x1) in &cuts(dims[0]) {
                    let mut d = Vec::new();
                    for z in z0..z1 {
                        for y in y0..y1 {
                            d.extend_from_slice(&data[x0 + dims[0] * (y + dims[1] * z)..x1 + dims[0] * (y + dims[1] * z)]);
                        }
                    }
                    out.push((Volume::new(d, [x1 - x0, y1 - y0, z1 - z0], sp).unwrap(), [x0, y0, z0]));
                }
            }
        }
        out
    }

    /// Every tile of a view merged from its bricks' parts, as whole-image arrays (`pre`: the
    /// parts simplified in the bricks; `join`: the merge joins them as they are).
    fn merged(bs: &[(Volume, [usize; 3])], cam: &ViewCamera, p: &CastParams, pre: bool, join: bool) -> (Vec<[f32; 2]>, Vec<Vec<Knot>>) {
        let n = cam.image_px;
        let tp = p.tile_px;
        let nt = n.div_ceil(tp);
        let casts: Vec<PartialRays> = bs.iter().map(|(v, o)| cast_brick(v, *o, cam, p, pre).unwrap()).collect();
        let mut mm = vec![[f32::INFINITY, f32::NEG_INFINITY]; n * n];
        let mut rays = vec![Vec::new(); n * n];
        for tile in 0..nt * nt {
            let (ty, tx) = (tile / nt, tile % nt);
            // Each cast's pixels of this tile (they are tile-major).
            let parts: Vec<PartRef> = casts
                .iter()
                .map(|c| {
                    let in_tile = |&pix: &u32| (pix as usize / n) / tp == ty && (pix as usize % n) / tp == tx;
                    let a = c.pixels.iter().position(in_tile).unwrap_or(c.pixels.len());
                    let b = a + c.pixels[a..].iter().take_while(|p| in_tile(p)).count();
                    let k0: usize = c.counts[..a].iter().map(|&v| v as usize).sum();
                    let k1 = k0 + c.counts[a..b].iter().map(|&v| v as usize).sum::<usize>();
                    PartRef {
                        pixels: &c.pixels[a..b],
                        counts: &c.counts[a..b],
                        knots: &c.knots[k0..k1],
                        mm: &c.mm[a..b],
                    }
                })
                .collect();
            let t = merge_tile(&parts, n, tile, p, join).unwrap();
            let w = ((tx + 1) * tp).min(n) - tx * tp;
            let mut off = 0usize;
            for (i, &c) in t.ls_counts.iter().enumerate() {
                let pix = (ty * tp + i / w) * n + tx * tp + i % w;
                mm[pix] = t.mm[i];
                rays[pix] = t.ls_knots[off..off + c as usize].to_vec();
                off += c as usize;
            }
        }
        (mm, rays)
    }

    const DIRS: [[f64; 3]; 5] = [
        [0.3, -0.5, 0.8],
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [-0.6, 0.2, -0.4],
        [0.5, 0.5, std::f64::consts::FRAC_1_SQRT_2],
    ];

    #[test]
    fn one_brick_is_the_cast_of_the_whole_volume() {
        let dims = [21, 17, 26];
        let sp = [1.0, 1.2, 0.8];
        let data = field(dims);
        let vol = Volume::new(data.clone(), dims, sp).unwrap();
        let bs = bricks(&data, dims, sp, 64);
        assert_eq!(bs.len(), 1);
        for sampling in [Sampling::Uniform { step_vox: 0.5 }, Sampling::Faces] {
            let mut p = CastParams::new(sampling, Simplifier::LokovicVeach, 0.01, 8).unwrap();
            p.exact_mm = sampling == Sampling::Faces;
            for d in DIRS {
                let cam = ViewCamera::new(vol.vbox, d, None, 28).unwrap();
                let whole = cast_view(&vol, &cam, &p).unwrap();
                let (mm, rays) = merged(&bs, &cam, &p, false, false);
                let offs = crate::pri::knot_offsets(&whole.ls.counts, 28, 8);
                for pix in 0..28 * 28 {
                    let c = whole.ls.counts[pix] as usize;
                    let want = &whole.ls.knots[offs[pix] as usize..offs[pix] as usize + c];
                    assert_eq!(rays[pix], want, "pixel {pix} of {d:?} ({})", sampling.name());
                    // The exact extrema of a faces cast are solved by another walk of the cells.
                    let (m, w) = (mm[pix], whole.mm.values[pix]);
                    assert!(m == w || (m[0] - w[0]).abs().max((m[1] - w[1]).abs()) < 1e-5, "{m:?} vs {w:?}");
                }
            }
        }
    }

    #[test]
    fn a_window_of_a_view_is_those_pixels_of_the_view_cast_at_its_full_size() {
        // Cast whole, and merged from bricks: the same knots and extrema as the whole view at
        // the window's full size holds there, cast the same way (a closer sample of a region,
        // server/ondemand.py).
        let dims = [21, 17, 26];
        let sp = [1.0, 1.2, 0.8];
        let data = field(dims);
        let vol = Volume::new(data.clone(), dims, sp).unwrap();
        let bs = bricks(&data, dims, sp, 8);
        let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.01, 8).unwrap();
        let (n, big, x0, y0) = (12, 40, 9, 23);
        for d in DIRS {
            let full = ViewCamera::new(vol.vbox, d, None, big).unwrap();
            let win = ViewCamera::new(vol.vbox, d, None, n).unwrap().windowed(big, x0, y0).unwrap();
            let (a, b) = (cast_view(&vol, &full, &p).unwrap(), cast_view(&vol, &win, &p).unwrap());
            let (fo, wo) = (
                crate::pri::knot_offsets(&a.ls.counts, big, 8),
                crate::pri::knot_offsets(&b.ls.counts, n, 8),
            );
            let ((mm, rays), (full_mm, full_rays)) = (merged(&bs, &win, &p, false, false), merged(&bs, &full, &p, false, false));
            for iy in 0..n {
                for ix in 0..n {
                    let (f, w) = ((iy + y0) * big + ix + x0, iy * n + ix);
                    let want = &a.ls.knots[fo[f] as usize..fo[f] as usize + a.ls.counts[f] as usize];
                    assert_eq!(
                        &b.ls.knots[wo[w] as usize..wo[w] as usize + b.ls.counts[w] as usize],
                        want,
                        "({ix}, {iy}) of {d:?}"
                    );
                    assert_eq!(b.mm.values[w], a.mm.values[f]);
                    assert_eq!(rays[w], full_rays[f], "bricks: ({ix}, {iy}) of {d:?}");
                    assert_eq!(mm[w], full_mm[f]);
                }
            }
        }
    }

    #[test]
    fn the_bricks_of_a_ray_hold_each_step_once_and_join_without_seams() {
        let dims = [21, 17, 26];
        let sp = [1.0, 1.2, 0.8];
        let data = field(dims);
        let vol = Volume::new(data.clone(), dims, sp).unwrap();
        for brick in [4, 7, 8] {
            let bs = bricks(&data, dims, sp, brick);
            let mut p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.0, 8).unwrap();
            (p.peaks, p.pin_extrema, p.skip_empty) = (false, false, false);
            for d in DIRS {
                let cam = ViewCamera::new(vol.vbox, d, None, 24).unwrap();
                // The original knots, joined without simplification.
                let (mm, rays) = merged(&bs, &cam, &p, false, true);
                for iy in 0..24 {
                    for ix in 0..24 {
                        let mut want = Vec::new();
                        cast_pixel(&vol, &cam, RayCast::samples(p.sampling).with_skip(false), ix, iy, &mut want);
                        let got = &rays[iy * 24 + ix];
                        assert_eq!(got.is_empty(), want.is_empty(), "pixel ({ix}, {iy}) of {d:?}, bricks of {brick}");
                        // Every step of the whole ray, once, with its value; the extra knots are
                        // where the ray crosses a brick face, on the field's segment there.
                        let mut j = 0;
                        for k in &want {
                            while j < got.len() && got[j].t < k.t {
                                j += 1;
                            }
                            assert!(
                                j < got.len() && got[j].t == k.t,
                                "step t={} lost ({ix}, {iy}) {d:?} brick {brick}: {:?} / {:?}",
                                k.t,
                                &got[j.saturating_sub(2)..(j + 2).min(got.len())],
                                &want
                            );
                            assert!((got[j].s - k.s).abs() < 1e-5, "step t={} value {} vs {}", k.t, got[j].s, k.s);
                        }
                        assert!(got.windows(2).all(|w| w[0].t < w[1].t));
                        assert!(got.len() - want.len() <= 3 * (dims[0] + dims[1] + dims[2]) / brick + 3);
                        if !want.is_empty() {
                            let lo = want.iter().map(|k| k.s).fold(f32::INFINITY, f32::min);
                            let hi = want.iter().map(|k| k.s).fold(f32::NEG_INFINITY, f32::max);
                            let m = mm[iy * 24 + ix];
                            assert!(m[0] <= lo + 1e-5 && m[1] >= hi - 1e-5, "mm {m:?} vs {lo} {hi}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn every_original_sample_stays_within_epsilon_of_the_merged_spline() {
        let dims = [21, 17, 26];
        let sp = [1.0, 1.2, 0.8];
        let data = field(dims);
        let vol = Volume::new(data.clone(), dims, sp).unwrap();
        let eps = 0.01f32;
        for pre in [false, true] {
            let bs = bricks(&data, dims, sp, 8);
            let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, eps as f64, 16).unwrap();
            for d in DIRS {
                let cam = ViewCamera::new(vol.vbox, d, None, 20).unwrap();
                let (_, rays) = merged(&bs, &cam, &p, pre, pre);
                for iy in 0..20 {
                    for ix in 0..20 {
                        let mut orig = Vec::new();
                        // The ray's samples on its step grid (the peaks are the bricks' own).
                        cast_pixel(&vol, &cam, RayCast::samples(p.sampling).with_skip(false), ix, iy, &mut orig);
                        let got = &rays[iy * 20 + ix];
                        if orig.is_empty() {
                            continue;
                        }
                        let e = max_vertical_error(&orig, got);
                        assert!(e <= eps + 2e-5, "pixel ({ix}, {iy}) of {d:?}: error {e} (presimplified {pre})");
                    }
                }
            }
        }
    }

    #[test]
    fn the_tiles_a_brick_reaches_hold_every_pixel_its_rays_cross() {
        let dims = [21, 17, 26];
        let sp = [1.0, 1.2, 0.8];
        let data = field(dims);
        let vol = Volume::new(data.clone(), dims, sp).unwrap();
        let (n, tp) = (24, 5);
        let bs = bricks(&data, dims, sp, 7);
        let cams: Vec<ViewCamera> = DIRS.iter().map(|&d| ViewCamera::new(vol.vbox, d, None, n).unwrap()).collect();
        let boxes: Vec<([usize; 3], [usize; 3])> = bs
            .iter()
            .map(|(v, o)| {
                let d = v.dims();
                (*o, [o[0] + d[0] - 1, o[1] + d[1] - 1, o[2] + d[2] - 1])
            })
            .collect();
        let counts = tiles_reached(&cams, &boxes, tp).unwrap();
        assert_eq!(counts.len(), boxes.len() * cams.len());
        let mut p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.0, tp).unwrap();
        p.skip_empty = false;
        let nt = n.div_ceil(tp);
        for (b, ((v, o), &(lo, hi))) in bs.iter().zip(&boxes).enumerate() {
            for (c, cam) in cams.iter().enumerate() {
                // The tiles of the projected box, pixel by pixel ...
                let mut rect_tiles = std::collections::BTreeSet::new();
                if let Some([x0, x1, y0, y1]) = pixel_rect(cam, lo, hi) {
                    for iy in y0..y1 {
                        for ix in x0..x1 {
                            rect_tiles.insert((iy / tp) * nt + ix / tp);
                        }
                    }
                }
                assert_eq!(counts[b * cams.len() + c] as usize, rect_tiles.len(), "brick {b}, view {c}");
                // ... hold every pixel whose ray crosses the brick.
                for &pix in &cast_brick(v, *o, cam, &p, false).unwrap().pixels {
                    let (iy, ix) = (pix as usize / n, pix as usize % n);
                    assert!(
                        rect_tiles.contains(&((iy / tp) * nt + ix / tp)),
                        "pixel ({ix}, {iy}) of brick {b}, view {c}"
                    );
                }
            }
        }
        assert!(tiles_reached(&cams, &boxes, 0).is_err());
    }

    #[test]
    fn a_brick_outside_its_volume_is_an_error() {
        let b = VolumeBox::new([8, 8, 8], [1.0; 3]).unwrap();
        let cam = ViewCamera::new(b, [0.0, 0.0, 1.0], None, 8).unwrap();
        let v = Volume::new(vec![0.5; 64], [4, 4, 4], [1.0; 3]).unwrap();
        let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.01, 8).unwrap();
        assert!(cast_brick(&v, [5, 0, 0], &cam, &p, false).is_err());
        let w = Volume::new(vec![0.5; 64], [4, 4, 4], [2.0, 1.0, 1.0]).unwrap();
        assert!(cast_brick(&w, [0, 0, 0], &cam, &p, false).is_err());
        assert!(merge_tile(&[], 8, 1, &p, false).is_err());
    }
}
