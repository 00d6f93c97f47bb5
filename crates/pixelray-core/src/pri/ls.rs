//! LS-PRI: per-pixel simplified linear spline (seed ch. 8), knots stored tile-major.

use crate::spline::Knot;
use crate::{Error, Result};

#[derive(Debug, Clone, PartialEq)]
pub struct LsPri {
    pub image_px: usize,
    pub tile_px: usize,
    /// Knots per pixel, row-major.
    pub counts: Vec<u32>,
    /// All knots, tile-major (see [`super::tile_order`]).
    pub knots: Vec<Knot>,
}

impl LsPri {
    /// Checked construction from stored arrays.
    pub fn new(image_px: usize, tile_px: usize, counts: Vec<u32>, knots: Vec<Knot>) -> Result<Self> {
        if counts.len() != image_px * image_px {
            return Err(Error::InvalidPri(format!("{} knot counts for a {image_px}² image", counts.len())));
        }
        let total: u64 = counts.iter().map(|&c| c as u64).sum();
        if total != knots.len() as u64 {
            return Err(Error::InvalidPri(format!(
                "knot counts add up to {total} but {} knots are given",
                knots.len()
            )));
        }
        if tile_px == 0 {
            return Err(Error::InvalidPri("tile size is zero".into()));
        }
        Ok(LsPri {
            image_px,
            tile_px,
            counts,
            knots,
        })
    }
    /// Each pixel's knot slice, row-major.
    pub fn per_pixel(&self) -> Vec<&[Knot]> {
        let off = super::knot_offsets(&self.counts, self.image_px, self.tile_px);
        off.iter()
            .zip(&self.counts)
            .map(|(&o, &c)| &self.knots[o as usize..o as usize + c as usize])
            .collect()
    }
}
