//! The trees handed to the GPU: one instance a tree, camera-relative, in lists that grow as
//! needed and are drawn nearest first where the early depth test pays.

use crate::scene::Tree;
use bytemuck::{Pod, Zeroable};

/// Per-instance data; keep in sync with `InstanceIn` in impostor.wgsl and `TreeInstanceIn`
/// in tree_mesh.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(super) struct TreeInstance {
    base: [f32; 3],
    height: f32,
    yaw: [f32; 2],
    /// Spacing to the neighbours (metres, < 0: none).
    spacing: f32,
    /// The ground's normal under the tree, x and y as WGSL's `pack2x16snorm` packs them (z is
    /// the rest of the unit length: trees stand on ground that faces up).
    ground: u32,
}

/// Instances of one species for one pipeline.
pub(super) struct InstanceList {
    pub(super) buffer: wgpu::Buffer,
    pub(super) count: u32,
}

impl InstanceList {
    pub(super) fn new(device: &wgpu::Device, capacity: usize) -> Self {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tree instances"),
            size: (capacity.max(1) * std::mem::size_of::<TreeInstance>()) as u64,
            // Storage too: the billboards' deferred light reads them by the instance it drew.
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        InstanceList { buffer, count: 0 }
    }

    /// Uploads `list`, growing the buffer to the next power of two when it is too small.
    pub(super) fn upload(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, list: &[TreeInstance]) {
        let bytes: &[u8] = bytemuck::cast_slice(list);
        if bytes.len() as u64 > self.buffer.size() {
            *self = InstanceList::new(device, list.len().next_power_of_two());
        }
        queue.write_buffer(&self.buffer, 0, bytes);
        self.count = list.len() as u32;
    }

    /// Uploads the instances of `keyed` in increasing order of their keys (nearest first, for
    /// the early depth test).
    pub(super) fn upload_sorted(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, keyed: &mut [(f64, TreeInstance)]) {
        keyed.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let list: Vec<TreeInstance> = keyed.iter().map(|(_, t)| *t).collect();
        self.upload(device, queue, &list);
    }
}

impl TreeInstance {
    /// Tree `t` for a camera at world `eye`.
    pub(super) fn of(t: &Tree, eye: glam::DVec3) -> Self {
        let yaw = t.yaw_deg.to_radians();
        TreeInstance {
            base: (t.base - eye).as_vec3().to_array(),
            height: t.height as f32,
            yaw: [yaw.cos() as f32, yaw.sin() as f32],
            spacing: t.spacing_m as f32,
            ground: pack_normal_xy(t.ground_normal),
        }
    }

    /// A tree no pixel shows: a metre tall, a kilometre behind a camera looking along unit
    /// `forward`, so that the clipper drops every triangle of its proxy. A pipeline's first
    /// draw of it makes llvmpipe compile the pipeline's shaders for the state bound, as the
    /// first real tree would (`ForestPass::warm_up`).
    pub(super) fn behind(forward: glam::DVec3) -> Self {
        TreeInstance { base: (-1000.0 * forward).as_vec3().to_array(), height: 1.0, yaw: [1.0, 0.0], spacing: -1.0, ground: 0 }
    }
}

/// x and y of unit `n` as two 16-bit signed normalised halves, x low, as WGSL's
/// `pack2x16snorm` packs them (`unpack_ground` in frame.inc.wgsl undoes it).
fn pack_normal_xy(n: glam::DVec3) -> u32 {
    let half = |v: f64| u32::from((v.clamp(-1.0, 1.0) * 32767.0).round() as i16 as u16);
    half(n.x) | half(n.y) << 16
}

const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 5] = wgpu::vertex_attr_array![5 => Float32x3, 6 => Float32, 7 => Float32x2, 8 => Float32, 9 => Uint32];

pub(super) fn instance_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<TreeInstance>() as u64,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes: &INSTANCE_ATTRIBUTES,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ground_normal_packs_as_wgsl_pack2x16snorm_does() {
        // pack2x16snorm: round(clamp(e, -1, 1) · 32767) as a 16-bit two's complement, x low.
        let n = glam::DVec3::new(0.6, -0.48, 0.64);
        let packed = pack_normal_xy(n);
        assert_eq!(packed & 0xffff, 19660, "0.6 · 32767 = 19660.2");
        assert_eq!(packed >> 16, (65536 - 15728) as u32, "-0.48 · 32767 = -15728.2");
        let unpack = |half: u32| f64::from(half as u16 as i16) / 32767.0;
        let (x, y) = (unpack(packed & 0xffff), unpack(packed >> 16));
        // z as `unpack_ground` finds it from x and y.
        let z = (1.0 - x * x - y * y).sqrt();
        assert!((x - n.x).abs() < 2e-5 && (y - n.y).abs() < 2e-5 && (z - n.z).abs() < 5e-5, "({x}, {y}, {z})");
        assert_eq!(pack_normal_xy(glam::DVec3::Z), 0, "flat ground packs to zero");
    }
}
