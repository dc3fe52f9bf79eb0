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
    /// Spacing to the neighbours (metres, < 0: none) and the ground normal's z.
    stand: [f32; 2],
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
            stand: [t.spacing_m as f32, t.ground_normal_z as f32],
        }
    }

    /// A tree no pixel shows: a metre tall, a kilometre behind a camera looking along unit
    /// `forward`, so that the clipper drops every triangle of its proxy. A pipeline's first
    /// draw of it makes llvmpipe compile the pipeline's shaders for the state bound, as the
    /// first real tree would (`ForestPass::warm_up`).
    pub(super) fn behind(forward: glam::DVec3) -> Self {
        TreeInstance { base: (-1000.0 * forward).as_vec3().to_array(), height: 1.0, yaw: [1.0, 0.0], stand: [-1.0, 1.0] }
    }
}

const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 4] = wgpu::vertex_attr_array![5 => Float32x3, 6 => Float32, 7 => Float32x2, 8 => Float32x2];

pub(super) fn instance_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<TreeInstance>() as u64,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes: &INSTANCE_ATTRIBUTES,
    }
}
