//! The orthographic view-sample camera (DESIGN.md §3).
//!
//! World coordinates: `world = index * spacing` with index `(x, y, z)`; the volume box spans
//! `[0, (dims - 1) * spacing]`. The image plane is centred on the bounding-sphere centre `c`,
//! pushed back by the radius `R` against the view direction; every view of one dataset uses the
//! pixel size `2R / image_px`, so the bounding sphere fits the image. `t` is the distance from the
//! image plane along the unit view direction, `0 ≤ t ≤ 2R`.
//!
//! Pixel `(ix, iy)` (column, row; row 0 at the top of the image) has its ray origin at
//! `c - R·d + ((ix + ½) - N/2)·p·right + (N/2 - (iy + ½))·p·up` with `right = d × up`.

use super::{add, cross, dot, normalize, scale, sub, Vec3};
use crate::{Error, Result};

/// The spacings a volume may have (world units per grid step).
pub const SPACING_RANGE: (f64, f64) = (1e-12, 1e12);
/// The most one axis's spacing may exceed another's.
pub const MAX_ANISOTROPY: f64 = 1e4;

/// The axis-aligned box of a volume in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VolumeBox {
    /// Grid points along x, y, z.
    pub dims: [usize; 3],
    /// World distance between grid points along x, y, z.
    pub spacing: [f64; 3],
}

impl VolumeBox {
    pub fn new(dims: [usize; 3], spacing: [f64; 3]) -> Result<Self> {
        if dims.contains(&0) {
            return Err(Error::InvalidVolume(format!("dimensions {dims:?} contain a zero")));
        }
        if spacing.iter().any(|&s| !(s.is_finite() && s > 0.0)) {
            return Err(Error::InvalidVolume(format!("spacing {spacing:?} must be finite and positive")));
        }
        // Depths are f32 along rays stepped by a fraction of the finest spacing: a spacing out
        // of this range overflows them, and a ratio past MAX_ANISOTROPY makes billions of steps.
        if spacing.iter().any(|&s| !(SPACING_RANGE.0..=SPACING_RANGE.1).contains(&s)) {
            return Err(Error::InvalidVolume(format!(
                "spacing {spacing:?} must lie in [{:e}, {:e}] world units",
                SPACING_RANGE.0, SPACING_RANGE.1
            )));
        }
        let (lo, hi) = spacing.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &s| (a.min(s), b.max(s)));
        if hi / lo > MAX_ANISOTROPY {
            return Err(Error::InvalidVolume(format!(
                "spacing {spacing:?} differs by more than {MAX_ANISOTROPY:e} times between axes"
            )));
        }
        let b = VolumeBox { dims, spacing };
        if b.radius() <= 0.0 {
            return Err(Error::InvalidVolume("a volume of one voxel has no extent".into()));
        }
        Ok(b)
    }
    /// Upper corner of the box; the lower corner is the origin.
    pub fn extent(&self) -> Vec3 {
        [
            (self.dims[0] - 1) as f64 * self.spacing[0],
            (self.dims[1] - 1) as f64 * self.spacing[1],
            (self.dims[2] - 1) as f64 * self.spacing[2],
        ]
    }
    pub fn center(&self) -> Vec3 {
        scale(self.extent(), 0.5)
    }
    /// Bounding-sphere radius.
    pub fn radius(&self) -> f64 {
        super::norm(self.extent()) * 0.5
    }
    /// Smallest grid spacing: the voxel unit used for step lengths.
    pub fn min_spacing(&self) -> f64 {
        self.spacing.iter().cloned().fold(f64::INFINITY, f64::min)
    }
    /// Clip the ray `o + t·d` to the box; returns `(t_in, t_out)` with `t_in < t_out` or `None`.
    pub fn clip(&self, o: Vec3, d: Vec3, t_min: f64, t_max: f64) -> Option<(f64, f64)> {
        let e = self.extent();
        let (mut t0, mut t1) = (t_min, t_max);
        for a in 0..3 {
            if d[a].abs() < 1e-15 {
                if o[a] < 0.0 || o[a] > e[a] {
                    return None;
                }
            } else {
                let inv = 1.0 / d[a];
                let (mut ta, mut tb) = ((0.0 - o[a]) * inv, (e[a] - o[a]) * inv);
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                }
                t0 = t0.max(ta);
                t1 = t1.min(tb);
            }
        }
        if t1 > t0 {
            Some((t0, t1))
        } else {
            None
        }
    }
}

/// The part of a view that a camera's image holds: pixels `x0 .. x0 + n` and rows `y0 .. y0 + n`
/// of the same view at `full_px` pixels (its `n = image_px`). A closer sample of a region: the
/// view at a higher resolution, cast only where the user looks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    pub full_px: usize,
    pub x0: usize,
    pub y0: usize,
}

/// An orthographic view-sample camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewCamera {
    pub vbox: VolumeBox,
    /// Unit direction into the volume.
    pub direction: Vec3,
    /// Unit up vector, orthogonal to `direction`.
    pub up: Vec3,
    /// `direction × up`.
    pub right: Vec3,
    pub image_px: usize,
    /// The part of the view the image holds ([`Window`]); the whole view: `full_px = image_px`, at 0, 0.
    pub window: Window,
}

impl ViewCamera {
    /// A camera looking along `direction` with the given `up` hint (made orthogonal).
    /// With `up = None` the default rule picks +z, or +y when the view is within ~8° of z.
    pub fn new(vbox: VolumeBox, direction: Vec3, up: Option<Vec3>, image_px: usize) -> Result<Self> {
        if image_px == 0 || image_px > 16384 {
            return Err(Error::InvalidCamera(format!("image size {image_px} px must be 1..16384")));
        }
        let d = normalize(direction).ok_or_else(|| Error::InvalidCamera(format!("direction {direction:?} has no length")))?;
        let hint = up.unwrap_or_else(|| default_up(d));
        let u0 = sub(hint, scale(d, dot(hint, d)));
        let u = normalize(u0).ok_or_else(|| Error::InvalidCamera(format!("up vector {hint:?} is parallel to the direction {d:?}")))?;
        let right = cross(d, u);
        Ok(ViewCamera {
            vbox,
            direction: d,
            up: u,
            right,
            image_px,
            window: Window {
                full_px: image_px,
                x0: 0,
                y0: 0,
            },
        })
    }
    /// The camera of pixels `x0 .. x0 + image_px`, rows `y0 .. y0 + image_px` of this view at
    /// `full_px` pixels ([`Window`]).
    pub fn windowed(self, full_px: usize, x0: usize, y0: usize) -> Result<Self> {
        let n = self.image_px;
        if full_px < n || full_px > 1 << 20 || x0 > full_px - n || y0 > full_px - n {
            return Err(Error::InvalidCamera(format!(
                "window at ({x0}, {y0}) of {n} px is not inside the view at {full_px} px (at least {n}, at most {})",
                1 << 20
            )));
        }
        Ok(ViewCamera {
            window: Window { full_px, x0, y0 },
            ..self
        })
    }
    /// Whether the image holds the whole view.
    pub fn is_whole(&self) -> bool {
        self.window.full_px == self.image_px
    }
    /// World size of one pixel (the same for every whole view of a dataset at one image size).
    pub fn pixel_size(&self) -> f64 {
        2.0 * self.vbox.radius() / self.window.full_px as f64
    }
    /// Far end of every ray: the bounding-sphere diameter.
    pub fn depth(&self) -> f64 {
        2.0 * self.vbox.radius()
    }
    /// Ray origin (on the image plane) of pixel column `ix`, row `iy`.
    pub fn ray_origin(&self, ix: usize, iy: usize) -> Vec3 {
        let w = self.window;
        let (n, ix, iy) = (w.full_px as f64, ix + w.x0, iy + w.y0);
        let p = self.pixel_size();
        let r = self.vbox.radius();
        let x = ((ix as f64 + 0.5) - n * 0.5) * p;
        let y = (n * 0.5 - (iy as f64 + 0.5)) * p;
        let c = self.vbox.center();
        add(add(sub(c, scale(self.direction, r)), scale(self.right, x)), scale(self.up, y))
    }
    /// `(t_in, t_out)` of a pixel's ray, or `None` when it misses the volume.
    pub fn ray_interval(&self, ix: usize, iy: usize) -> Option<(f64, f64)> {
        self.vbox.clip(self.ray_origin(ix, iy), self.direction, 0.0, self.depth())
    }
}

/// The default up vector for a direction: +z, or +y near the z axis.
pub fn default_up(d: Vec3) -> Vec3 {
    if d[2].abs() > 0.99 {
        [0.0, 1.0, 0.0]
    } else {
        [0.0, 0.0, 1.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_ray_hits_centre_and_spans_box() {
        let b = VolumeBox::new([11, 21, 31], [1.0, 1.0, 1.0]).unwrap();
        let cam = ViewCamera::new(b, [1.0, 0.0, 0.0], None, 2).unwrap();
        // The four central pixels straddle the centre; each ray crosses the full x extent.
        let (t0, t1) = cam.ray_interval(0, 0).unwrap();
        assert!((t1 - t0 - 10.0).abs() < 1e-9);
        assert!((t0 - (b.radius() - 5.0)).abs() < 1e-9);
    }

    #[test]
    fn basis_is_orthonormal_and_right_handed() {
        let b = VolumeBox::new([8, 8, 8], [1.0, 2.0, 0.5]).unwrap();
        for d in [[0.0, 0.0, 1.0], [0.3, -0.4, 0.8], [1.0, 1.0, 1.0]] {
            let c = ViewCamera::new(b, d, None, 16).unwrap();
            assert!(dot(c.direction, c.up).abs() < 1e-12);
            assert!(dot(c.direction, c.right).abs() < 1e-12);
            assert!((super::super::norm(c.right) - 1.0).abs() < 1e-12);
            let z = cross(c.right, c.up);
            assert!((dot(z, c.direction) + 1.0).abs() < 1e-12 || (dot(z, c.direction) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn a_window_holds_those_pixels_of_the_view_at_its_full_size() {
        let b = VolumeBox::new([9, 12, 7], [1.0, 0.5, 2.0]).unwrap();
        let full = ViewCamera::new(b, [0.3, -0.8, 0.4], None, 40).unwrap();
        let w = ViewCamera::new(b, [0.3, -0.8, 0.4], None, 16).unwrap().windowed(40, 7, 21).unwrap();
        assert!(full.is_whole() && !w.is_whole() && w.pixel_size() == full.pixel_size());
        for (ix, iy) in [(0, 0), (15, 0), (3, 15), (15, 15)] {
            assert_eq!(w.ray_origin(ix, iy), full.ray_origin(ix + 7, iy + 21));
            assert_eq!(w.ray_interval(ix, iy), full.ray_interval(ix + 7, iy + 21));
        }
        let c = ViewCamera::new(b, [0.3, -0.8, 0.4], None, 16).unwrap();
        assert!(c.windowed(16, 0, 0).unwrap().is_whole());
        assert!(c.windowed(15, 0, 0).is_err() && c.windowed(40, 25, 0).is_err() && c.windowed(40, 0, 25).is_err());
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(VolumeBox::new([0, 2, 2], [1.0; 3]).is_err());
        assert!(VolumeBox::new([1, 1, 1], [1.0; 3]).is_err());
        assert!(VolumeBox::new([2, 2, 2], [1.0, f64::NAN, 1.0]).is_err());
        // Spacings whose depths overflow f32, or whose rays would take billions of steps.
        assert!(VolumeBox::new([2, 2, 2], [1e40; 3]).is_err());
        assert!(VolumeBox::new([2, 2, 2], [1e-40; 3]).is_err());
        assert!(VolumeBox::new([2, 2, 2], [1.0, 1.0, 2e4]).is_err());
        assert!(VolumeBox::new([2, 2, 2], [1e6, 1e6, 2e6]).is_ok() && VolumeBox::new([2, 2, 2], [0.01, 0.01, 50.0]).is_ok());
        let b = VolumeBox::new([2, 2, 2], [1.0; 3]).unwrap();
        assert!(ViewCamera::new(b, [0.0; 3], None, 8).is_err());
        assert!(ViewCamera::new(b, [1.0, 0.0, 0.0], Some([2.0, 0.0, 0.0]), 8).is_err());
        assert!(ViewCamera::new(b, [1.0, 0.0, 0.0], None, 0).is_err());
    }
}
