//! A scalar volume normalised to [0, 1], with trilinear sampling and a min–max block grid.
//!
//! Layout: `data[x + nx * (y + ny * z)]` (x fastest), samples at grid points,
//! `world = index * spacing` (see [`crate::geom::VolumeBox`]).

use crate::geom::VolumeBox;
use crate::{Error, Result};

/// The most grid points along one axis (2^30: far beyond any volume held in memory, and
/// small enough that coordinates convert to `i32` exactly).
pub const MAX_AXIS: usize = 1 << 30;

/// Edge length, in cells, of a block of the min–max grid.
pub const BLOCK_CELLS: usize = 4;

#[derive(Debug, Clone)]
pub struct Volume {
    pub vbox: VolumeBox,
    data: Vec<f32>,
    grid: BlockGrid,
    /// The vectorised sampling paths may be taken: the CPU has AVX2 (detected once, here)
    /// and every flat index fits an i32 (gathers take i32 offsets).
    simd: bool,
}

/// Per-block scalar range over the grid points of each block's closed cell box.
#[derive(Debug, Clone)]
pub struct BlockGrid {
    pub blocks: [usize; 3],
    /// `true` where every grid point of the block holds the same value, so trilinear
    /// interpolation is that constant everywhere inside the block.
    pub constant: Vec<bool>,
    pub min: Vec<f32>,
    pub max: Vec<f32>,
    /// The largest `r` (up to 255) such that every block within `r` blocks of this one along
    /// each axis (a cube of `2r + 1` blocks, clipped to the grid) is of its kind: for a
    /// constant block, constant with the same value; for any other, not constant. A ray
    /// can leap over that whole cube: it meets one constant value there, or samples it all.
    pub leap: Vec<u8>,
}

impl Volume {
    /// Takes normalised scalars (x fastest). Values must be finite; callers map "empty"
    /// voxels (NaN/inf in the source) to a finite value before this point.
    pub fn new(data: Vec<f32>, dims: [usize; 3], spacing: [f64; 3]) -> Result<Self> {
        let vbox = VolumeBox::new(dims, spacing)?;
        if let Some(&a) = dims.iter().find(|&&a| a > MAX_AXIS) {
            return Err(Error::InvalidVolume(format!(
                "an axis of {a} points is longer than the {MAX_AXIS} supported"
            )));
        }
        let n = dims[0]
            .checked_mul(dims[1])
            .and_then(|v| v.checked_mul(dims[2]))
            .ok_or_else(|| Error::InvalidVolume(format!("dimensions {dims:?} overflow")))?;
        if data.len() != n {
            return Err(Error::InvalidVolume(format!(
                "{} values given for dimensions {:?} ({} expected)",
                data.len(),
                dims,
                n
            )));
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(Error::InvalidVolume(format!("value at flat index {i} is not finite")));
        }
        let grid = BlockGrid::build(&data, dims);
        let simd = data.len() <= i32::MAX as usize && crate::lanes::avx2();
        Ok(Volume { vbox, data, grid, simd })
    }
    pub fn dims(&self) -> [usize; 3] {
        self.vbox.dims
    }
    pub fn data(&self) -> &[f32] {
        &self.data
    }
    pub fn grid(&self) -> &BlockGrid {
        &self.grid
    }
    /// Cells per axis (one along an axis of one point).
    pub fn ncell(&self) -> [usize; 3] {
        self.vbox.dims.map(|n| n.max(2) - 1)
    }
    #[inline]
    pub fn at(&self, x: usize, y: usize, z: usize) -> f32 {
        let [nx, ny, _] = self.vbox.dims;
        self.data[x + nx * (y + ny * z)]
    }
    /// Trilinear value at voxel coordinates `p` (clamped to the grid).
    #[inline(always)]
    pub fn sample(&self, p: [f32; 3]) -> f32 {
        self.sampler().at(p)
    }
    /// The trilinear sampler: the grid's constants in locals, for loops that sample many
    /// points or read many cells.
    #[inline(always)]
    pub fn sampler(&self) -> Sampler<'_> {
        let [nx, ny, nz] = self.vbox.dims;
        // An axis of one point has one cell of zero width: its far corners are its near ones.
        let axis = |n: usize, stride: usize| {
            if n > 1 {
                ((n - 1) as f32, (n - 2) as i32, stride)
            } else {
                (0.0, 0, 0)
            }
        };
        let (x, y, z) = (axis(nx, 1), axis(ny, nx), axis(nz, nx * ny));
        Sampler {
            data: &self.data,
            hi: [x.0, y.0, z.0],
            cell: [x.1, y.1, z.1],
            stride: [x.2, y.2, z.2],
            avx2: self.simd,
        }
    }
}

/// Trilinear sampling of a [`Volume`] (see [`Volume::sampler`]).
#[derive(Debug, Clone, Copy)]
pub struct Sampler<'a> {
    data: &'a [f32],
    /// Largest coordinate per axis.
    hi: [f32; 3],
    /// Index of the last cell per axis.
    cell: [i32; 3],
    /// Index step per axis (0 along an axis of one point).
    stride: [usize; 3],
    /// See [`Volume`]'s `simd`.
    avx2: bool,
}

impl Sampler<'_> {
    /// Whether the AVX2 paths may be taken (see [`Volume`]'s `simd`).
    #[inline(always)]
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub(crate) fn avx2(&self) -> bool {
        self.avx2
    }
    /// The same sampler without the vectorised paths (tests compare the two).
    #[cfg(test)]
    pub(crate) fn scalar(mut self) -> Self {
        self.avx2 = false;
        self
    }
    /// The data, largest coordinates, last cells and strides (for vectorised loops).
    #[inline(always)]
    pub(crate) fn parts(&self) -> (&[f32], [f32; 3], [i32; 3], [usize; 3]) {
        (self.data, self.hi, self.cell, self.stride)
    }
    /// The flat index of cell `c`'s first corner, checked to have its far corner in the grid.
    #[inline(always)]
    fn base(&self, c: [usize; 3]) -> usize {
        let [sx, sy, sz] = self.stride;
        let b = c[0] * sx + c[1] * sy + c[2] * sz;
        assert!(b + sx + sy + sz < self.data.len(), "cell {c:?} lies outside the grid");
        b
    }
    /// The grid value at offset `o` from a cell's first corner `b`.
    ///
    /// # Safety
    /// `b` is from [`Self::base`] and `o` at most the sum of the strides (base checked that
    /// `b` plus that sum is in the data).
    #[inline(always)]
    unsafe fn get(&self, b: usize, o: usize) -> f32 {
        debug_assert!(o <= self.stride.iter().sum::<usize>());
        *self.data.get_unchecked(b + o)
    }
    /// Trilinear value at voxel coordinates `p` (clamped to the grid; NaN reads as 0).
    #[inline(always)]
    pub fn at(&self, p: [f32; 3]) -> f32 {
        // Cell index and fraction along axis `a`.
        let axis = |a: usize| -> (usize, f32) {
            // Written as comparisons (a NaN fails the first), so that `c` lies in [0, hi].
            let c = if p[a] > 0.0 { p[a] } else { 0.0 };
            let c = if c < self.hi[a] { c } else { self.hi[a] };
            // SAFETY: `c` is finite and in [0, hi], hi ≤ 2^30 ([`MAX_AXIS`]), so its
            // truncation fits an i32; it is floor as c ≥ 0. (The saturating conversion's
            // checks, and usize's unsigned conversions, were a good part of a sample.)
            let k = unsafe { c.to_int_unchecked::<i32>() }.min(self.cell[a]);
            (k as usize, c - k as f32)
        };
        let (ix, fx) = axis(0);
        let (iy, fy) = axis(1);
        let (iz, fz) = axis(2);
        let b = self.base([ix, iy, iz]);
        let [sx, sy, sz] = self.stride;
        // SAFETY: b is a base and every offset below a sum of distinct strides.
        let g = |o: usize| unsafe { self.get(b, o) };
        let c00 = g(0) + (g(sx) - g(0)) * fx;
        let c10 = g(sy) + (g(sy + sx) - g(sy)) * fx;
        let c01 = g(sz) + (g(sz + sx) - g(sz)) * fx;
        let c11 = g(sz + sy) + (g(sz + sy + sx) - g(sz + sy)) * fx;
        let c0 = c00 + (c10 - c00) * fy;
        let c1 = c01 + (c11 - c01) * fy;
        c0 + (c1 - c0) * fz
    }
    /// The grid values at the corners of cell `c` (each index at most the last cell's),
    /// `c000, c100, c010, c001, c110, c101, c011, c111`.
    #[inline(always)]
    pub fn corners(&self, c: [usize; 3]) -> [f32; 8] {
        let b = self.base(c);
        let [sx, sy, sz] = self.stride;
        // SAFETY: b is a base and every offset below a sum of distinct strides.
        let g = |o: usize| unsafe { self.get(b, o) };
        [g(0), g(sx), g(sy), g(sz), g(sx + sy), g(sx + sz), g(sy + sz), g(sx + sy + sz)]
    }
    /// [`Self::corners`] and their smallest and largest value. Where x neighbours are
    /// adjacent, the corners are read as four x-neighbour pairs and their range taken four
    /// lanes at a time (SSE, every x86-64 has it).
    #[inline(always)]
    pub fn corners_range(&self, c: [usize; 3]) -> ([f32; 8], f32, f32) {
        #[cfg(target_arch = "x86_64")]
        if self.stride[0] == 1 {
            use std::arch::x86_64::*;
            let b = self.base(c);
            let [_, sy, sz] = self.stride;
            // SAFETY: b is a base: b + 1 + sy + sz is in the data (x stride 1), and every pair
            // below starts at most at b + sy + sz.
            unsafe {
                let p = self.data.as_ptr().add(b);
                let pair = |o: usize| _mm_castsi128_ps(_mm_loadl_epi64(p.add(o).cast()));
                // (c000 c100 c010 c110) and (c001 c101 c011 c111).
                let near = _mm_movelh_ps(pair(0), pair(sy));
                let far = _mm_movelh_ps(pair(sz), pair(sy + sz));
                let (lo4, hi4) = (_mm_min_ps(near, far), _mm_max_ps(near, far));
                let (lo2, hi2) = (_mm_min_ps(lo4, _mm_movehl_ps(lo4, lo4)), _mm_max_ps(hi4, _mm_movehl_ps(hi4, hi4)));
                let lo = _mm_cvtss_f32(_mm_min_ss(lo2, _mm_shuffle_ps::<1>(lo2, lo2)));
                let hi = _mm_cvtss_f32(_mm_max_ss(hi2, _mm_shuffle_ps::<1>(hi2, hi2)));
                let (mut a, mut f) = ([0f32; 4], [0f32; 4]);
                _mm_storeu_ps(a.as_mut_ptr(), near);
                _mm_storeu_ps(f.as_mut_ptr(), far);
                return ([a[0], a[1], a[2], f[0], a[3], f[1], f[2], f[3]], lo, hi);
            }
        }
        let k = self.corners(c);
        let (mut lo, mut hi) = (k[0], k[0]);
        for &v in &k[1..] {
            lo = if v < lo { v } else { lo };
            hi = if v > hi { v } else { hi };
        }
        (k, lo, hi)
    }
}

/// Chessboard distance from each block to the nearest "edge" block of its kind: one with a
/// neighbour (of its 26) of another kind (constant with another value, or not constant
/// where it is, or the other way round). Every block nearer than that is of the block's
/// kind, and so are its neighbours, so the whole cube of that radius is. Two raster passes
/// (forward, backward) over the 26 neighbours give the chessboard distance exactly: an edge
/// block of one kind is never passed through to reach a block of the other.
fn leap_radii(constant: &[bool], value: &[f32], blocks: [usize; 3]) -> Vec<u8> {
    let [bx, by, bz] = blocks;
    let flat = |x: usize, y: usize, z: usize| x + bx * (y + by * z);
    let mut d = vec![0u8; constant.len()];
    for z in 0..bz {
        for y in 0..by {
            for x in 0..bx {
                let k = flat(x, y, z);
                let mut edge = false;
                'n: for dz in z.saturating_sub(1)..=(z + 1).min(bz - 1) {
                    for dy in y.saturating_sub(1)..=(y + 1).min(by - 1) {
                        for dx in x.saturating_sub(1)..=(x + 1).min(bx - 1) {
                            let j = flat(dx, dy, dz);
                            if constant[j] != constant[k] || (constant[k] && value[j] != value[k]) {
                                edge = true;
                                break 'n;
                            }
                        }
                    }
                }
                d[k] = if edge { 0 } else { u8::MAX };
            }
        }
    }
    // Forward then backward: each pass takes 1 + the smallest of the neighbours already seen.
    for backward in [false, true] {
        for zi in 0..bz {
            let z = if backward { bz - 1 - zi } else { zi };
            for yi in 0..by {
                let y = if backward { by - 1 - yi } else { yi };
                for xi in 0..bx {
                    let x = if backward { bx - 1 - xi } else { xi };
                    let k = flat(x, y, z);
                    if d[k] == 0 {
                        continue;
                    }
                    let mut m = d[k];
                    for dz in -1i64..=1 {
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                // Neighbours earlier in this pass's raster order.
                                let earlier = (dz, dy, dx) < (0, 0, 0);
                                if earlier == backward || (dz, dy, dx) == (0, 0, 0) {
                                    continue;
                                }
                                let (nx, ny, nz) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                                if nx < 0 || ny < 0 || nz < 0 || nx >= bx as i64 || ny >= by as i64 || nz >= bz as i64 {
                                    continue;
                                }
                                m = m.min(d[flat(nx as usize, ny as usize, nz as usize)].saturating_add(1));
                            }
                        }
                    }
                    d[k] = m;
                }
            }
        }
    }
    d
}

impl BlockGrid {
    fn build(data: &[f32], dims: [usize; 3]) -> Self {
        let cells = |n: usize| (n.max(2) - 1).div_ceil(BLOCK_CELLS);
        let blocks = [cells(dims[0]), cells(dims[1]), cells(dims[2])];
        let nb = blocks[0] * blocks[1] * blocks[2];
        let mut min = vec![f32::INFINITY; nb];
        let mut max = vec![f32::NEG_INFINITY; nb];
        let [nx, ny, nz] = dims;
        // Each grid point belongs to every block whose closed cell box contains it.
        let owners = |i: usize, nbl: usize| {
            let b = i / BLOCK_CELLS;
            let lo = if i.is_multiple_of(BLOCK_CELLS) && b > 0 { b - 1 } else { b };
            (lo.min(nbl - 1), b.min(nbl - 1))
        };
        for z in 0..nz {
            let (bz0, bz1) = owners(z, blocks[2]);
            for y in 0..ny {
                let (by0, by1) = owners(y, blocks[1]);
                let row = &data[nx * (y + ny * z)..nx * (y + ny * z) + nx];
                for (x, &v) in row.iter().enumerate() {
                    let (bx0, bx1) = owners(x, blocks[0]);
                    for bz in bz0..=bz1 {
                        for by in by0..=by1 {
                            for bx in bx0..=bx1 {
                                let k = bx + blocks[0] * (by + blocks[1] * bz);
                                if v < min[k] {
                                    min[k] = v;
                                }
                                if v > max[k] {
                                    max[k] = v;
                                }
                            }
                        }
                    }
                }
            }
        }
        let constant: Vec<bool> = min.iter().zip(&max).map(|(a, b)| a == b).collect();
        let leap = leap_radii(&constant, &min, blocks);
        BlockGrid {
            blocks,
            constant,
            min,
            max,
            leap,
        }
    }
    /// Block index containing voxel coordinates `p`, clamped to the grid.
    #[inline]
    pub fn block_of(&self, p: [f32; 3]) -> [usize; 3] {
        let mut b = [0usize; 3];
        for a in 0..3 {
            let v = (p[a].max(0.0) * (1.0 / BLOCK_CELLS as f32)) as usize;
            b[a] = v.min(self.blocks[a] - 1);
        }
        b
    }
    #[inline]
    pub fn flat(&self, b: [usize; 3]) -> usize {
        b[0] + self.blocks[0] * (b[1] + self.blocks[1] * b[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_axis_beyond_the_supported_length_is_refused_before_any_data_is_read() {
        let e = Volume::new(Vec::new(), [MAX_AXIS + 1, 1, 1], [1.0; 3]).unwrap_err();
        assert!(e.to_string().contains("longer than"), "{e}");
        // The longest axis allowed gets past that check (to the data length's).
        let e = Volume::new(Vec::new(), [MAX_AXIS, 1, 1], [1.0; 3]).unwrap_err();
        assert!(e.to_string().contains("expected"), "{e}");
    }

    fn ramp(n: [usize; 3]) -> Volume {
        let mut d = Vec::new();
        for z in 0..n[2] {
            for y in 0..n[1] {
                for x in 0..n[0] {
                    d.push((x + 2 * y + 3 * z) as f32 / 100.0);
                }
            }
        }
        Volume::new(d, n, [1.0; 3]).unwrap()
    }

    #[test]
    fn trilinear_reproduces_linear_fields() {
        let v = ramp([5, 6, 7]);
        for p in [[0.0, 0.0, 0.0], [1.5, 2.25, 3.75], [4.0, 5.0, 6.0], [3.999, 0.5, 6.0]] {
            let e = (p[0] + 2.0 * p[1] + 3.0 * p[2]) / 100.0;
            assert!((v.sample(p) - e).abs() < 1e-5, "{p:?}");
        }
        // Clamped outside.
        assert!((v.sample([-1.0, 0.0, 0.0]) - 0.0).abs() < 1e-6);
    }

    #[test]
    fn corner_ranges_are_the_corners_and_their_extremes() {
        // x neighbours adjacent (the paired loads) and an axis of one point (the plain ones).
        let vary = |n: [usize; 3]| {
            let data = (0..n[0] * n[1] * n[2]).map(|i| ((i * 7919) % 101) as f32 / 100.0).collect();
            Volume::new(data, n, [1.0; 3]).unwrap()
        };
        for v in [vary([9, 7, 6]), vary([1, 8, 5])] {
            let sm = v.sampler();
            let nc = v.ncell();
            for z in 0..nc[2] {
                for y in 0..nc[1] {
                    for x in 0..nc[0] {
                        let k = sm.corners([x, y, z]);
                        let (r, lo, hi) = sm.corners_range([x, y, z]);
                        assert_eq!(r, k);
                        assert_eq!(lo, k.iter().cloned().fold(f32::INFINITY, f32::min));
                        assert_eq!(hi, k.iter().cloned().fold(f32::NEG_INFINITY, f32::max));
                    }
                }
            }
        }
    }

    #[test]
    fn block_grid_bounds_every_sample() {
        let v = ramp([19, 9, 17]);
        let g = v.grid();
        for z in 0..17 {
            for y in 0..9 {
                for x in 0..19 {
                    let val = v.at(x, y, z);
                    let k = g.flat(g.block_of([x as f32, y as f32, z as f32]));
                    assert!(g.min[k] <= val && val <= g.max[k]);
                }
            }
        }
        assert!(!g.constant.iter().any(|&c| c));
    }

    #[test]
    fn constant_blocks_are_found() {
        let mut d = vec![0.0f32; 20 * 20 * 20];
        d[19 + 20 * (19 + 20 * 19)] = 1.0;
        let v = Volume::new(d, [20, 20, 20], [1.0; 3]).unwrap();
        let g = v.grid();
        assert!(g.constant[0]);
        assert!(!g.constant[g.flat(g.block_of([19.0, 19.0, 19.0]))]);
    }

    #[test]
    fn leap_cubes_hold_one_kind_of_block_and_are_as_large_as_possible() {
        // Two constant half-spaces of different values, and a varying ball.
        let n = [61, 45, 53];
        let mut d = Vec::new();
        for z in 0..n[2] {
            for y in 0..n[1] {
                for x in 0..n[0] {
                    let r2 = (x as f32 - 40.0).powi(2) + (y as f32 - 20.0).powi(2) + (z as f32 - 30.0).powi(2);
                    d.push(if r2 < 64.0 {
                        r2 / 64.0
                    } else if z < 26 {
                        0.0
                    } else {
                        0.5
                    });
                }
            }
        }
        let v = Volume::new(d, n, [1.0; 3]).unwrap();
        let g = v.grid();
        let [bx, by, bz] = g.blocks;
        let cube_ok = |b: [usize; 3], r: usize| {
            let f = g.flat(b);
            (b[2].saturating_sub(r)..=(b[2] + r).min(bz - 1)).all(|z| {
                (b[1].saturating_sub(r)..=(b[1] + r).min(by - 1)).all(|y| {
                    (b[0].saturating_sub(r)..=(b[0] + r).min(bx - 1)).all(|x| {
                        let k = g.flat([x, y, z]);
                        g.constant[k] == g.constant[f] && (!g.constant[f] || g.min[k] == g.min[f])
                    })
                })
            })
        };
        let (mut most, mut most_varying) = (0, 0);
        for z in 0..bz {
            for y in 0..by {
                for x in 0..bx {
                    let b = [x, y, z];
                    let r = g.leap[g.flat(b)] as usize;
                    assert!(cube_ok(b, r), "block {b:?}: radius {r} is too large");
                    // One more would reach a different block, unless the cube already covers
                    // the grid (the clipped cube stops growing there).
                    let covers = (0..3).all(|a| b[a] <= r && b[a] + r >= g.blocks[a] - 1);
                    assert!(covers || !cube_ok(b, r + 1), "block {b:?}: radius {r} is too small");
                    if g.constant[g.flat(b)] {
                        most = most.max(r);
                    } else {
                        most_varying = most_varying.max(r);
                    }
                }
            }
        }
        assert!(most >= 2, "the test volume must allow leaps");
        assert!(most_varying >= 1, "the test volume must allow leaps over blocks that vary");
    }

    #[test]
    fn rejects_bad_input() {
        assert!(Volume::new(vec![0.0; 7], [2, 2, 2], [1.0; 3]).is_err());
        assert!(Volume::new(vec![f32::NAN; 8], [2, 2, 2], [1.0; 3]).is_err());
    }
}
