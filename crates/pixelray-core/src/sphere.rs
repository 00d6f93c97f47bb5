//! Geodesic view spheres (seed chapter 5, Fig. 9).
//!
//! A platonic solid made of equilateral triangles (tetrahedron, octahedron, icosahedron) is
//! subdivided: each triangle splits into four at its edge midpoints, and new vertices are
//! projected radially onto the unit sphere. Vertex ids are stable and ordered coarse to fine:
//! the vertices of level `L` are exactly ids `0..count(L)`, so level `L` is a prefix of `L + 1`.
//! New vertices of a level are numbered in the order their edges are first met when walking the
//! faces of the previous level in order, edges (a,b), (b,c), (c,a).

use crate::geom::{angle, normalize, Vec3};
use crate::{Error, Result};
use std::collections::HashMap;

pub const MAX_LEVEL: u32 = 6;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BaseSolid {
    Tetrahedron,
    Octahedron,
    Icosahedron,
}

impl BaseSolid {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "tetrahedron" => Ok(Self::Tetrahedron),
            "octahedron" => Ok(Self::Octahedron),
            "icosahedron" => Ok(Self::Icosahedron),
            _ => Err(Error::InvalidParameter(format!(
                "unknown base solid '{name}' (expected tetrahedron, octahedron or icosahedron)"
            ))),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Tetrahedron => "tetrahedron",
            Self::Octahedron => "octahedron",
            Self::Icosahedron => "icosahedron",
        }
    }
    fn solid(self) -> (Vec<Vec3>, Vec<[usize; 3]>) {
        match self {
            Self::Tetrahedron => (
                vec![[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]],
                vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
            ),
            Self::Octahedron => (
                vec![
                    [1.0, 0.0, 0.0],
                    [-1.0, 0.0, 0.0],
                    [0.0, 1.0, 0.0],
                    [0.0, -1.0, 0.0],
                    [0.0, 0.0, 1.0],
                    [0.0, 0.0, -1.0],
                ],
                vec![
                    [0, 2, 4],
                    [2, 1, 4],
                    [1, 3, 4],
                    [3, 0, 4],
                    [2, 0, 5],
                    [1, 2, 5],
                    [3, 1, 5],
                    [0, 3, 5],
                ],
            ),
            Self::Icosahedron => {
                let p = (1.0 + 5f64.sqrt()) / 2.0;
                (
                    vec![
                        [-1.0, p, 0.0],
                        [1.0, p, 0.0],
                        [-1.0, -p, 0.0],
                        [1.0, -p, 0.0],
                        [0.0, -1.0, p],
                        [0.0, 1.0, p],
                        [0.0, -1.0, -p],
                        [0.0, 1.0, -p],
                        [p, 0.0, -1.0],
                        [p, 0.0, 1.0],
                        [-p, 0.0, -1.0],
                        [-p, 0.0, 1.0],
                    ],
                    vec![
                        [0, 11, 5],
                        [0, 5, 1],
                        [0, 1, 7],
                        [0, 7, 10],
                        [0, 10, 11],
                        [1, 5, 9],
                        [5, 11, 4],
                        [11, 10, 2],
                        [10, 7, 6],
                        [7, 1, 8],
                        [3, 9, 4],
                        [3, 4, 2],
                        [3, 2, 6],
                        [3, 6, 8],
                        [3, 8, 9],
                        [4, 9, 5],
                        [2, 4, 11],
                        [6, 2, 10],
                        [8, 6, 7],
                        [9, 8, 1],
                    ],
                )
            }
        }
    }
}

/// The geodesic sphere up to some level.
#[derive(Debug, Clone)]
pub struct ViewSphere {
    pub base: BaseSolid,
    /// Unit vertex positions, ids ordered coarse to fine.
    pub vertices: Vec<Vec3>,
    /// `level_counts[L]` = number of vertices of level `L` (a prefix of `vertices`).
    pub level_counts: Vec<usize>,
    /// The faces of each level (indices into `vertices`).
    faces: Vec<Vec<[usize; 3]>>,
}

impl ViewSphere {
    pub fn new(base: BaseSolid, level: u32) -> Result<Self> {
        if level > MAX_LEVEL {
            return Err(Error::InvalidParameter(format!(
                "geodesic level {level} is out of range 0..{MAX_LEVEL}"
            )));
        }
        let (v0, f0) = base.solid();
        let mut vertices: Vec<Vec3> = v0.into_iter().map(|v| normalize(v).unwrap()).collect();
        let mut faces = vec![f0];
        let mut level_counts = vec![vertices.len()];
        for _ in 0..level {
            let prev = faces.last().unwrap();
            let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
            let mut next = Vec::with_capacity(prev.len() * 4);
            for &[a, b, c] in prev {
                let mut m = |i: usize, j: usize, verts: &mut Vec<Vec3>| -> usize {
                    let key = (i.min(j), i.max(j));
                    *mid.entry(key).or_insert_with(|| {
                        let (p, q) = (verts[i], verts[j]);
                        verts.push(normalize([p[0] + q[0], p[1] + q[1], p[2] + q[2]]).unwrap());
                        verts.len() - 1
                    })
                };
                let ab = m(a, b, &mut vertices);
                let bc = m(b, c, &mut vertices);
                let ca = m(c, a, &mut vertices);
                next.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
            }
            faces.push(next);
            level_counts.push(vertices.len());
        }
        Ok(ViewSphere {
            base,
            vertices,
            level_counts,
            faces,
        })
    }
    pub fn level(&self) -> u32 {
        (self.level_counts.len() - 1) as u32
    }
    /// Level at which vertex `id` first appears.
    pub fn level_of(&self, id: usize) -> u32 {
        self.level_counts.iter().position(|&c| id < c).unwrap_or(self.level_counts.len()) as u32
    }
    /// The ids of the `k` vertices of `level` nearest to `dir` by angle (ties by id).
    pub fn nearest(&self, dir: Vec3, k: usize, level: u32) -> Result<Vec<(usize, f64)>> {
        let d = normalize(dir).ok_or_else(|| Error::InvalidParameter("direction has no length".into()))?;
        let n = *self
            .level_counts
            .get(level as usize)
            .ok_or_else(|| Error::InvalidParameter(format!("level {level} is finer than this sphere")))?;
        let mut all: Vec<(usize, f64)> = (0..n).map(|i| (i, angle(self.vertices[i], d))).collect();
        all.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        all.truncate(k);
        Ok(all)
    }
    /// Angular spacing of a level: (min, mean, max) edge angle in radians.
    pub fn spacing(&self, level: u32) -> Result<(f64, f64, f64)> {
        let f = self
            .faces
            .get(level as usize)
            .ok_or_else(|| Error::InvalidParameter(format!("level {level} is finer than this sphere")))?;
        let (mut lo, mut sum, mut hi, mut n) = (f64::INFINITY, 0.0, 0.0f64, 0usize);
        for &[a, b, c] in f {
            for (i, j) in [(a, b), (b, c), (c, a)] {
                if i < j {
                    let t = angle(self.vertices[i], self.vertices[j]);
                    lo = lo.min(t);
                    hi = hi.max(t);
                    sum += t;
                    n += 1;
                }
            }
        }
        Ok((lo, sum / n as f64, hi))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vertex_counts_follow_euler() {
        // V_L = 2 + (V_0 - 2) * 4^L for subdivided triangle meshes of the sphere.
        for (base, v0) in [
            (BaseSolid::Tetrahedron, 4usize),
            (BaseSolid::Octahedron, 6),
            (BaseSolid::Icosahedron, 12),
        ] {
            let s = ViewSphere::new(base, 4).unwrap();
            for l in 0..=4u32 {
                assert_eq!(s.level_counts[l as usize], 2 + (v0 - 2) * 4usize.pow(l), "{base:?} {l}");
            }
        }
    }

    #[test]
    fn levels_are_prefixes() {
        let a = ViewSphere::new(BaseSolid::Icosahedron, 2).unwrap();
        let b = ViewSphere::new(BaseSolid::Icosahedron, 4).unwrap();
        assert_eq!(&a.vertices[..], &b.vertices[..a.vertices.len()]);
        assert_eq!(b.level_of(0), 0);
        assert_eq!(b.level_of(12), 1);
        assert_eq!(b.level_of(161), 2);
        assert_eq!(b.level_of(162), 3);
    }

    #[test]
    fn vertices_are_unit_and_distinct() {
        let s = ViewSphere::new(BaseSolid::Icosahedron, 3).unwrap();
        for (i, v) in s.vertices.iter().enumerate() {
            assert!((crate::geom::norm(*v) - 1.0).abs() < 1e-12);
            let (j, a) = s.nearest(*v, 2, 3).unwrap()[1];
            assert_ne!(i, j);
            assert!(a > 0.01);
        }
    }

    #[test]
    fn spacing_halves_per_level() {
        let s = ViewSphere::new(BaseSolid::Icosahedron, 5).unwrap();
        let (_, m0, _) = s.spacing(0).unwrap();
        assert!((m0.to_degrees() - 63.43).abs() < 0.1);
        for l in 1..=5 {
            let (_, a, _) = s.spacing(l - 1).unwrap();
            let (_, b, _) = s.spacing(l).unwrap();
            assert!(b < a * 0.6 && b > a * 0.4, "level {l}: {a} -> {b}");
        }
    }

    #[test]
    fn nearest_is_exact_on_vertices() {
        let s = ViewSphere::new(BaseSolid::Octahedron, 2).unwrap();
        let r = s.nearest([0.0, 0.0, 1.0], 3, 2).unwrap();
        assert_eq!(r[0].0, 4);
        assert!(r[0].1 < 1e-12);
        assert!(s.nearest([0.0; 3], 1, 0).is_err());
        assert!(ViewSphere::new(BaseSolid::Icosahedron, 7).is_err());
    }
}
