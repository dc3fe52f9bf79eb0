//! Terrain chunks and their level of detail, on the CPU.
//!
//! The heightmap is cut into square chunks of `chunk_cells` cells. Each level of detail `l`
//! draws a chunk with a grid of step 2^l cells; every chunk shares one index/vertex template
//! per level, and the GPU reads heights from a texture. Neighbours at different levels leave
//! cracks, closed by skirts: a strip along each chunk edge hanging down by the chunk's height
//! range, so no crack can show through.

use super::Heightmap;
use glam::{DMat4, DVec3, DVec4};

/// How the heightmap is divided into chunks, and each chunk's height bounds.
#[derive(Debug, Clone)]
pub struct ChunkLayout {
    /// Cells per chunk side (a power of two).
    pub chunk_cells: u32,
    /// Chunks east-west.
    pub chunks_x: u32,
    /// Chunks north-south.
    pub chunks_y: u32,
    /// (min, max) height of each chunk, row-major, south row first.
    bounds: Vec<(f32, f32)>,
}

/// One chunk to draw at one level of detail.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChunkDraw {
    /// Chunk column (east) and row (north).
    pub chunk: (u32, u32),
    /// Level of detail: grid step 2^lod cells.
    pub lod: u32,
    /// Distance from the eye to the chunk's bounding box, metres.
    pub distance_m: f64,
}

/// A vertex of a chunk template: cell offset within the chunk, and 1 for a skirt vertex.
pub type TemplateVertex = [u32; 3];

impl ChunkLayout {
    /// Divides `hm` into chunks of `chunk_cells` cells.
    pub fn new(hm: &Heightmap, chunk_cells: u32) -> Self {
        let cells = |samples: usize| ((samples - 1) as u32).div_ceil(chunk_cells).max(1);
        let (chunks_x, chunks_y) = (cells(hm.width), cells(hm.height));
        let c = chunk_cells as isize;
        let mut bounds = Vec::with_capacity((chunks_x * chunks_y) as usize);
        for cy in 0..chunks_y as isize {
            for cx in 0..chunks_x as isize {
                let mut b = (f32::MAX, f32::MIN);
                for j in cy * c..=(cy + 1) * c {
                    for i in cx * c..=(cx + 1) * c {
                        let h = hm.sample(i, j);
                        b = (b.0.min(h), b.1.max(h));
                    }
                }
                bounds.push(b);
            }
        }
        ChunkLayout { chunk_cells, chunks_x, chunks_y, bounds }
    }

    /// Number of levels of detail: steps 1, 2, 4 … chunk_cells.
    pub fn lod_count(&self) -> u32 {
        self.chunk_cells.trailing_zeros() + 1
    }

    /// Height bounds of a chunk.
    pub fn bounds(&self, cx: u32, cy: u32) -> (f32, f32) {
        self.bounds[(cy * self.chunks_x + cx) as usize]
    }

    /// Depth of a chunk's skirts: its height range plus a margin, enough to close any crack.
    pub fn skirt_depth(&self, cx: u32, cy: u32) -> f32 {
        let (lo, hi) = self.bounds(cx, cy);
        hi - lo + 1.0
    }

    /// World-space box of a chunk, skirts included.
    fn chunk_box(&self, hm: &Heightmap, cx: u32, cy: u32) -> (DVec3, DVec3) {
        let c = f64::from(self.chunk_cells);
        let size = hm.size();
        let lo_xy = hm.origin + glam::DVec2::new(f64::from(cx) * c * hm.spacing.x, f64::from(cy) * c * hm.spacing.y);
        let hi_xy = (lo_xy + c * hm.spacing).min(hm.origin + size);
        let (lo, hi) = self.bounds(cx, cy);
        let skirt = f64::from(self.skirt_depth(cx, cy));
        (DVec3::new(lo_xy.x, lo_xy.y, f64::from(lo) - skirt), DVec3::new(hi_xy.x, hi_xy.y, f64::from(hi)))
    }

    /// The chunks to draw from `eye` with frustum `frustum` (camera-relative), each at the
    /// level of detail its distance asks for: full detail within `lod_distance`, one level
    /// coarser at each doubling of it. Chunks beyond `draw_distance` are dropped.
    pub fn select(
        &self,
        hm: &Heightmap,
        eye: DVec3,
        frustum: &Frustum,
        draw_distance: f64,
        lod_distance: f64,
    ) -> Vec<ChunkDraw> {
        let mut out = Vec::new();
        for cy in 0..self.chunks_y {
            for cx in 0..self.chunks_x {
                let (lo, hi) = self.chunk_box(hm, cx, cy);
                let d = eye.clamp(lo, hi).distance(eye);
                if d > draw_distance || !frustum.intersects_box(lo - eye, hi - eye) {
                    continue;
                }
                let level = (d.max(lod_distance) / lod_distance).log2().floor() as u32;
                out.push(ChunkDraw { chunk: (cx, cy), lod: level.min(self.lod_count() - 1), distance_m: d });
            }
        }
        out
    }

    /// Vertices and triangle indices of the template for level `lod`: an n×n grid of quads
    /// (n = chunk_cells / 2^lod) and a skirt along each of the four edges.
    pub fn template(&self, lod: u32) -> (Vec<TemplateVertex>, Vec<u32>) {
        let step = 1u32 << lod;
        let n = self.chunk_cells / step;
        let mut vertices = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                vertices.push([i * step, j * step, 0]);
            }
        }
        let grid = |i: u32, j: u32| j * (n + 1) + i;
        let mut indices = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (a, b, c, d) = (grid(i, j), grid(i + 1, j), grid(i + 1, j + 1), grid(i, j + 1));
                indices.extend_from_slice(&[a, b, c, a, c, d]);
            }
        }
        // Edges walked as sequences of grid vertices; each gets a row of skirt vertices below.
        let edges: [Vec<u32>; 4] = [
            (0..=n).map(|i| grid(i, 0)).collect(),
            (0..=n).map(|i| grid(i, n)).collect(),
            (0..=n).map(|j| grid(0, j)).collect(),
            (0..=n).map(|j| grid(n, j)).collect(),
        ];
        // Every triangle is counter-clockwise seen from outside the chunk: the grid from above,
        // each skirt from beyond its edge (the side from which a crack shows it), so the
        // terrain can cull back faces. Walked eastwards or northwards, the north and west skirts
        // wind (top0, top1, bot1) that way, the south and east ones the other way.
        for (k, edge) in edges.into_iter().enumerate() {
            let outward_reversed = k == 0 || k == 3;
            let base = vertices.len() as u32;
            for &v in &edge {
                let [i, j, _] = vertices[v as usize];
                vertices.push([i, j, 1]);
            }
            for k in 0..n {
                let (top0, top1) = (edge[k as usize], edge[k as usize + 1]);
                let (bot0, bot1) = (base + k, base + k + 1);
                if outward_reversed {
                    indices.extend_from_slice(&[top0, bot1, top1, top0, bot0, bot1]);
                } else {
                    indices.extend_from_slice(&[top0, top1, bot1, top0, bot1, bot0]);
                }
            }
        }
        (vertices, indices)
    }
}

/// A view frustum as six inward-facing planes (a·x + b·y + c·z + d ≥ 0 inside).
#[derive(Debug, Clone, Copy)]
pub struct Frustum {
    planes: [DVec4; 6],
}

impl Frustum {
    /// The frustum of a projection × view matrix with depth in [0, 1] (near at 0).
    pub fn from_view_proj(m: DMat4) -> Self {
        let (r0, r1, r2, r3) = (m.row(0), m.row(1), m.row(2), m.row(3));
        Frustum { planes: [r3 + r0, r3 - r0, r3 + r1, r3 - r1, r2, r3 - r2] }
    }

    /// Whether an axis-aligned box may be inside (conservative: never drops a visible box).
    pub fn intersects_box(&self, lo: DVec3, hi: DVec3) -> bool {
        self.planes.iter().all(|p| {
            let corner = DVec3::new(
                if p.x >= 0.0 { hi.x } else { lo.x },
                if p.y >= 0.0 { hi.y } else { lo.y },
                if p.z >= 0.0 { hi.z } else { lo.z },
            );
            p.truncate().dot(corner) + p.w >= 0.0
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    fn flat(w: usize, h: usize, spacing: f64) -> Heightmap {
        let size = DVec2::new((w - 1) as f64 * spacing, (h - 1) as f64 * spacing);
        Heightmap::from_rows_north_first(w, h, &vec![0.0; w * h], DVec2::ZERO, size)
    }

    fn frustum_looking_north(near: f64, far: f64) -> Frustum {
        let view = DMat4::look_to_rh(DVec3::ZERO, DVec3::Y, DVec3::Z);
        Frustum::from_view_proj(DMat4::perspective_rh(60f64.to_radians(), 1.0, near, far) * view)
    }

    #[test]
    fn layout_covers_the_grid() {
        let hm = flat(403, 344, 10.0);
        let layout = ChunkLayout::new(&hm, 32);
        assert_eq!((layout.chunks_x, layout.chunks_y), (13, 11));
        assert_eq!(layout.lod_count(), 6);
    }

    #[test]
    fn templates_have_grid_and_skirts() {
        let layout = ChunkLayout::new(&flat(33, 33, 1.0), 32);
        for lod in 0..layout.lod_count() {
            let n = 32 >> lod;
            let (v, i) = layout.template(lod);
            assert_eq!(v.len() as u32, (n + 1) * (n + 1) + 4 * (n + 1));
            assert_eq!(i.len() as u32, 6 * n * n + 4 * 6 * n);
            assert!(i.iter().all(|&k| (k as usize) < v.len()));
        }
    }

    #[test]
    fn every_template_triangle_faces_up_or_out_of_its_chunk() {
        let layout = ChunkLayout::new(&flat(33, 33, 1.0), 32);
        for lod in 0..layout.lod_count() {
            let (v, i) = layout.template(lod);
            // Skirt vertices hang one unit below their edge vertex.
            let at = |k: u32| {
                let [x, y, skirt] = v[k as usize];
                DVec3::new(f64::from(x), f64::from(y), -f64::from(skirt))
            };
            let centre = DVec3::new(16.0, 16.0, 0.0);
            for t in i.chunks_exact(3) {
                let (a, b, c) = (at(t[0]), at(t[1]), at(t[2]));
                let normal = (b - a).cross(c - a);
                let mid = (a + b + c) / 3.0;
                let outward = if normal.z.abs() > 1e-9 { DVec3::Z } else { (mid - centre).with_z(0.0) };
                assert!(normal.dot(outward) > 0.0, "lod {lod}: triangle {t:?} faces inwards or down");
            }
        }
    }

    #[test]
    fn near_chunks_are_detailed_far_chunks_coarse_and_behind_culled() {
        let hm = flat(257, 257, 100.0); // 25.6 km square, 8×8 chunks of 3.2 km
        let layout = ChunkLayout::new(&hm, 32);
        let eye = DVec3::new(12_800.0, 1_000.0, 100.0);
        let draws = layout.select(&hm, eye, &frustum_looking_north(1.0, 30_000.0), 30_000.0, 1_000.0);
        let lod_of = |cx, cy| draws.iter().find(|d| d.chunk == (cx, cy)).map(|d| d.lod);
        assert_eq!(lod_of(4, 0), Some(0), "the chunk under the camera");
        assert!(lod_of(4, 7).unwrap() >= 4, "a chunk 20 km ahead");
        let near = ChunkLayout::new(&hm, 32).select(&hm, DVec3::new(12_800.0, 12_800.0, 100.0), &frustum_looking_north(1.0, 30_000.0), 30_000.0, 1_000.0);
        assert!(near.iter().all(|d| d.chunk.1 >= 3), "chunks wholly behind the camera are culled");
    }

    #[test]
    fn draw_distance_drops_far_chunks() {
        let hm = flat(257, 257, 100.0);
        let layout = ChunkLayout::new(&hm, 32);
        let eye = DVec3::new(12_800.0, 0.0, 100.0);
        let draws = layout.select(&hm, eye, &frustum_looking_north(1.0, 30_000.0), 5_000.0, 1_000.0);
        assert!(draws.iter().all(|d| d.chunk.1 <= 1));
        assert!(!draws.is_empty());
    }
}
