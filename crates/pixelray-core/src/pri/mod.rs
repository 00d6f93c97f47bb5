//! Pixel Ray Images: the one ray-cast loop ([`cast`]) and the representations it feeds.
//!
//! * [`MmPri`] (seed ch. 7): per-pixel `(min, max)` of the scalar along the ray (exact for
//!   the trilinear field, see [`exact_min_max`]; at least the knots' range).
//! * [`LsPri`] (seed ch. 8): per-pixel simplified linear spline.
//! * [`RlsPri`] (seed §8.2.4): the LS-PRI without ray parts whose scalars were already met
//!   front to back.
//!
//! Pixels are row-major (`iy * N + ix`, row 0 at the top). Knot lists are stored tile-major:
//! tiles of `tile_px²` in row-major tile order, pixels row-major inside a tile, so the knots
//! of one tile are contiguous (a client can fetch part of a view).

mod antipode;
pub mod brick;
pub mod cast;
pub mod layers;
mod ls;
pub(crate) mod mm;
mod rls;

pub use antipode::{antipode_ls, antipode_mm};
pub use brick::{cast_brick, merge_tile, pixel_rect, tiles_reached, PartRef, PartialRays, TilePri};
pub use cast::{cast_pixel, exact_min_max, RayCast, Sampling};
pub use ls::LsPri;
pub use mm::MmPri;
pub use rls::{reduce as rls_reduce, RlsPri};

use crate::geom::ViewCamera;
use crate::spline::{self, Knot, Simplifier};
use crate::volume::Volume;
use crate::{Error, Result};
use rayon::prelude::*;

/// Parameters of one view-sample build.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CastParams {
    pub sampling: Sampling,
    pub simplifier: Simplifier,
    /// Vertical-distance threshold in normalised scalar units.
    pub epsilon: f32,
    pub tile_px: usize,
    /// Skip the interior of constant blocks of the min–max grid (exact).
    pub skip_empty: bool,
    /// MM-PRI from the exact extrema of the trilinear field along the ray, not the knots'
    /// min and max (the default, with the knots at the true peaks among them): MIP's largest
    /// error falls from tens of grey levels to a few, for a fifth to a third more cast time
    /// (`bench/RESULTS.md`).
    pub exact_mm: bool,
    /// Also build the RLS-PRI (it can always be derived from the LS-PRI later).
    pub rls: bool,
    /// Add a knot at the true peak of the trilinear field next to each local maximum of the
    /// sampled knots that rises more than ε/2 above it (see [`cast::cast_pixel`]).
    pub peaks: bool,
    /// The simplifier keeps the ray's significant extrema (turning points of swing ≥ 2ε) at
    /// their exact values: the MIP-like modes decide on peak and dip values (lmip's threshold
    /// and prominence), which a free ε-fit would move by up to ε.
    pub pin_extrema: bool,
}

impl CastParams {
    pub fn new(sampling: Sampling, simplifier: Simplifier, epsilon: f64, tile_px: usize) -> Result<Self> {
        let epsilon = crate::spline::check_epsilon(epsilon)?;
        sampling.check()?;
        if tile_px == 0 || tile_px > 4096 {
            return Err(Error::InvalidParameter(format!("tile size {tile_px} px must be 1..4096")));
        }
        Ok(CastParams {
            sampling,
            simplifier,
            epsilon,
            tile_px,
            skip_empty: true,
            exact_mm: false,
            rls: true,
            peaks: true,
            pin_extrema: true,
        })
    }
}

impl CastParams {
    /// The rise above a sampled maximum that earns the true peak a knot, when enabled: ε/2,
    /// so that a kept (pinned) peak is within half of ε of the true one (ε/4 cuts lmip's p99
    /// error a little further but costs a fifth more cast time). Few knots are added.
    pub fn peak_tol(&self) -> Option<f32> {
        self.peaks.then_some(0.5 * self.epsilon)
    }
    /// How each pixel's ray is cast.
    pub fn ray_cast(&self) -> RayCast {
        RayCast::samples(self.sampling)
            .with_skip(self.skip_empty)
            .with_peaks(self.peak_tol())
    }
    /// The smallest swing of a pinned extremum, when enabled: 2ε (a wiggle of less may lie
    /// inside one ε band and is no feature of the spline).
    pub fn pin_swing(&self) -> Option<f32> {
        (self.pin_extrema && self.epsilon > 0.0).then_some(2.0 * self.epsilon)
    }
}

/// Everything one cast of a view sample produces.
#[derive(Debug, Clone)]
pub struct ViewPri {
    pub image_px: usize,
    pub tile_px: usize,
    pub mm: MmPri,
    pub ls: LsPri,
    pub rls: RlsPri,
    /// Knots the cast loop produced before simplification (after exact empty-space skipping).
    pub raw_knots: u64,
    /// Rays that hit the volume.
    pub rays_hit: u64,
}

/// Pixel indices (row-major) in tile-major knot order.
pub fn tile_order(image_px: usize, tile_px: usize) -> Vec<u32> {
    let n = image_px;
    let nt = n.div_ceil(tile_px);
    let mut order = Vec::with_capacity(n * n);
    for ty in 0..nt {
        for tx in 0..nt {
            for iy in ty * tile_px..((ty + 1) * tile_px).min(n) {
                for ix in tx * tile_px..((tx + 1) * tile_px).min(n) {
                    order.push((iy * n + ix) as u32);
                }
            }
        }
    }
    order
}

/// Start of each pixel's knot list (row-major pixels) for counts stored row-major and knots
/// stored tile-major.
pub fn knot_offsets(counts: &[u32], image_px: usize, tile_px: usize) -> Vec<u64> {
    let mut off = vec![0u64; counts.len()];
    let mut acc = 0u64;
    for p in tile_order(image_px, tile_px) {
        off[p as usize] = acc;
        acc += counts[p as usize] as u64;
    }
    off
}

#[derive(Default, Clone)]
struct TileOut {
    mm: Vec<(u32, [f32; 2])>,
    ls_counts: Vec<(u32, u32)>,
    ls_knots: Vec<Knot>,
    rls_counts: Vec<(u32, u32)>,
    rls_knots: Vec<Knot>,
    rls_run_start: Vec<u8>,
    raw: u64,
    hit: u64,
}

impl TileOut {
    fn clear(&mut self) {
        self.mm.clear();
        self.ls_counts.clear();
        self.ls_knots.clear();
        self.rls_counts.clear();
        self.rls_knots.clear();
        self.rls_run_start.clear();
        self.raw = 0;
        self.hit = 0;
    }
}

/// The parts one after another, copied in parallel (the copy and the first touch of the
/// new pages are a good part of a cast otherwise).
fn concat_par<T: Copy + Send + Sync>(parts: Vec<&[T]>) -> Vec<T> {
    use std::mem::MaybeUninit;
    let total: usize = parts.iter().map(|p| p.len()).sum();
    let mut out: Vec<T> = Vec::with_capacity(total);
    let mut rest: &mut [MaybeUninit<T>] = &mut out.spare_capacity_mut()[..total];
    let mut dst = Vec::with_capacity(parts.len());
    for p in &parts {
        let (head, tail) = rest.split_at_mut(p.len());
        dst.push(head);
        rest = tail;
    }
    dst.into_par_iter().zip(parts.into_par_iter()).for_each(|(d, s)| {
        for (o, &v) in d.iter_mut().zip(s) {
            o.write(v);
        }
    });
    // SAFETY: the chunks cover the first `total` elements exactly and each was written above.
    unsafe { out.set_len(total) };
    out
}

/// Cast every ray of a view sample and build its MM-PRI, LS-PRI and RLS-PRI.
/// Parallel over image tiles; the result does not depend on the thread count.
pub fn cast_view(vol: &Volume, cam: &ViewCamera, p: &CastParams) -> Result<ViewPri> {
    if cam.vbox != vol.vbox {
        return Err(Error::InvalidCamera("camera was made for a different volume box".into()));
    }
    let n = cam.image_px;
    let tp = p.tile_px;
    let nt = n.div_ceil(tp);
    // Each thread reuses its buffers from tile to tile and hands over the tile's lists,
    // reordered into vectors of their exact size, so the knot lists do not grow (and fault
    // in fresh pages) tile after tile. Rays are cast
    // in 8×8 groups (neighbouring rays meet the same voxels while they are in cache), and
    // their knots then put in the tile's row-major order.
    const GROUP: usize = 8;
    let tiles: Vec<TileOut> = (0..nt * nt)
        .into_par_iter()
        .map_init(
            || {
                (
                    Vec::new(),
                    Vec::new(),
                    cast::CastScratch::default(),
                    TileOut::default(),
                    Vec::new(),
                    Vec::new(),
                    Vec::new(),
                )
            },
            |(raw, simp, scratch, cast_order, spans, pins, piece), tile| {
                let (ty, tx) = (tile / nt, tile % nt);
                let (y0, y1, x0, x1) = (ty * tp, ((ty + 1) * tp).min(n), tx * tp, ((tx + 1) * tp).min(n));
                let w = x1 - x0;
                let rc = p.ray_cast();
                cast_order.clear();
                spans.clear();
                spans.resize((y1 - y0) * w, [0u32; 4]);
                for gy in (y0..y1).step_by(GROUP) {
                    for gx in (x0..x1).step_by(GROUP) {
                        for iy in gy..(gy + GROUP).min(y1) {
                            for ix in gx..(gx + GROUP).min(x1) {
                                let v = cast::cast_pixel_mm(vol, cam, rc, p.exact_mm, ix, iy, raw, scratch);
                                let o = &mut *cast_order;
                                o.raw += raw.len() as u64;
                                o.hit += (!raw.is_empty()) as u64;
                                o.mm.push(((iy * n + ix) as u32, v));
                                if let Some(swing) = p.pin_swing() {
                                    spline::turning_points(raw, swing, pins);
                                    p.simplifier.apply_pinned(raw, p.epsilon, pins, simp, piece);
                                } else {
                                    p.simplifier.apply(raw, p.epsilon, simp);
                                }
                                let span = &mut spans[(iy - y0) * w + (ix - x0)];
                                span[0] = o.ls_knots.len() as u32;
                                span[1] = simp.len() as u32;
                                o.ls_knots.extend_from_slice(simp);
                                if p.rls {
                                    span[2] = o.rls_knots.len() as u32;
                                    rls::reduce(simp, &mut o.rls_knots, &mut o.rls_run_start);
                                    span[3] = o.rls_knots.len() as u32 - span[2];
                                }
                            }
                        }
                    }
                }
                // The tile's lists in row-major order, each made at its exact size.
                let pixels = (y1 - y0) * w;
                let mut out = TileOut {
                    mm: cast_order.mm.clone(),
                    ls_counts: Vec::with_capacity(pixels),
                    ls_knots: Vec::with_capacity(cast_order.ls_knots.len()),
                    rls_counts: Vec::with_capacity(if p.rls { pixels } else { 0 }),
                    rls_knots: Vec::with_capacity(cast_order.rls_knots.len()),
                    rls_run_start: Vec::with_capacity(cast_order.rls_run_start.len()),
                    raw: cast_order.raw,
                    hit: cast_order.hit,
                };
                for iy in y0..y1 {
                    for ix in x0..x1 {
                        let pix = (iy * n + ix) as u32;
                        let [a, la, r, lr] = spans[(iy - y0) * w + (ix - x0)].map(|v| v as usize);
                        out.ls_counts.push((pix, la as u32));
                        out.ls_knots.extend_from_slice(&cast_order.ls_knots[a..a + la]);
                        if p.rls {
                            out.rls_counts.push((pix, lr as u32));
                            out.rls_knots.extend_from_slice(&cast_order.rls_knots[r..r + lr]);
                            out.rls_run_start.extend_from_slice(&cast_order.rls_run_start[r..r + lr]);
                        }
                    }
                }
                out
            },
        )
        .collect();
    let mut mmv = vec![[f32::INFINITY, f32::NEG_INFINITY]; n * n];
    let mut ls_counts = vec![0u32; n * n];
    let mut rls_counts = vec![0u32; n * n];
    let ls_knots = concat_par(tiles.iter().map(|t| &t.ls_knots[..]).collect());
    let rls_knots = concat_par(tiles.iter().map(|t| &t.rls_knots[..]).collect());
    let rls_run_start = concat_par(tiles.iter().map(|t| &t.rls_run_start[..]).collect());
    let (mut raw_knots, mut rays_hit) = (0u64, 0u64);
    for t in &tiles {
        for &(pix, v) in &t.mm {
            mmv[pix as usize] = v;
        }
        for &(pix, c) in &t.ls_counts {
            ls_counts[pix as usize] = c;
        }
        for &(pix, c) in &t.rls_counts {
            rls_counts[pix as usize] = c;
        }
        raw_knots += t.raw;
        rays_hit += t.hit;
    }
    Ok(ViewPri {
        image_px: n,
        tile_px: tp,
        mm: MmPri { image_px: n, values: mmv },
        ls: LsPri {
            image_px: n,
            tile_px: tp,
            counts: ls_counts,
            knots: ls_knots,
        },
        rls: RlsPri {
            image_px: n,
            tile_px: tp,
            counts: rls_counts,
            knots: rls_knots,
            run_start: rls_run_start,
        },
        raw_knots,
        rays_hit,
    })
}
