//! Three orthogonal LS-PRIs as a compressed volume (seed ch. 9).
//!
//! Each [`AxisPri`] casts one ray along a volume axis through every grid point of the other two
//! axes: its pixels are the voxel columns, and its image plane is the box face (the seed's
//! "intersection of the bounds of the image planes" is the volume box itself). Along a grid line
//! the trilinear field is linear between voxels, so the voxel values are the exact knots
//! (the seed's cell-face sampling); the simplifier then removes what is within `ε`. Depth `t`
//! is the world coordinate along the axis.
//!
//! Any view is rendered from the LS-PRI whose axis is closest in angle to the view direction:
//! the scalar at a point is the spline value at its depth (linear interpolation between
//! knots) interpolated bilinearly between the four nearest pixels, which at `ε = 0` is
//! exactly the trilinear field ([`Ortho3::value`]). A render reads it from the LS-PRI's
//! splines laid out on the voxel grid ([`AxisPri::grid`], made once per axis and kept):
//! knots lie on voxel depths and the splines are linear between them, so the grid's
//! trilinear sample is that value, and a sample costs eight reads instead of four searches.
//! Scalars are reconstructed on data slices and composited with the projections of
//! [`crate::render`]:
//! * [`Slicing::Axis`]: slices perpendicular to the chosen axis, every `step` voxels;
//! * [`Slicing::View`]: slices perpendicular to the view direction, every `step` voxels of the
//!   smallest spacing (the depth along the chosen axis varies across such a slice).
//!
//! Each ray also samples its entry and exit points on the box, so every ray that meets the box
//! covers its pixel.

use crate::geom::{ViewCamera, VolumeBox};
use crate::render::{Mode, Renderer, Rgba};
use crate::spline::{Knot, Simplifier};
use crate::volume::Volume;
use crate::{Error, Result};
use rayon::prelude::*;
use std::sync::OnceLock;

/// Slices closer than this (world units) to a ray's ends are left to the end sample.
const SAME_T: f64 = 1e-6;

/// The two axes spanning the image of the LS-PRI along `axis`: `(columns, rows)`.
pub fn plane_axes(axis: usize) -> (usize, usize) {
    match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

/// An LS-PRI whose rays run along a volume axis through the grid points.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisPri {
    pub axis: usize,
    pub cols: usize,
    pub rows: usize,
    /// Knots per pixel, row-major (`row * cols + col`).
    pub counts: Vec<u32>,
    /// All knots, row-major pixel order; `t` is the world coordinate along `axis`.
    pub knots: Vec<Knot>,
    offsets: Vec<u64>,
}

impl AxisPri {
    /// Checked construction from stored arrays.
    pub fn new(axis: usize, cols: usize, rows: usize, counts: Vec<u32>, knots: Vec<Knot>) -> Result<Self> {
        if axis > 2 {
            return Err(Error::InvalidPri(format!("axis {axis} must be 0, 1 or 2")));
        }
        if counts.len() != cols * rows {
            return Err(Error::InvalidPri(format!(
                "{} knot counts for a {cols} × {rows} axis image",
                counts.len()
            )));
        }
        let mut offsets = Vec::with_capacity(counts.len() + 1);
        let mut acc = 0u64;
        offsets.push(0);
        for &c in &counts {
            acc += c as u64;
            offsets.push(acc);
        }
        if acc != knots.len() as u64 {
            return Err(Error::InvalidPri(format!(
                "axis knot counts add up to {acc} but {} knots are given",
                knots.len()
            )));
        }
        Ok(AxisPri {
            axis,
            cols,
            rows,
            counts,
            knots,
            offsets,
        })
    }
    #[inline]
    pub fn spline(&self, col: usize, row: usize) -> &[Knot] {
        let p = row * self.cols + col;
        &self.knots[self.offsets[p] as usize..self.offsets[p + 1] as usize]
    }
    /// The splines on the voxel grid: pixel `(col, row)`'s spline at depth `i · h` for every
    /// voxel `i < len` along the axis, as a volume whose x axis is this one (spacing `h`) and
    /// whose y and z are the columns and rows (spacings `plane`, those of [`plane_axes`]).
    /// Each value is [`crate::spline::eval`]'s at that depth (a pixel without knots reads 0);
    /// where the knots lie on voxel depths, as built and as stored, the spline is linear
    /// between grid depths and the volume's trilinear sample is [`Ortho3::value`].
    pub fn grid(&self, len: usize, h: f64, plane: [f64; 2]) -> Result<Volume> {
        let mut data = vec![0f32; len * self.cols * self.rows];
        if len > 0 {
            data.par_chunks_mut(len).enumerate().for_each(|(p, col)| {
                let k = &self.knots[self.offsets[p] as usize..self.offsets[p + 1] as usize];
                let Some(&first) = k.first() else {
                    return;
                };
                // `j`: the last knot at or before the depth (`eval`'s partition point − 1).
                let mut j = 0;
                for (i, v) in col.iter_mut().enumerate() {
                    let t = (i as f64 * h) as f32;
                    while j + 1 < k.len() && k[j + 1].t <= t {
                        j += 1;
                    }
                    *v = if t <= first.t {
                        first.s
                    } else if j + 1 == k.len() {
                        k[j].s
                    } else {
                        let (a, b) = (k[j], k[j + 1]);
                        a.s + (b.s - a.s) * ((t - a.t) / (b.t - a.t))
                    };
                }
            });
        }
        Volume::new(data, [len, self.cols, self.rows], [h, plane[0], plane[1]])
    }
}

/// Cast the LS-PRI along `axis` and simplify every spline with `simplifier` at `epsilon`.
pub fn build_axis(vol: &Volume, axis: usize, simplifier: Simplifier, epsilon: f64) -> Result<AxisPri> {
    if axis > 2 {
        return Err(Error::InvalidParameter(format!("axis {axis} must be 0, 1 or 2")));
    }
    let eps = crate::spline::check_epsilon(epsilon)?;
    let dims = vol.dims();
    let (ua, va) = plane_axes(axis);
    let (cols, rows, len) = (dims[ua], dims[va], dims[axis]);
    let h = vol.vbox.spacing[axis];
    let data = vol.data();
    let stride = |a: usize| match a {
        0 => 1,
        1 => dims[0],
        _ => dims[0] * dims[1],
    };
    let (su, sv, sa) = (stride(ua), stride(va), stride(axis));
    // Work items of up to `COLS` rays of one row, so that a slab of a few rows (a volume built
    // slab by slab) still keeps every thread busy.
    const COLS: usize = 256;
    let per_row_chunks = cols.div_ceil(COLS).max(1);
    let per_row: Vec<(Vec<u32>, Vec<Knot>)> = (0..rows * per_row_chunks)
        .into_par_iter()
        .map(|item| {
            let (r, c0) = (item / per_row_chunks, item % per_row_chunks * COLS);
            let mut raw = Vec::with_capacity(len);
            let mut out = Vec::new();
            let mut counts = Vec::with_capacity(COLS);
            let mut knots = Vec::new();
            for c in c0..(c0 + COLS).min(cols) {
                raw.clear();
                let base = c * su + r * sv;
                raw.extend((0..len).map(|i| Knot {
                    t: (i as f64 * h) as f32,
                    s: data[base + i * sa],
                }));
                out.clear();
                simplifier.apply(&raw, eps, &mut out);
                counts.push(out.len() as u32);
                knots.extend_from_slice(&out);
            }
            (counts, knots)
        })
        .collect();
    let mut counts = Vec::with_capacity(cols * rows);
    let mut knots = Vec::new();
    for (c, k) in per_row {
        counts.extend(c);
        knots.extend(k);
    }
    AxisPri::new(axis, cols, rows, counts, knots)
}

/// How data slices are oriented.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slicing {
    Axis,
    View,
}

impl Slicing {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "axis" => Ok(Slicing::Axis),
            "view" => Ok(Slicing::View),
            _ => Err(Error::InvalidParameter(format!("unknown slicing '{s}' (expected axis or view)"))),
        }
    }
}

/// The three orthogonal LS-PRIs of one volume.
#[derive(Debug, Clone)]
pub struct Ortho3 {
    pub vbox: VolumeBox,
    pub axes: [AxisPri; 3],
    /// Each axis's [`AxisPri::grid`], made when a render first reads that axis (four bytes
    /// per voxel each).
    grids: [OnceLock<Volume>; 3],
}

impl PartialEq for Ortho3 {
    /// The same box and LS-PRIs (the grids follow from them).
    fn eq(&self, o: &Self) -> bool {
        self.vbox == o.vbox && self.axes == o.axes
    }
}

impl Ortho3 {
    pub fn new(vbox: VolumeBox, axes: [AxisPri; 3]) -> Result<Self> {
        for (a, p) in axes.iter().enumerate() {
            let (ua, va) = plane_axes(a);
            if p.axis != a || p.cols != vbox.dims[ua] || p.rows != vbox.dims[va] {
                return Err(Error::InvalidPri(format!(
                    "the LS-PRI along axis {a} is {} × {} pixels; the volume needs {} × {}",
                    p.cols, p.rows, vbox.dims[ua], vbox.dims[va]
                )));
            }
        }
        Ok(Ortho3 {
            vbox,
            axes,
            grids: Default::default(),
        })
    }
    /// Build all three from a volume.
    pub fn build(vol: &Volume, simplifier: Simplifier, epsilon: f64) -> Result<Self> {
        let axes = [
            build_axis(vol, 0, simplifier, epsilon)?,
            build_axis(vol, 1, simplifier, epsilon)?,
            build_axis(vol, 2, simplifier, epsilon)?,
        ];
        Ortho3::new(vol.vbox, axes)
    }
    /// The axis closest in angle to `direction` (ties to the lower axis).
    pub fn axis_for(direction: [f64; 3]) -> usize {
        let m = direction.map(f64::abs);
        if m[0] >= m[1] && m[0] >= m[2] {
            0
        } else if m[1] >= m[2] {
            1
        } else {
            2
        }
    }
    /// The LS-PRI along `axis` on the voxel grid ([`AxisPri::grid`]), made on first use.
    pub fn grid(&self, axis: usize) -> &Volume {
        self.grids[axis].get_or_init(|| {
            let (ua, va) = plane_axes(axis);
            let sp = self.vbox.spacing;
            self.axes[axis]
                .grid(self.vbox.dims[axis], sp[axis], [sp[ua], sp[va]])
                .expect("the box's dims and spacings make a volume")
        })
    }
    /// The reconstructed scalar at world point `p` from the LS-PRI along `axis`.
    pub fn value(&self, axis: usize, p: [f64; 3]) -> f32 {
        let a = &self.axes[axis];
        let (ua, va) = plane_axes(axis);
        let sp = self.vbox.spacing;
        let coord = |ax: usize, n: usize| -> (usize, usize, f32) {
            let q = (p[ax] / sp[ax]).clamp(0.0, (n - 1) as f64);
            let i0 = (q.floor() as usize).min(n.saturating_sub(2));
            let i1 = (i0 + 1).min(n - 1);
            (i0, i1, (q - i0 as f64) as f32)
        };
        let (c0, c1, fu) = coord(ua, a.cols);
        let (r0, r1, fv) = coord(va, a.rows);
        let t = p[axis] as f32;
        let at = |c: usize, r: usize| crate::spline::eval(a.spline(c, r), t).unwrap_or(0.0);
        let top = at(c0, r0) * (1.0 - fu) + at(c1, r0) * fu;
        let bottom = at(c0, r1) * (1.0 - fu) + at(c1, r1) * fu;
        top * (1.0 - fv) + bottom * fv
    }
    /// Pixel `p`'s reconstructed knots in camera `cam` (front to back), for `slicing` every
    /// `step_vox` voxels, read from the LS-PRI along `axis`; with `peaks`, more samples at
    /// the slices' extrema ([`refine_extrema`]).
    #[allow(clippy::too_many_arguments)]
    pub fn ray_knots(&self, cam: &ViewCamera, axis: usize, slicing: Slicing, step_vox: f64, peaks: Peaks, p: usize, out: &mut Vec<Knot>) {
        let n = cam.image_px;
        let (ix, iy) = (p % n, p / n);
        let Some((t_in, t_out)) = cam.ray_interval(ix, iy) else {
            return;
        };
        let o = cam.ray_origin(ix, iy);
        let d = cam.direction;
        // The grid's voxel coordinates: along the axis, then its columns and rows.
        let (ua, va) = plane_axes(axis);
        let inv = self.vbox.spacing.map(|h| 1.0 / h);
        let g = self.grid(axis).sampler();
        let at = |t: f64| {
            let x = |a: usize| ((o[a] + t * d[a]) * inv[a]) as f32;
            g.at([x(axis), x(ua), x(va)])
        };
        let start = out.len();
        let mut push = |t: f64| out.push(Knot { t: t as f32, s: at(t) });
        // The ray's ends on the box are samples too: a ray that grazes the box between two
        // slices still covers its pixel.
        push(t_in);
        match slicing {
            Slicing::View => {
                let h = step_vox * self.vbox.min_spacing();
                let (m0, m1) = ((t_in / h).ceil() as i64, (t_out / h).floor() as i64);
                for m in m0..=m1 {
                    let t = m as f64 * h;
                    if t > t_in + SAME_T && t < t_out - SAME_T {
                        push(t);
                    }
                }
            }
            Slicing::Axis => {
                let a = Ortho3::axis_for(d);
                let h = step_vox * self.vbox.spacing[a];
                let (x_in, x_out) = (o[a] + t_in * d[a], o[a] + t_out * d[a]);
                let (lo, hi) = (x_in.min(x_out), x_in.max(x_out));
                let (m0, m1) = ((lo / h - 1e-9).ceil() as i64, (hi / h + 1e-9).floor() as i64);
                let ms: Box<dyn Iterator<Item = i64>> = if d[a] >= 0.0 {
                    Box::new(m0..=m1)
                } else {
                    Box::new((m0..=m1).rev())
                };
                for m in ms {
                    let t = (m as f64 * h - o[a]) / d[a];
                    if t > t_in + SAME_T && t < t_out - SAME_T {
                        push(t);
                    }
                }
            }
        }
        push(t_out);
        if peaks != Peaks::None {
            refine_extrema(out, start, peaks == Peaks::Records, |t| at(t as f64));
        }
    }
    /// Render camera `cam` in `renderer`'s mode: premultiplied RGBA, row-major.
    pub fn render(&self, renderer: &Renderer, cam: &ViewCamera, slicing: Slicing, step_vox: f64) -> Result<Vec<Rgba>> {
        if cam.vbox != self.vbox {
            return Err(Error::InvalidCamera("camera was made for a different volume box".into()));
        }
        if !(step_vox.is_finite() && (0.01..=16.0).contains(&step_vox)) {
            return Err(Error::InvalidParameter(format!(
                "slice step {step_vox} voxel must be in [0.01, 16]"
            )));
        }
        let axis = Ortho3::axis_for(cam.direction);
        // The slice spacing along the ray: the pre-integration reference length.
        let a = axis;
        let seg = match slicing {
            Slicing::View => step_vox * self.vbox.min_spacing(),
            Slicing::Axis => step_vox * self.vbox.spacing[a] / cam.direction[a].abs().max(1e-6),
        };
        let preint = renderer.settings.preint_length.unwrap_or(seg);
        let peaks = Peaks::of(renderer.settings.mode);
        Ok(renderer.render_generated(cam.image_px, cam.depth(), preint, |p, out| {
            self.ray_knots(cam, axis, slicing, step_vox, peaks, p, out)
        }))
    }
    /// Stored size of the knots and counts if kept as `f32` pairs and `u32` counts (the store
    /// quantises them; see the store format).
    pub fn knot_count(&self) -> u64 {
        self.axes.iter().map(|a| a.knots.len() as u64).sum()
    }
}

/// Which extrema of the slices' values a mode's ray refines ([`refine_extrema`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Peaks {
    /// None: the integral modes, which the slices' spacing already serves.
    None,
    /// Every one: the spline modes of maxima (dsmip, dsmip_simple, lmip), which weigh them
    /// one by one.
    All,
    /// Those that set a record (the most extreme value so far along the ray): the MM modes,
    /// whose image is set by the ray's scalar range alone.
    Records,
}

impl Peaks {
    pub fn of(mode: Mode) -> Peaks {
        match mode {
            Mode::Mip | Mode::Mop | Mode::Minip => Peaks::Records,
            Mode::DsmipSimple | Mode::Dsmip | Mode::Lmip => Peaks::All,
            _ => Peaks::None,
        }
    }
}

/// At each interior extremum of the slices' values `out[start..]` (a knot above both
/// neighbours, or below both), the knots [`peak_knots`] adds, in depth order: the slices'
/// spacing misses the field's extrema between them (ortho3 MIP at 0.5-voxel slices was
/// 38–41 dB on lidc_chest_ct against the oracle, 51–54 dB at 0.1 voxel or with these knots).
/// Each extremum is refined from its own two neighbours among the slices, so a shader walking
/// the slices in order makes the same knots (`ortho3_main.glsl`).
/// With `records`, only an extremum at or beyond the range of the knots before it (the slices
/// and knots added so far) is refined: the MM modes see the range only.
fn refine_extrema(out: &mut Vec<Knot>, start: usize, records: bool, at: impl Fn(f32) -> f32) {
    thread_local! {
        static SLICES: std::cell::RefCell<Vec<Knot>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    if out.len() < start + 3 {
        return;
    }
    SLICES.with(|k| {
        let k = &mut *k.borrow_mut();
        k.clear();
        k.extend_from_slice(&out[start..]);
        out.truncate(start);
        out.push(k[0]);
        let (mut lo, mut hi) = (k[0].s, k[0].s);
        for w in k.windows(3) {
            let b = w[1];
            let (extra, n) = if records && b.s < hi && b.s > lo {
                ([b; 2], 0)
            } else {
                peak_knots(w[0], b, w[2], &at)
            };
            for q in extra[..n].iter().chain([&b]) {
                (lo, hi) = (lo.min(q.s), hi.max(q.s));
            }
            let before = extra[..n].iter().filter(|q| q.t < b.t).count();
            out.extend_from_slice(&extra[..before]);
            out.push(b);
            out.extend_from_slice(&extra[before..n]);
        }
        out.push(k[k.len() - 1]);
    });
}

/// The knots an extremum `b` of the slices' values between its neighbours `a` and `c` adds,
/// in depth order (none where `b` is no extremum): the field at the vertex of the parabola
/// through the three, then at the vertex of the parabola through the more extreme of `b` and
/// that knot and its two neighbours among the four.
fn peak_knots(a: Knot, b: Knot, c: Knot, at: impl Fn(f32) -> f32) -> ([Knot; 2], usize) {
    let none = ([b; 2], 0);
    let max = b.s > a.s && b.s >= c.s;
    if !(max || (b.s < a.s && b.s <= c.s)) {
        return none;
    }
    let Some(t1) = parabola_vertex(a, b, c) else {
        return none;
    };
    let k1 = Knot { t: t1, s: at(t1) };
    let beyond = if max { k1.s > b.s } else { k1.s < b.s };
    let (lo, p, hi) = match (beyond, t1 < b.t) {
        (true, true) => (a, k1, b),
        (true, false) => (b, k1, c),
        (false, true) => (k1, b, c),
        (false, false) => (a, b, k1),
    };
    match parabola_vertex(lo, p, hi) {
        Some(t2) => {
            let k2 = Knot { t: t2, s: at(t2) };
            (if t1 < t2 { [k1, k2] } else { [k2, k1] }, 2)
        }
        None => ([k1, b], 1),
    }
}

/// The depth of the vertex of the parabola through `a`, `b`, `c` (in depth order), strictly
/// between `a` and `c` and apart from all three; none where the three are on a line. In
/// `f32`, as the shader computes it.
fn parabola_vertex(a: Knot, b: Knot, c: Knot) -> Option<f32> {
    let (l, r) = (b.t - a.t, b.t - c.t);
    let den = l * (b.s - c.s) - r * (b.s - a.s);
    if den == 0.0 || c.t.partial_cmp(&a.t) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let t = b.t - 0.5 * (l * l * (b.s - c.s) - r * r * (b.s - a.s)) / den;
    let gap = 1e-3 * (c.t - a.t);
    (t > a.t + gap && t < c.t - gap && (t - b.t).abs() > gap).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{Mode, Settings};
    use crate::tf::{TfPoint, TransferFunction};
    use proptest::strategy::Strategy;

    fn vol() -> Volume {
        let dims = [9usize, 7, 11];
        let mut d = Vec::new();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    d.push(((x * 7 + y * 3 + z * 5) % 11) as f32 / 10.0);
                }
            }
        }
        Volume::new(d, dims, [1.0, 1.5, 0.8]).unwrap()
    }

    #[test]
    fn at_epsilon_zero_every_axis_reconstructs_the_trilinear_field() {
        let v = vol();
        let o = Ortho3::build(&v, Simplifier::LokovicVeach, 0.0).unwrap();
        crate::testing::check(500, point_in(v.vbox.extent()), |p| {
            let q = [(p[0] / 1.0) as f32, (p[1] / 1.5) as f32, (p[2] / 0.8) as f32];
            let want = v.sample(q);
            for a in 0..3 {
                let got = o.value(a, p);
                proptest::prop_assert!((got - want).abs() < 1e-4, "axis {} at {:?}: {} vs {}", a, p, got, want);
            }
            Ok(())
        });
    }

    /// A point of the box `[0, e]`.
    fn point_in(e: [f64; 3]) -> impl proptest::strategy::Strategy<Value = [f64; 3]> {
        (0.0..=e[0], 0.0..=e[1], 0.0..=e[2]).prop_map(|(x, y, z)| [x, y, z])
    }

    #[test]
    fn simplified_axes_stay_within_epsilon_and_use_fewer_knots() {
        let v = vol();
        let exact = Ortho3::build(&v, Simplifier::LokovicVeach, 0.0).unwrap();
        let o = Ortho3::build(&v, Simplifier::LokovicVeach, 0.1).unwrap();
        assert!(o.knot_count() < exact.knot_count());
        crate::testing::check(300, point_in(v.vbox.extent()), |p| {
            for a in 0..3 {
                proptest::prop_assert!((o.value(a, p) - exact.value(a, p)).abs() <= 0.1 + 1e-4, "axis {} at {:?}", a, p);
            }
            Ok(())
        });
    }

    #[test]
    fn the_grid_samples_as_the_simplified_splines_give() {
        // A render reads the grid; `value` searches the splines: the same scalar.
        let v = vol();
        let o = Ortho3::build(&v, Simplifier::LokovicVeach, 0.1).unwrap();
        let sp = v.vbox.spacing;
        crate::testing::check(500, point_in(v.vbox.extent()), |p| {
            for a in 0..3 {
                let (ua, va) = plane_axes(a);
                let q = |b: usize| (p[b] / sp[b]) as f32;
                let got = o.grid(a).sample([q(a), q(ua), q(va)]);
                let want = o.value(a, p);
                proptest::prop_assert!((got - want).abs() < 1e-5, "axis {} at {:?}: {} vs {}", a, p, got, want);
            }
            Ok(())
        });
    }

    #[test]
    fn slices_lie_inside_the_ray_in_depth_order() {
        let v = vol();
        let o = Ortho3::build(&v, Simplifier::LokovicVeach, 0.0).unwrap();
        for dir in [[0.3, -0.9, 0.2], [-1.0, 0.1, 0.05], [0.2, 0.3, -0.9]] {
            let cam = ViewCamera::new(v.vbox, dir, None, 16).unwrap();
            for slicing in [Slicing::Axis, Slicing::View] {
                let mut hit = 0;
                for p in 0..256 {
                    let mut k = Vec::new();
                    o.ray_knots(&cam, Ortho3::axis_for(cam.direction), slicing, 0.5, Peaks::None, p, &mut k);
                    if let Some((t0, t1)) = cam.ray_interval(p % 16, p / 16) {
                        for w in k.windows(2) {
                            assert!(w[1].t >= w[0].t);
                        }
                        for kn in &k {
                            assert!(kn.t as f64 >= t0 - 1e-3 && kn.t as f64 <= t1 + 1e-3);
                        }
                        hit += !k.is_empty() as usize;
                    } else {
                        assert!(k.is_empty());
                    }
                }
                assert!(hit > 50);
            }
        }
    }

    #[test]
    fn extrema_between_slices_are_refined_toward_the_field_s() {
        // A smooth peak and a narrower valley (width 0.33: under-sampled) between slices 0.5
        // apart; a linear stretch (no extremum) gets no knot.
        let f = |t: f32| (-(t - 1.37) * (t - 1.37) * 4.0).exp() - 0.6 * (-(t - 3.11) * (t - 3.11) * 9.0).exp();
        let slices: Vec<Knot> = (0..10)
            .map(|i| Knot {
                t: 0.5 * i as f32,
                s: f(0.5 * i as f32),
            })
            .collect();
        let mut out = vec![Knot { t: -1.0, s: 9.0 }];
        out.extend_from_slice(&slices);
        refine_extrema(&mut out, 1, false, f);
        assert_eq!(out[0].s, 9.0, "knots before `start` are kept");
        let k = &out[1..];
        assert!(k.windows(2).all(|w| w[0].t < w[1].t), "depth order");
        assert!(slices.iter().all(|q| k.contains(q)), "every slice is kept");
        assert!(k.iter().all(|q| (q.s - f(q.t)).abs() < 1e-6), "new knots sample the field");
        let (top, bottom) = (
            k.iter().map(|q| q.s).fold(f32::MIN, f32::max),
            k.iter().map(|q| q.s).fold(f32::MAX, f32::min),
        );
        let (slice_top, slice_bottom) = (
            slices.iter().map(|q| q.s).fold(f32::MIN, f32::max),
            slices.iter().map(|q| q.s).fold(f32::MAX, f32::min),
        );
        let (true_top, true_bottom) = (f(1.37), f(3.11));
        assert!(
            true_top - top < 0.02 * (true_top - slice_top),
            "peak {top} vs {true_top}, slices {slice_top}"
        );
        assert!(
            bottom - true_bottom < 0.15 * (slice_bottom - true_bottom),
            "valley {bottom} vs {true_bottom}, slices {slice_bottom}"
        );
        assert!(k.len() <= slices.len() + 4, "two knots per extremum at most: {}", k.len());
        // A monotone run has no extremum.
        let ramp: Vec<Knot> = (0..6)
            .map(|i| Knot {
                t: i as f32,
                s: i as f32 * 0.1,
            })
            .collect();
        let mut r = ramp.clone();
        refine_extrema(&mut r, 0, false, |t| t * 0.1);
        assert_eq!(r, ramp);
    }

    #[test]
    fn renders_every_mode_and_checks_its_camera() {
        let v = vol();
        let o = Ortho3::build(&v, Simplifier::LokovicVeach, 0.01).unwrap();
        let tf = TransferFunction::new(
            vec![
                TfPoint { s: 0.0, rgba: [0.0; 4] },
                TfPoint {
                    s: 1.0,
                    rgba: [1.0, 0.5, 0.2, 1.0],
                },
            ],
            1.0,
        )
        .unwrap();
        let cam = ViewCamera::new(v.vbox, [0.4, 0.5, -0.7], None, 12).unwrap();
        for m in Mode::ALL {
            let r = Renderer::new(&tf, Settings::new(m)).unwrap();
            for s in [Slicing::Axis, Slicing::View] {
                let img = o.render(&r, &cam, s, 0.5).unwrap();
                assert_eq!(img.len(), 144);
                assert!(img.iter().any(|p| p[3] > 0.0), "{m:?} {s:?} is blank");
            }
        }
        let other = ViewCamera::new(VolumeBox::new([3, 3, 3], [1.0; 3]).unwrap(), [0.0, 0.0, 1.0], None, 8).unwrap();
        let r = Renderer::new(&tf, Settings::new(Mode::Mip)).unwrap();
        assert!(o.render(&r, &other, Slicing::Axis, 0.5).is_err());
        assert!(o.render(&r, &cam, Slicing::Axis, 0.0).is_err());
    }
}
