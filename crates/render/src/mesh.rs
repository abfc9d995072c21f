//! The curtain mesh of one animation frame, and the ray–mesh intersection of the accurate path.

use std::path::Path;

use glam::DVec3;
use lacelab_cloth::{AnimationCache, CacheFrame, CacheHeader};

use crate::error::RenderError;

/// One frame of the curtain: positions and unit normals per vertex (world frame), material
/// coordinates (m along the flat fabric: u across, v down the drop) from the grid indices, and
/// counter-clockwise triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct CurtainMesh {
    pub positions: Vec<DVec3>,
    pub normals: Vec<DVec3>,
    pub uvs: Vec<[f64; 2]>,
    pub triangles: Vec<[u32; 3]>,
}

/// Flat size of the fabric the cache's grid spans (the scene's `width_m`, `length_m`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FabricSize {
    pub width_m: f64,
    pub length_m: f64,
}

/// Checks that a cache's grid and triangles are consistent (vertex count = n_across·n_along,
/// every frame that long, every index in range).
pub fn check_cache(cache: &AnimationCache, file: &Path) -> Result<(), RenderError> {
    let bad = |reason: String| RenderError::Input {
        file: file.to_path_buf(),
        reason,
    };
    let h = &cache.header;
    let n = h.n_across as usize * h.n_along as usize;
    if h.n_across < 2 || h.n_along < 2 {
        return Err(bad(format!(
            "grid {}×{} has fewer than 2 vertices a side",
            h.n_across, h.n_along
        )));
    }
    if cache.frames.is_empty() {
        return Err(bad("the cache has no frames".into()));
    }
    for (k, f) in cache.frames.iter().enumerate() {
        if f.positions.len() != n || f.normals.len() != n {
            return Err(bad(format!(
                "frame {k} has {} vertices but the grid {}×{} needs {n}",
                f.positions.len(),
                h.n_across,
                h.n_along
            )));
        }
        if f.positions
            .iter()
            .chain(&f.normals)
            .flatten()
            .any(|v| !v.is_finite())
        {
            return Err(bad(format!(
                "frame {k} has a non-finite position or normal"
            )));
        }
    }
    if let Some((t, v)) = h
        .triangles
        .iter()
        .enumerate()
        .find_map(|(t, tri)| tri.iter().find(|&&v| v as usize >= n).map(|&v| (t, v)))
    {
        return Err(bad(format!(
            "triangle {t} names vertex {v}, past the grid's {n} vertices"
        )));
    }
    Ok(())
}

impl CurtainMesh {
    /// The mesh of one cache frame (call [`check_cache`] first).
    pub fn from_cache_frame(header: &CacheHeader, frame: &CacheFrame, size: FabricSize) -> Self {
        let (na, nl) = (header.n_across as usize, header.n_along as usize);
        let to = |p: &[f32; 3]| DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        let uvs = (0..na * nl)
            .map(|k| {
                let (col, row) = (k % na, k / na);
                [
                    col as f64 / (na - 1) as f64 * size.width_m,
                    row as f64 / (nl - 1) as f64 * size.length_m,
                ]
            })
            .collect();
        Self {
            positions: frame.positions.iter().map(to).collect(),
            normals: frame
                .normals
                .iter()
                .map(|n| to(n).try_normalize().unwrap_or(DVec3::Z))
                .collect(),
            uvs,
            triangles: header.triangles.clone(),
        }
    }

    /// A flat rectangular patch in the plane z = `z`, centred at (cx, cy), facing +z, with
    /// `n × n` quads (tests and the ground-truth check).
    pub fn flat_patch(cx: f64, cy: f64, z: f64, width: f64, height: f64, n: usize) -> Self {
        let n = n.max(1);
        let mut positions = Vec::new();
        let mut uvs = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                positions.push(DVec3::new(
                    cx + (u - 0.5) * width,
                    cy + (0.5 - v) * height,
                    z,
                ));
                uvs.push([u * width, v * height]);
            }
        }
        let mut triangles = Vec::new();
        let w = (n + 1) as u32;
        for j in 0..n as u32 {
            for i in 0..n as u32 {
                let a = j * w + i;
                // Counter-clockwise seen from +z (rows go down).
                triangles.push([a, a + w, a + 1]);
                triangles.push([a + 1, a + w, a + w + 1]);
            }
        }
        Self {
            normals: vec![DVec3::Z; positions.len()],
            positions,
            uvs,
            triangles,
        }
    }
}

/// A hit on the mesh.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub t: f64,
    pub triangle: u32,
    /// Barycentric weights of the triangle's second and third vertices.
    pub b1: f64,
    pub b2: f64,
}

#[derive(Debug, Clone)]
struct Node {
    min: DVec3,
    max: DVec3,
    /// Leaf: first triangle index in `order` and count; inner: right child index, count 0 (the
    /// left child is the next node: nodes are stored depth-first).
    start: u32,
    count: u32,
}

/// A bounding-volume hierarchy over the triangles (median split on the longest axis).
#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
}

const LEAF_SIZE: usize = 4;

impl Bvh {
    pub fn build(mesh: &CurtainMesh) -> Self {
        let centroids: Vec<DVec3> = mesh
            .triangles
            .iter()
            .map(|t| {
                (mesh.positions[t[0] as usize]
                    + mesh.positions[t[1] as usize]
                    + mesh.positions[t[2] as usize])
                    / 3.0
            })
            .collect();
        let mut order: Vec<u32> = (0..mesh.triangles.len() as u32).collect();
        let mut nodes = Vec::new();
        fn bounds(mesh: &CurtainMesh, tris: &[u32]) -> (DVec3, DVec3) {
            let mut lo = DVec3::splat(f64::INFINITY);
            let mut hi = DVec3::splat(f64::NEG_INFINITY);
            for &t in tris {
                for &v in &mesh.triangles[t as usize] {
                    let p = mesh.positions[v as usize];
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
            (lo, hi)
        }
        fn build_node(
            mesh: &CurtainMesh,
            centroids: &[DVec3],
            order: &mut [u32],
            offset: usize,
            nodes: &mut Vec<Node>,
        ) -> usize {
            let (min, max) = bounds(mesh, order);
            let index = nodes.len();
            nodes.push(Node {
                min,
                max,
                start: offset as u32,
                count: order.len() as u32,
            });
            if order.len() <= LEAF_SIZE {
                return index;
            }
            let extent = max - min;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let mid = order.len() / 2;
            order.select_nth_unstable_by(mid, |a, b| {
                centroids[*a as usize][axis].total_cmp(&centroids[*b as usize][axis])
            });
            let (left, right) = order.split_at_mut(mid);
            build_node(mesh, centroids, left, offset, nodes);
            let r = build_node(mesh, centroids, right, offset + mid, nodes);
            nodes[index].start = r as u32;
            nodes[index].count = 0;
            index
        }
        if !order.is_empty() {
            build_node(mesh, &centroids, &mut order, 0, &mut nodes);
        }
        Self { nodes, order }
    }

    /// Nearest hit with t in (t_min, t_max), both faces.
    pub fn intersect(
        &self,
        mesh: &CurtainMesh,
        origin: DVec3,
        dir: DVec3,
        t_min: f64,
        t_max: f64,
    ) -> Option<Hit> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = DVec3::ONE / dir;
        let mut best: Option<Hit> = None;
        let mut t_best = t_max;
        let mut stack = [0usize; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let index = stack[top];
            let node = &self.nodes[index];
            // Slab test.
            let t0 = (node.min - origin) * inv;
            let t1 = (node.max - origin) * inv;
            let near = t0.min(t1).max_element().max(t_min);
            let far = t0.max(t1).min_element().min(t_best);
            if near > far {
                continue;
            }
            if node.count > 0 {
                for &t in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let tri = mesh.triangles[t as usize];
                    let (a, b, c) = (
                        mesh.positions[tri[0] as usize],
                        mesh.positions[tri[1] as usize],
                        mesh.positions[tri[2] as usize],
                    );
                    if let Some((tt, b1, b2)) = ray_triangle(origin, dir, a, b, c)
                        && tt > t_min
                        && tt < t_best
                    {
                        t_best = tt;
                        best = Some(Hit {
                            t: tt,
                            triangle: t,
                            b1,
                            b2,
                        });
                    }
                }
            } else if top + 2 <= stack.len() {
                stack[top] = node.start as usize;
                stack[top + 1] = index + 1;
                top += 2;
            }
        }
        best
    }
}

/// Möller–Trumbore; both faces; returns (t, b1, b2).
fn ray_triangle(o: DVec3, d: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<(f64, f64, f64)> {
    let e1 = b - a;
    let e2 = c - a;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-14 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some((e2.dot(q) * inv, u, v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bvh_finds_the_same_nearest_hit_as_brute_force() {
        // A wavy sheet with folds in front of each other.
        let mut mesh = CurtainMesh::flat_patch(0.0, 1.0, 0.0, 2.0, 2.0, 24);
        for p in &mut mesh.positions {
            p.z = 0.15 * (p.x * 9.0).sin();
        }
        let bvh = Bvh::build(&mesh);
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut hits = 0;
        for _ in 0..2000 {
            let o = DVec3::new(rnd() * 3.0 - 1.5, rnd() * 3.0 - 0.5, 2.0);
            let d = (DVec3::new(rnd() * 2.0 - 1.0, rnd() * 2.0, 0.0) - o).normalize();
            let fast = bvh.intersect(&mesh, o, d, 1e-9, f64::INFINITY);
            let mut slow: Option<f64> = None;
            for t in &mesh.triangles {
                let (a, b, c) = (
                    mesh.positions[t[0] as usize],
                    mesh.positions[t[1] as usize],
                    mesh.positions[t[2] as usize],
                );
                if let Some((tt, _, _)) = ray_triangle(o, d, a, b, c)
                    && tt > 1e-9
                    && slow.is_none_or(|s| tt < s)
                {
                    slow = Some(tt);
                }
            }
            match (fast, slow) {
                (Some(f), Some(s)) => {
                    hits += 1;
                    assert!((f.t - s).abs() < 1e-9)
                }
                (None, None) => {}
                (f, s) => panic!("bvh {f:?} vs brute force {s:?}"),
            }
        }
        assert!(
            hits > 500,
            "only {hits} rays hit: the test would be vacuous"
        );
    }
}
