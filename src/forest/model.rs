//! A tree model: triangles with albedo, optional alpha-tested texture and per-vertex
//! self-occlusion, normalised so that its base stands at the origin and its height is 1.

use bytemuck::{Pod, Zeroable};
use glam::Vec3;

/// A model vertex. Keep in sync with `ModelIn` in shaders/tree_mesh.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct TreeVertex {
    /// Position; z up, base at the origin, height 1.
    pub position: [f32; 3],
    /// Texture coordinates into the model's texture.
    pub uv: [f32; 2],
    /// Linear albedo (multiplied by the texture where `textured` is 1).
    pub albedo: [f32; 3],
    /// 1: sample the texture (its alpha cuts the surface out at 0.5); 0: plain albedo.
    pub textured: f32,
    /// Self-occlusion δ in [0, 1]: the fraction of the sky seen through the crown.
    pub occlusion: f32,
}

/// A tree's triangles and texture.
#[derive(Debug, Clone)]
pub struct TreeModel {
    /// Vertices.
    pub vertices: Vec<TreeVertex>,
    /// Triangle list.
    pub indices: Vec<u32>,
    /// RGBA texture (sRGB colour, straight alpha) for textured vertices; 1×1 white if none.
    pub texture: image::RgbaImage,
}

/// The bounding sphere the light field is baked in, in model units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Centre.
    pub center: Vec3,
    /// Radius (every vertex lies within it).
    pub radius: f32,
}

impl TreeModel {
    /// The sphere around the model's bounding box centre that holds every vertex.
    pub fn bounds(&self) -> Bounds {
        let (lo, hi) = self.vertices.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), v| {
            let p = Vec3::from(v.position);
            (lo.min(p), hi.max(p))
        });
        let center = if self.vertices.is_empty() { Vec3::ZERO } else { (lo + hi) * 0.5 };
        let radius = self.vertices.iter().map(|v| Vec3::from(v.position).distance(center)).fold(0.0f32, f32::max);
        Bounds { center, radius: radius.max(1e-6) }
    }

    /// Rescales positions so that the base (lowest point) is at z = 0, the height is 1 and the
    /// footprint is centred on the z axis.
    pub fn normalize(&mut self) {
        let (lo, hi) = self.vertices.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), v| {
            let p = Vec3::from(v.position);
            (lo.min(p), hi.max(p))
        });
        let height = (hi.z - lo.z).max(1e-6);
        let base = Vec3::new((lo.x + hi.x) * 0.5, (lo.y + hi.y) * 0.5, lo.z);
        for v in &mut self.vertices {
            v.position = ((Vec3::from(v.position) - base) / height).to_array();
        }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }
}

/// Accumulates triangles of a model under construction.
#[derive(Debug, Default)]
pub struct MeshBuilder {
    /// Vertices so far.
    pub vertices: Vec<TreeVertex>,
    /// Indices so far.
    pub indices: Vec<u32>,
}

impl MeshBuilder {
    /// Adds a vertex, returning its index.
    pub fn vertex(&mut self, p: Vec3, uv: [f32; 2], albedo: Vec3, textured: bool) -> u32 {
        self.vertices.push(TreeVertex {
            position: p.to_array(),
            uv,
            albedo: albedo.to_array(),
            textured: f32::from(u8::from(textured)),
            occlusion: 1.0,
        });
        (self.vertices.len() - 1) as u32
    }

    /// Adds a triangle.
    pub fn triangle(&mut self, a: u32, b: u32, c: u32) {
        self.indices.extend_from_slice(&[a, b, c]);
    }

    /// The model, with `texture`.
    pub fn finish(self, texture: image::RgbaImage) -> TreeModel {
        TreeModel { vertices: self.vertices, indices: self.indices, texture }
    }
}
