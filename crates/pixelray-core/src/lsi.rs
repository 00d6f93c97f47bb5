//! Views between the samples (seed ch. 5 and §7.3.2): Layered Slab Images (LSI) and layered
//! MM-PRI slabs, both warped from a view sample to any nearby camera.
//!
//! A view sample's frustum is split into `k` image-aligned depth slabs of equal thickness over
//! the depth range the volume box covers in that view ([`slab_edges`]).
//! * [`Lsi`]: for each slab, the premultiplied emission–absorption RGBA of the ray part inside
//!   the slab, integrated from the LS-PRI by clipping its segments at the slab bounds, with the
//!   projection's own segment integrator ([`Renderer`] in `emission_absorption` mode).
//! * [`MmSlabs`]: for each slab, the `(min, max)` of the LS-PRI spline inside the slab.
//!
//! Warping ([`warp_lsi`], [`warp_mm_slabs`]): each slab is a quad in the sample's image plane
//! orientation, placed at the slab's mid depth and drawn in the target camera. Under orthographic
//! projection a target pixel sees the quad at the intersection of its ray with the quad's plane,
//! so the CPU reference computes exactly what the rasteriser does: that intersection, the
//! bilinear texel lookup there (texels outside the image are transparent), then premultiplied
//! "over" from back to front for the LSI, and MAX (MIN for minip) for the MM slabs, where each
//! texel is classified before it is filtered.

use crate::geom::{dot, sub, Vec3, ViewCamera};
use crate::pri::{knot_offsets, LsPri, MmPri};
use crate::render::{AccumulatorUser, FastPaths, Mode, Renderer, Rgba};
use crate::spline::Knot;
use crate::{Error, Result};
use rayon::prelude::*;

/// Most slabs per view.
pub const MAX_SLABS: usize = 64;

/// Smallest cosine between the sample's and the target's directions that a warp accepts (the
/// quads become edge-on towards 90°).
pub const MIN_WARP_COS: f64 = 0.2;

/// Which samples a view between them is made from: the `k` sample directions `dirs` (unit
/// vectors) closest in angle to the unit direction `d`, nearest first (equal angles by index),
/// with their angles in degrees. The client and `pixelray.render_view` take these.
pub fn nearest_samples(dirs: &[Vec3], d: Vec3, k: usize) -> Vec<(usize, f64)> {
    let mut a: Vec<(usize, f64)> = dirs
        .iter()
        .enumerate()
        .map(|(i, &v)| (i, dot(v, d).clamp(-1.0, 1.0).acos().to_degrees()))
        .collect();
    a.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
    a.truncate(k);
    a
}

/// The weights the warps of samples at `angles_deg` from the view are blended with: inverse
/// angle, normalised; samples the view sits on (under 1e-6°) share all the weight.
pub fn blend_weights(angles_deg: &[f64]) -> Vec<f64> {
    let on = angles_deg.iter().filter(|&&a| a < 1e-6).count();
    if on > 0 {
        return angles_deg.iter().map(|&a| if a < 1e-6 { 1.0 / on as f64 } else { 0.0 }).collect();
    }
    let w: Vec<f64> = angles_deg.iter().map(|&a| 1.0 / a).collect();
    let sum: f64 = w.iter().sum();
    w.iter().map(|&x| x / sum).collect()
}

/// The `k + 1` slab boundaries in `t`: the depth range of the volume box's corners in this view,
/// split into `k` equal slabs.
pub fn slab_edges(cam: &ViewCamera, k: usize) -> Result<Vec<f32>> {
    if !(1..=MAX_SLABS).contains(&k) {
        return Err(Error::InvalidParameter(format!("slab count {k} must be 1..{MAX_SLABS}")));
    }
    let e = cam.vbox.extent();
    let c = cam.vbox.center();
    let r = cam.vbox.radius();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..8 {
        let corner = [
            if i & 1 != 0 { e[0] } else { 0.0 },
            if i & 2 != 0 { e[1] } else { 0.0 },
            if i & 4 != 0 { e[2] } else { 0.0 },
        ];
        let t = dot(sub(corner, c), cam.direction) + r;
        lo = lo.min(t);
        hi = hi.max(t);
    }
    Ok((0..=k).map(|j| (lo + (hi - lo) * j as f64 / k as f64) as f32).collect())
}

/// Which slab `t` falls in (the last slab is closed at its far end).
#[inline]
fn slab_of(edges: &[f32], t: f32) -> usize {
    let k = edges.len() - 1;
    edges[1..k].partition_point(|&e| e <= t)
}

/// Walk one pixel's spline slab by slab: `piece(slab, a, b)` gets each segment part inside a slab
/// (ends interpolated at the slab bounds), front to back.
fn for_each_piece(knots: &[Knot], edges: &[f32], mut piece: impl FnMut(usize, Knot, Knot)) {
    let lerp = |a: Knot, b: Knot, t: f32| {
        let w = if b.t > a.t { (t - a.t) / (b.t - a.t) } else { 0.0 };
        Knot {
            t,
            s: a.s + (b.s - a.s) * w,
        }
    };
    for w in knots.windows(2) {
        let (a, b) = (w[0], w[1]);
        // Zero-length (or unordered) segments carry nothing.
        if b.t.partial_cmp(&a.t) != Some(std::cmp::Ordering::Greater) {
            continue;
        }
        let (ja, jb) = (slab_of(edges, a.t), slab_of(edges, b.t));
        let mut start = a;
        for j in ja..jb {
            let end = lerp(a, b, edges[j + 1]);
            piece(j, start, end);
            start = end;
        }
        piece(jb, start, b);
    }
}

/// The layered slab images of one view sample for one TF.
#[derive(Debug, Clone, PartialEq)]
pub struct Lsi {
    pub image_px: usize,
    /// `k + 1` slab boundaries in `t`.
    pub edges: Vec<f32>,
    /// Slab-major, then row-major premultiplied RGBA: `images[j * N² + p]`.
    pub images: Vec<Rgba>,
}

impl Lsi {
    pub fn slabs(&self) -> usize {
        self.edges.len() - 1
    }
    /// Slab `j`'s image.
    pub fn slab(&self, j: usize) -> &[Rgba] {
        let n2 = self.image_px * self.image_px;
        &self.images[j * n2..(j + 1) * n2]
    }
}

struct LsiPass<'a> {
    ls: &'a LsPri,
    off: &'a [u64],
    edges: &'a [f32],
}

impl AccumulatorUser for LsiPass<'_> {
    type Out = Vec<Vec<Rgba>>;
    fn run<A: FastPaths, F: Fn() -> A + Sync>(self, _rls_ok: bool, make: F) -> Vec<Vec<Rgba>> {
        let k = self.edges.len() - 1;
        let (ls, off, edges) = (self.ls, self.off, self.edges);
        (0..ls.counts.len())
            .into_par_iter()
            .map(|p| {
                let c = ls.counts[p] as usize;
                let mut out = vec![[0.0f32; 4]; k];
                if c < 2 {
                    return out;
                }
                let o = off[p] as usize;
                let knots = &ls.knots[o..o + c];
                let mut acc: Vec<Option<A>> = (0..k).map(|_| None).collect();
                let mut open = vec![true; k];
                for_each_piece(knots, edges, |j, a, b| {
                    if open[j] {
                        let st = acc[j].get_or_insert_with(&make);
                        open[j] = st.segment(a, b);
                    }
                });
                for (j, a) in acc.iter_mut().enumerate() {
                    if let Some(a) = a {
                        out[j] = a.finish();
                    }
                }
                out
            })
            .collect()
    }
}

/// Slabs are warped to other views in the whole view's pixels: a sample of a region (a
/// windowed camera, [`crate::geom::Window`]) is drawn only where it was cast.
fn whole(cam: &ViewCamera) -> Result<()> {
    if cam.is_whole() {
        Ok(())
    } else {
        Err(Error::InvalidCamera(
            "a sample of a region of a view is not warped to other views".into(),
        ))
    }
}

/// The LSI of a view sample: `renderer` must be in `emission_absorption` mode; its integrator
/// (pre-integrated by default) integrates each slab's segment parts.
pub fn compute_lsi(renderer: &Renderer, ls: &LsPri, cam: &ViewCamera, k: usize) -> Result<Lsi> {
    let n = ls.image_px;
    if n != cam.image_px {
        return Err(Error::InvalidPri("LS-PRI and camera image sizes differ".into()));
    }
    whole(cam)?;
    let edges = slab_edges(cam, k)?;
    let off = knot_offsets(&ls.counts, n, ls.tile_px);
    let per_pixel = renderer.with_ea_accumulator(
        ls,
        cam.depth(),
        LsiPass {
            ls,
            off: &off,
            edges: &edges,
        },
    )?;
    let n2 = n * n;
    let mut images = vec![[0.0f32; 4]; k * n2];
    for (p, slabs) in per_pixel.into_iter().enumerate() {
        for (j, v) in slabs.into_iter().enumerate() {
            images[j * n2 + p] = v;
        }
    }
    Ok(Lsi {
        image_px: n,
        edges,
        images,
    })
}

/// Per-slab `(min, max)` of a view sample's LS-PRI spline (seed §7.3.2); empty pairs are
/// `(+inf, −inf)`.
#[derive(Debug, Clone, PartialEq)]
pub struct MmSlabs {
    pub image_px: usize,
    pub edges: Vec<f32>,
    /// Slab-major, then row-major.
    pub values: Vec<[f32; 2]>,
}

impl MmSlabs {
    pub fn slabs(&self) -> usize {
        self.edges.len() - 1
    }
}

/// With the view's exact MM-PRI `mm`, each pixel's slab ranges are clamped into its exact range
/// and the slabs holding the spline's extremes are widened to the exact extremes (the spline is
/// only within `ε` of the ray): one slab then gives exactly the MM-PRI.
pub fn compute_mm_slabs(ls: &LsPri, mm: Option<&MmPri>, cam: &ViewCamera, k: usize) -> Result<MmSlabs> {
    let n = ls.image_px;
    if n != cam.image_px || mm.is_some_and(|m| m.image_px != n || m.values.len() != n * n) {
        return Err(Error::InvalidPri("LS-PRI, MM-PRI and camera image sizes differ".into()));
    }
    whole(cam)?;
    let edges = slab_edges(cam, k)?;
    let off = knot_offsets(&ls.counts, n, ls.tile_px);
    let empty = [f32::INFINITY, f32::NEG_INFINITY];
    let per_pixel: Vec<Vec<[f32; 2]>> = (0..n * n)
        .into_par_iter()
        .map(|p| {
            let mut out = vec![empty; k];
            let c = ls.counts[p] as usize;
            let o = off[p] as usize;
            let knots = &ls.knots[o..o + c];
            if c == 1 {
                let j = slab_of(&edges, knots[0].t);
                out[j] = [knots[0].s, knots[0].s];
            }
            for_each_piece(knots, &edges, |j, a, b| {
                let m = &mut out[j];
                m[0] = m[0].min(a.s.min(b.s));
                m[1] = m[1].max(a.s.max(b.s));
            });
            if let Some(exact) = mm.map(|m| m.values[p]).filter(|v| !MmPri::is_empty_pixel(*v)) {
                widen_to(&mut out, exact);
            }
            out
        })
        .collect();
    let n2 = n * n;
    let mut values = vec![empty; k * n2];
    for (p, slabs) in per_pixel.into_iter().enumerate() {
        for (j, v) in slabs.into_iter().enumerate() {
            values[j * n2 + p] = v;
        }
    }
    Ok(MmSlabs {
        image_px: n,
        edges,
        values,
    })
}

/// Clamp slab ranges into `exact` and stretch the slabs of the lowest minimum and the highest
/// maximum to it.
fn widen_to(slabs: &mut [[f32; 2]], exact: [f32; 2]) {
    let (mut jlo, mut jhi) = (None, None);
    for (j, m) in slabs.iter_mut().enumerate() {
        if MmPri::is_empty_pixel(*m) {
            continue;
        }
        m[0] = m[0].clamp(exact[0], exact[1]);
        m[1] = m[1].clamp(exact[0], exact[1]);
        if jlo.is_none_or(|i: (usize, f32)| m[0] < i.1) {
            jlo = Some((j, m[0]));
        }
        if jhi.is_none_or(|i: (usize, f32)| m[1] > i.1) {
            jhi = Some((j, m[1]));
        }
    }
    if let (Some((a, _)), Some((b, _))) = (jlo, jhi) {
        slabs[a][0] = exact[0];
        slabs[b][1] = exact[1];
    }
}

/// Where a target pixel's ray meets slab quads of a source sample: for slab depth `t_s`, the
/// source image position `(x, y)` in pixels (pixel centres at `i + ½`), affine in `t_s`.
struct QuadHit {
    /// Source image position of the hit for `t_s = 0`, and its change per unit `t_s`.
    x0: f64,
    y0: f64,
    dx: f64,
    dy: f64,
}

fn quad_hit(src: &ViewCamera, dst: &ViewCamera, ix: usize, iy: usize) -> QuadHit {
    let o = dst.ray_origin(ix, iy);
    let d = dst.direction;
    let ds = src.direction;
    let c = src.vbox.center();
    let r = src.vbox.radius();
    let p = src.pixel_size();
    let n = src.image_px as f64;
    let cos = dot(d, ds);
    // Plane: dot(x − (c − r·ds), ds) = t_s; ray x = o + t·d.
    let base = dot(sub(sub(c, [ds[0] * r, ds[1] * r, ds[2] * r]), o), ds);
    let (t0, dt) = (base / cos, 1.0 / cos);
    let at = |t: f64| -> Vec3 { [o[0] + t * d[0] - c[0], o[1] + t * d[1] - c[1], o[2] + t * d[2] - c[2]] };
    let h0 = at(t0);
    let h1 = at(t0 + dt);
    let x = |h: Vec3| dot(h, src.right) / p + n * 0.5;
    let y = |h: Vec3| n * 0.5 - dot(h, src.up) / p;
    QuadHit {
        x0: x(h0),
        y0: y(h0),
        dx: x(h1) - x(h0),
        dy: y(h1) - y(h0),
    }
}

/// Bilinear weights below this are rounding noise (a lookup exactly at a texel centre).
const MIN_TEXEL_WEIGHT: f32 = 1e-6;

/// Bilinear footprint of a texel lookup at image position `(x, y)`: up to four
/// `(pixel index, weight)` pairs inside the image.
#[inline]
fn footprint(n: usize, x: f64, y: f64) -> [(usize, f32); 4] {
    let (fx, fy) = (x - 0.5, y - 0.5);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (wx, wy) = ((fx - x0) as f32, (fy - y0) as f32);
    let mut out = [(usize::MAX, 0.0f32); 4];
    let cells = [
        (0, 0, (1.0 - wx) * (1.0 - wy)),
        (1, 0, wx * (1.0 - wy)),
        (0, 1, (1.0 - wx) * wy),
        (1, 1, wx * wy),
    ];
    for (i, (ox, oy, w)) in cells.into_iter().enumerate() {
        let (xi, yi) = (x0 as i64 + ox, y0 as i64 + oy);
        if xi >= 0 && yi >= 0 && (xi as usize) < n && (yi as usize) < n && w > MIN_TEXEL_WEIGHT {
            out[i] = ((yi as usize) * n + xi as usize, w);
        }
    }
    out
}

fn check_pair(src: &ViewCamera, dst: &ViewCamera, n: usize) -> Result<()> {
    if src.vbox != dst.vbox {
        return Err(Error::InvalidCamera("source and target cameras are for different volumes".into()));
    }
    if src.image_px != n {
        return Err(Error::InvalidPri("slab images and their camera have different sizes".into()));
    }
    let cos = dot(src.direction, dst.direction);
    if cos < MIN_WARP_COS {
        return Err(Error::InvalidCamera(format!(
            "the target view is {:.1}° from the sample; slabs warp to at most {:.1}°",
            cos.clamp(-1.0, 1.0).acos().to_degrees(),
            MIN_WARP_COS.acos().to_degrees()
        )));
    }
    Ok(())
}

/// One sample's slab images as a warp source, with its blending weight.
pub struct WarpSource<'a> {
    pub lsi: &'a Lsi,
    pub camera: &'a ViewCamera,
    pub weight: f64,
}

/// Warp one or more samples' LSIs to `dst` and blend them by weight: premultiplied RGBA,
/// row-major, `dst.image_px²`.
pub fn warp_lsi(sources: &[WarpSource], dst: &ViewCamera) -> Result<Vec<Rgba>> {
    let wsum = check_sources(sources.iter().map(|s| (s.camera, s.lsi.image_px, s.weight)), dst)?;
    Ok(weighted_sum(
        dst.image_px,
        sources.iter().map(|s| (s.weight / wsum, warp_one_lsi(s.lsi, s.camera, dst))),
    ))
}

/// `Σ wᵢ · imageᵢ` of the warped sources.
fn weighted_sum(n: usize, images: impl Iterator<Item = (f64, Vec<Rgba>)>) -> Vec<Rgba> {
    let mut out = vec![[0.0f32; 4]; n * n];
    for (w, img) in images {
        let w = w as f32;
        for (o, v) in out.iter_mut().zip(img) {
            for c in 0..4 {
                o[c] += w * v[c];
            }
        }
    }
    out
}

fn check_sources<'a>(sources: impl Iterator<Item = (&'a ViewCamera, usize, f64)>, dst: &ViewCamera) -> Result<f64> {
    let mut wsum = 0.0;
    let mut any = false;
    for (cam, n, w) in sources {
        check_pair(cam, dst, n)?;
        if !(w.is_finite() && w >= 0.0) {
            return Err(Error::InvalidParameter(format!("blend weight {w} must be ≥ 0")));
        }
        wsum += w;
        any = true;
    }
    if !any || wsum <= 0.0 {
        return Err(Error::InvalidParameter(
            "a warp needs at least one source with a positive weight".into(),
        ));
    }
    Ok(wsum)
}

fn warp_one_lsi(lsi: &Lsi, src: &ViewCamera, dst: &ViewCamera) -> Vec<Rgba> {
    let n = dst.image_px;
    let k = lsi.slabs();
    let ns = lsi.image_px;
    let mids: Vec<f64> = (0..k).map(|j| 0.5 * (lsi.edges[j] as f64 + lsi.edges[j + 1] as f64)).collect();
    (0..n * n)
        .into_par_iter()
        .map(|p| {
            let (ix, iy) = (p % n, p / n);
            // A ray that misses the volume sees nothing (else the bilinear lookups of the
            // slab images paint a pixel or two past its outline).
            if dst.ray_interval(ix, iy).is_none() {
                return [0.0; 4];
            }
            let q = quad_hit(src, dst, ix, iy);
            // Slab quads are parallel and `cos > 0`: the slab order is the target's depth order.
            let mut acc = [0.0f32; 4];
            for (j, &tm) in mids.iter().enumerate() {
                let img = lsi.slab(j);
                let mut v = [0.0f32; 4];
                for (i, w) in footprint(ns, q.x0 + q.dx * tm, q.y0 + q.dy * tm) {
                    if w > 0.0 {
                        let t = img[i];
                        for c in 0..4 {
                            v[c] += w * t[c];
                        }
                    }
                }
                let tr = 1.0 - acc[3];
                for c in 0..4 {
                    acc[c] += tr * v[c];
                }
                if acc[3] >= 1.0 - 1e-5 {
                    break;
                }
            }
            acc
        })
        .collect()
}

/// One sample's MM slabs as a warp source.
pub struct MmWarpSource<'a> {
    pub slabs: &'a MmSlabs,
    pub camera: &'a ViewCamera,
    pub weight: f64,
}

/// How a view between the samples is made from them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WarpMethod {
    /// Warped layered slab images (`emission_absorption`).
    Lsi,
    /// Warped MM slabs (`mip`, `mop`, `minip`).
    MmSlabs,
}

impl WarpMethod {
    pub const ALL: [WarpMethod; 2] = [WarpMethod::Lsi, WarpMethod::MmSlabs];
    pub fn name(self) -> &'static str {
        match self {
            WarpMethod::Lsi => "lsi",
            WarpMethod::MmSlabs => "mm_slabs",
        }
    }
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| Error::InvalidParameter(format!("unknown warp method '{s}' (expected lsi or mm_slabs)")))
    }
}

/// A view sample as a warp takes it: its PRIs, its camera and its blend weight.
pub struct WarpInput<'a> {
    pub ls: &'a LsPri,
    pub mm: &'a MmPri,
    pub camera: &'a ViewCamera,
    pub weight: f64,
}

/// One sample's slabs as a warp reads them: layered slab images (`lsi`, made with a TF) or
/// MM slabs (`mm_slabs`, which no TF enters). A viewer keeps them until the TF (slab images)
/// or the sample changes, so that a rotation costs only the warp.
pub enum Slabs {
    Lsi(Lsi),
    Mm(MmSlabs),
}

impl Slabs {
    /// The slabs of `method` for one sample, `k` of them: slab images integrated with
    /// `renderer` (emission_absorption), or MM slabs (its mode must be an MM mode).
    pub fn new(renderer: &Renderer, method: WarpMethod, s: &WarpInput, k: usize) -> Result<Self> {
        match method {
            WarpMethod::Lsi => Ok(Slabs::Lsi(compute_lsi(renderer, s.ls, s.camera, k)?)),
            WarpMethod::MmSlabs => {
                mm_mode(renderer)?;
                Ok(Slabs::Mm(compute_mm_slabs(s.ls, Some(s.mm), s.camera, k)?))
            }
        }
    }
    pub fn method(&self) -> WarpMethod {
        match self {
            Slabs::Lsi(_) => WarpMethod::Lsi,
            Slabs::Mm(_) => WarpMethod::MmSlabs,
        }
    }
    pub fn slabs(&self) -> usize {
        match self {
            Slabs::Lsi(l) => l.slabs(),
            Slabs::Mm(m) => m.slabs(),
        }
    }
    /// The bytes its slabs hold.
    pub fn bytes(&self) -> usize {
        match self {
            Slabs::Lsi(l) => std::mem::size_of_val(&l.images[..]),
            Slabs::Mm(m) => std::mem::size_of_val(&m.values[..]),
        }
    }
}

fn mm_mode(renderer: &Renderer) -> Result<()> {
    if !renderer.settings.mode.uses_mm() {
        return Err(Error::InvalidParameter(format!(
            "MM slabs render mip, mop or minip, not {}",
            renderer.settings.mode.name()
        )));
    }
    Ok(())
}

/// A sample's kept slabs as a warp source, with its camera and blend weight.
pub struct SlabSource<'a> {
    pub slabs: &'a Slabs,
    pub camera: &'a ViewCamera,
    pub weight: f64,
}

/// Warp kept slabs (all of one method) to `dst` and blend them by weight; MM slabs are
/// classified with `renderer` (slab images already hold their colours).
pub fn warp_slabs(renderer: &Renderer, sources: &[SlabSource], dst: &ViewCamera) -> Result<Vec<Rgba>> {
    let method = sources
        .first()
        .map(|s| s.slabs.method())
        .ok_or_else(|| Error::InvalidParameter("a warp needs at least one source with a positive weight".into()))?;
    if sources.iter().any(|s| s.slabs.method() != method) {
        return Err(Error::InvalidParameter("a warp blends slabs of one method".into()));
    }
    match method {
        WarpMethod::Lsi => {
            let src: Vec<WarpSource> = sources
                .iter()
                .filter_map(|s| match s.slabs {
                    Slabs::Lsi(lsi) => Some(WarpSource {
                        lsi,
                        camera: s.camera,
                        weight: s.weight,
                    }),
                    Slabs::Mm(_) => None,
                })
                .collect();
            warp_lsi(&src, dst)
        }
        WarpMethod::MmSlabs => {
            let src: Vec<MmWarpSource> = sources
                .iter()
                .filter_map(|s| match s.slabs {
                    Slabs::Mm(slabs) => Some(MmWarpSource {
                        slabs,
                        camera: s.camera,
                        weight: s.weight,
                    }),
                    Slabs::Lsi(_) => None,
                })
                .collect();
            warp_mm_slabs(renderer, &src, dst)
        }
    }
}

/// Render `dst` from nearby view samples by `method` with `k` slabs each: every sample's
/// [`Slabs`], warped and blended by weight ([`warp_slabs`]).
pub fn warp_render(renderer: &Renderer, method: WarpMethod, sources: &[WarpInput], dst: &ViewCamera, k: usize) -> Result<Vec<Rgba>> {
    let slabs = sources
        .iter()
        .map(|s| Slabs::new(renderer, method, s, k))
        .collect::<Result<Vec<_>>>()?;
    let src: Vec<SlabSource> = slabs
        .iter()
        .zip(sources)
        .map(|(slabs, s)| SlabSource {
            slabs,
            camera: s.camera,
            weight: s.weight,
        })
        .collect();
    warp_slabs(renderer, &src, dst)
}

/// Off-sample `mip`, `mop` or `minip` from layered MM slabs: each slab's texels are classified
/// with `renderer`'s range-max table, filtered bilinearly, and combined over slabs with MAX of
/// the intensity (`mip`), of the opacity (`mop`, keeping that fragment's colour) or MIN of the
/// intensity (`minip`, renormalised over non-empty texels, for fragments at least half covered).
pub fn warp_mm_slabs(renderer: &Renderer, sources: &[MmWarpSource], dst: &ViewCamera) -> Result<Vec<Rgba>> {
    let mode = renderer.settings.mode;
    mm_mode(renderer)?;
    let wsum = check_sources(sources.iter().map(|s| (s.camera, s.slabs.image_px, s.weight)), dst)?;
    Ok(weighted_sum(
        dst.image_px,
        sources
            .iter()
            .map(|s| (s.weight / wsum, warp_one_mm(renderer, mode, s.slabs, s.camera, dst))),
    ))
}

fn warp_one_mm(renderer: &Renderer, mode: Mode, sl: &MmSlabs, src: &ViewCamera, dst: &ViewCamera) -> Vec<Rgba> {
    let n = dst.image_px;
    let ns = sl.image_px;
    let n2s = ns * ns;
    let k = sl.slabs();
    let mids: Vec<f64> = (0..k).map(|j| 0.5 * (sl.edges[j] as f64 + sl.edges[j + 1] as f64)).collect();
    (0..n * n)
        .into_par_iter()
        .map(|p| {
            let (ix, iy) = (p % n, p / n);
            if dst.ray_interval(ix, iy).is_none() {
                return [0.0; 4];
            }
            let q = quad_hit(src, dst, ix, iy);
            let mut best: Option<Rgba> = None;
            for (j, &tm) in mids.iter().enumerate() {
                let vals = &sl.values[j * n2s..(j + 1) * n2s];
                let mut v = [0.0f32; 4];
                let mut wfull = 0.0f32;
                for (i, w) in footprint(ns, q.x0 + q.dx * tm, q.y0 + q.dy * tm) {
                    if w <= 0.0 {
                        continue;
                    }
                    if let Some(c) = renderer.classify_mm(vals[i][0], vals[i][1]) {
                        for ch in 0..4 {
                            v[ch] += w * c[ch];
                        }
                        wfull += w;
                    }
                }
                // A minimum renormalises over non-empty texels: only a fragment mostly inside the
                // data counts (so that a texel of tiny weight cannot decide it).
                if wfull <= 0.0 || (mode == Mode::Minip && wfull < 0.5) {
                    continue;
                }
                best = Some(match (mode, best) {
                    (_, None) if mode == Mode::Minip => [v[0] / wfull, v[1] / wfull, v[2] / wfull, 1.0],
                    (_, None) => v,
                    // MAX blending: intensity and coverage; empty texels count as zero
                    // intensity (they fade the volume's border).
                    (Mode::Mip, Some(b)) => [b[0].max(v[0]), b[1].max(v[1]), b[2].max(v[2]), b[3].max(v[3])],
                    // The fragment of largest opacity keeps its colour (the front one on a tie).
                    (Mode::Mop, Some(b)) => {
                        if v[3] > b[3] {
                            v
                        } else {
                            b
                        }
                    }
                    // MIN blending over the non-empty texels only.
                    (_, Some(b)) => [b[0].min(v[0] / wfull), b[1].min(v[1] / wfull), b[2].min(v[2] / wfull), 1.0],
                });
            }
            best.unwrap_or([0.0; 4])
        })
        .collect()
}

/// The MM-PRI a view sample's LS-PRI implies (its splines' scalar range per pixel): what the MM
/// slabs reduce to with one slab.
pub fn mm_from_ls(ls: &LsPri) -> MmPri {
    let off = knot_offsets(&ls.counts, ls.image_px, ls.tile_px);
    let values = off
        .iter()
        .zip(&ls.counts)
        .map(|(&o, &c)| {
            ls.knots[o as usize..o as usize + c as usize]
                .iter()
                .fold([f32::INFINITY, f32::NEG_INFINITY], |[lo, hi], k| [lo.min(k.s), hi.max(k.s)])
        })
        .collect();
    MmPri {
        image_px: ls.image_px,
        values,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_samples_of_a_view_are_the_nearest_with_inverse_angle_weights() {
        let n = |v: [f64; 3]| {
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / l, v[1] / l, v[2] / l]
        };
        let dirs = [
            n([1.0, 0.0, 0.0]),
            n([0.0, 1.0, 0.0]),
            n([1.0, 1.0, 0.0]),
            n([1.0, 1.0, 0.0]),
            n([0.0, 0.0, 1.0]),
        ];
        let near = nearest_samples(&dirs, n([1.0, 0.9, 0.0]), 3);
        // The two equal ones by index, then the x axis.
        assert_eq!(near.iter().map(|x| x.0).collect::<Vec<_>>(), vec![2, 3, 0]);
        assert!((near[0].1 - near[1].1).abs() < 1e-12 && near[0].1 < near[2].1);
        assert!((near[2].1 - 0.9f64.atan().to_degrees()).abs() < 1e-9);
        let w = blend_weights(&[1.0, 3.0]);
        assert!((w[0] - 0.75).abs() < 1e-15 && (w[1] - 0.25).abs() < 1e-15);
        assert_eq!(blend_weights(&[2.0, 0.0, 5e-7]), vec![0.0, 0.5, 0.5]);
        assert_eq!(blend_weights(&[2.0, 0.0]), vec![0.0, 1.0]);
        assert_eq!(nearest_samples(&dirs, dirs[4], 9).len(), 5);
    }

    use super::*;
    use crate::geom::VolumeBox;
    use crate::pri::{cast_view, CastParams, Sampling};
    use crate::render::{PriView, Settings};
    use crate::spline::Simplifier;
    use crate::tf::TransferFunction;
    use crate::volume::Volume;

    fn blob() -> Volume {
        let n = 20;
        let mut d = vec![0f32; n * n * n];
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let r = ((x as f32 - 9.0).powi(2) + (y as f32 - 10.0).powi(2) + (z as f32 - 8.0).powi(2)).sqrt();
                    d[x + n * (y + n * z)] = (1.0 - r / 10.0).clamp(0.0, 1.0) * (0.6 + 0.4 * ((x + z) % 3) as f32 / 2.0);
                }
            }
        }
        Volume::new(d, [n, n, n], [1.0, 1.0, 1.2]).unwrap()
    }

    fn tf() -> TransferFunction {
        let p = |s: f32, rgba: [f32; 4]| crate::tf::TfPoint { s, rgba };
        TransferFunction::new(
            vec![
                p(0.0, [0.0, 0.0, 0.0, 0.0]),
                p(0.3, [1.0, 0.5, 0.2, 0.1]),
                p(0.7, [0.2, 0.6, 1.0, 0.8]),
                p(1.0, [1.0, 1.0, 1.0, 1.0]),
            ],
            2.0,
        )
        .unwrap()
    }

    fn sample(vol: &Volume, dir: Vec3) -> (ViewCamera, crate::pri::ViewPri) {
        let cam = ViewCamera::new(vol.vbox, dir, None, 24).unwrap();
        let p = CastParams::new(Sampling::Uniform { step_vox: 0.5 }, Simplifier::LokovicVeach, 0.0, 8).unwrap();
        let v = cast_view(vol, &cam, &p).unwrap();
        (cam, v)
    }

    #[test]
    fn slabs_cover_the_box_and_split_pieces_exactly() {
        let vol = blob();
        let (cam, v) = sample(&vol, [0.3, -0.8, 0.5]);
        let e = slab_edges(&cam, 7).unwrap();
        for p in v.ls.per_pixel() {
            if let (Some(a), Some(b)) = (p.first(), p.last()) {
                assert!(
                    a.t >= e[0] - 1e-3 && b.t <= e[7] + 1e-3,
                    "ray [{}, {}] outside slabs {:?}",
                    a.t,
                    b.t,
                    e
                );
            }
            let mut len = 0.0f32;
            for_each_piece(p, &e, |j, a, b| {
                assert!(a.t >= e[j] - 1e-4 && b.t <= e[j + 1] + 1e-4);
                len += b.t - a.t;
            });
            let whole = p.last().map_or(0.0, |b| b.t - p[0].t);
            assert!((len - whole).abs() < 1e-3);
        }
    }

    #[test]
    fn lsi_at_the_sample_composites_to_the_projection() {
        let vol = blob();
        let (cam, v) = sample(&vol, [0.3, -0.8, 0.5]);
        let mut s = Settings::new(Mode::EmissionAbsorption);
        s.integrator = crate::render::Integrator::Exact;
        let r = Renderer::new(&tf(), s).unwrap();
        let direct = r.render(&PriView::new(&v.mm, Some(&v.ls), None, cam.depth())).unwrap();
        for k in [1, 4, 9] {
            let lsi = compute_lsi(&r, &v.ls, &cam, k).unwrap();
            let warped = warp_lsi(
                &[WarpSource {
                    lsi: &lsi,
                    camera: &cam,
                    weight: 1.0,
                }],
                &cam,
            )
            .unwrap();
            for (a, b) in direct.iter().zip(&warped) {
                for c in 0..4 {
                    assert!((a[c] - b[c]).abs() < 2e-3, "k={k}: {a:?} vs {b:?}");
                }
            }
        }
    }

    #[test]
    fn mm_slabs_at_the_sample_give_the_on_sample_projection() {
        let vol = blob();
        let (cam, v) = sample(&vol, [-0.2, 0.4, 0.9]);
        let mm = v.mm.clone();
        for mode in [Mode::Mip, Mode::Mop, Mode::Minip] {
            let r = Renderer::new(&tf(), Settings::new(mode)).unwrap();
            let direct = r.render(&PriView::new(&mm, None, None, cam.depth())).unwrap();
            for k in [1, 5, 16] {
                let sl = compute_mm_slabs(&v.ls, Some(&v.mm), &cam, k).unwrap();
                let w = warp_mm_slabs(
                    &r,
                    &[MmWarpSource {
                        slabs: &sl,
                        camera: &cam,
                        weight: 1.0,
                    }],
                    &cam,
                )
                .unwrap();
                for (a, b) in direct.iter().zip(&w) {
                    for c in 0..4 {
                        assert!((a[c] - b[c]).abs() < 1e-5, "{mode:?} k={k}: {a:?} vs {b:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn warp_render_composes_the_slabs_and_their_warp() {
        let vol = blob();
        let (cam, v) = sample(&vol, [0.3, -0.8, 0.5]);
        let dst = ViewCamera::new(vol.vbox, [0.35, -0.75, 0.55], None, 24).unwrap();
        let input = [WarpInput {
            ls: &v.ls,
            mm: &v.mm,
            camera: &cam,
            weight: 1.0,
        }];
        let ea = Renderer::new(&tf(), Settings::new(Mode::EmissionAbsorption)).unwrap();
        let lsi = compute_lsi(&ea, &v.ls, &cam, 6).unwrap();
        let want = warp_lsi(
            &[WarpSource {
                lsi: &lsi,
                camera: &cam,
                weight: 1.0,
            }],
            &dst,
        )
        .unwrap();
        assert_eq!(warp_render(&ea, WarpMethod::Lsi, &input, &dst, 6).unwrap(), want);
        let mip = Renderer::new(&tf(), Settings::new(Mode::Mip)).unwrap();
        let sl = compute_mm_slabs(&v.ls, Some(&v.mm), &cam, 6).unwrap();
        let want = warp_mm_slabs(
            &mip,
            &[MmWarpSource {
                slabs: &sl,
                camera: &cam,
                weight: 1.0,
            }],
            &dst,
        )
        .unwrap();
        assert_eq!(warp_render(&mip, WarpMethod::MmSlabs, &input, &dst, 6).unwrap(), want);
        // Each method refuses the other's modes, by name.
        let e = warp_render(&mip, WarpMethod::Lsi, &input, &dst, 6).unwrap_err().to_string();
        assert!(e.contains("emission_absorption, not mip"), "{e}");
        let e = warp_render(&ea, WarpMethod::MmSlabs, &input, &dst, 6).unwrap_err().to_string();
        assert!(e.contains("mip, mop or minip, not emission_absorption"), "{e}");
        assert_eq!(WarpMethod::parse("mm_slabs").unwrap(), WarpMethod::MmSlabs);
        assert!(WarpMethod::parse("slabs").unwrap_err().to_string().contains("lsi or mm_slabs"));
    }

    #[test]
    fn slab_union_range_is_the_pixel_range() {
        let vol = blob();
        let (cam, v) = sample(&vol, [0.0, 0.0, 1.0]);
        let sl = compute_mm_slabs(&v.ls, None, &cam, 6).unwrap();
        let mm = mm_from_ls(&v.ls);
        let n2 = 24 * 24;
        for p in 0..n2 {
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for j in 0..6 {
                lo = lo.min(sl.values[j * n2 + p][0]);
                hi = hi.max(sl.values[j * n2 + p][1]);
            }
            assert_eq!([lo, hi], mm.values[p]);
        }
    }

    #[test]
    fn a_warp_refuses_far_views_and_bad_weights() {
        let vol = blob();
        let (cam, v) = sample(&vol, [0.0, 0.0, 1.0]);
        let r = Renderer::new(&tf(), Settings::new(Mode::EmissionAbsorption)).unwrap();
        let lsi = compute_lsi(&r, &v.ls, &cam, 4).unwrap();
        let side = ViewCamera::new(vol.vbox, [1.0, 0.0, 0.0], None, 24).unwrap();
        assert!(warp_lsi(
            &[WarpSource {
                lsi: &lsi,
                camera: &cam,
                weight: 1.0
            }],
            &side
        )
        .is_err());
        assert!(warp_lsi(
            &[WarpSource {
                lsi: &lsi,
                camera: &cam,
                weight: 0.0
            }],
            &cam
        )
        .is_err());
        assert!(warp_lsi(&[], &cam).is_err());
        assert!(slab_edges(&cam, 0).is_err());
        let _ = VolumeBox::new([2, 2, 2], [1.0; 3]).unwrap();
    }
}
