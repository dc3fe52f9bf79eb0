//! The forest pass: every tree drawn instanced per species, either as its mesh (geometry) or
//! as a light field impostor reconstructed per pixel (billboard, iterative, raycast, hybrid).
//! Pipelines are made on demand, one per mode, looked up by mode.

use super::{shaders, DEPTH_FORMAT};
use crate::lightfield::bake::{model_bind_group_layout, vertex_layout, ModelBuffers};
use crate::lightfield::{textures, LightFieldBake, LightFieldTextures};
use crate::render::FrameInput;
use crate::scenario::{ImpostorParams, TreeMode};
use crate::scene::{Scene, Tree};
use crate::terrain::Frustum;
use bytemuck::{Pod, Zeroable};
use std::collections::HashMap;
use wgpu::util::DeviceExt;

/// Per-instance data; keep in sync with `InstanceIn` in impostor.wgsl and `TreeInstanceIn`
/// in tree_mesh.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct TreeInstance {
    base: [f32; 3],
    height: f32,
    yaw: [f32; 2],
}

/// Keep in sync with `Species` in impostor.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct SpeciesUniforms {
    sphere: [f32; 4],
    counts: [u32; 4],
    params: [f32; 4],
}

const INSTANCE_ATTRIBUTES: [wgpu::VertexAttribute; 3] = wgpu::vertex_attr_array![5 => Float32x3, 6 => Float32, 7 => Float32x2];

fn instance_layout() -> wgpu::VertexBufferLayout<'static> {
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<TreeInstance>() as u64,
        step_mode: wgpu::VertexStepMode::Instance,
        attributes: &INSTANCE_ATTRIBUTES,
    }
}

struct SpeciesGpu {
    model: ModelBuffers,
    /// The model's bounding sphere (computed once: it walks every vertex).
    bounds: crate::forest::Bounds,
    lightfield: Option<(LightFieldTextures, LightFieldBake)>,
    uniforms: wgpu::Buffer,
    uniform_group: wgpu::BindGroup,
    instances: wgpu::Buffer,
    drawn: u32,
}

/// Forest pipelines and per-species resources.
pub struct ForestPass {
    frame_layout: wgpu::BindGroupLayout,
    model_layout: wgpu::BindGroupLayout,
    lightfield_layout: wgpu::BindGroupLayout,
    species_layout: wgpu::BindGroupLayout,
    format: wgpu::TextureFormat,
    pipelines: HashMap<TreeMode, wgpu::RenderPipeline>,
    species: Vec<SpeciesGpu>,
    mode: TreeMode,
}

impl ForestPass {
    /// Uploads the scene's species (meshes, and the light fields given, one per species in
    /// order) and builds the pipeline of `mode`.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame_layout: &wgpu::BindGroupLayout,
        format: wgpu::TextureFormat,
        scene: &Scene,
        lightfields: &[LightFieldBake],
    ) -> Self {
        let model_layout = model_bind_group_layout(device);
        let lightfield_layout = textures::bind_group_layout(device);
        let species_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("species"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let species = scene
            .species
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let count = scene.trees.iter().filter(|t| t.species == k).count().max(1);
                let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("species uniforms"),
                    size: std::mem::size_of::<SpeciesUniforms>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let uniform_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("species"),
                    layout: &species_layout,
                    entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() }],
                });
                SpeciesGpu {
                    model: ModelBuffers::new(device, queue, &model_layout, &s.model),
                    bounds: s.model.bounds(),
                    lightfield: lightfields.get(k).map(|b| (LightFieldTextures::new(device, queue, &lightfield_layout, b), b.clone())),
                    uniforms,
                    uniform_group,
                    instances: device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("tree instances"),
                        contents: &vec![0u8; count * std::mem::size_of::<TreeInstance>()],
                        usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                    }),
                    drawn: 0,
                }
            })
            .collect();
        let mut pass = ForestPass {
            frame_layout: frame_layout.clone(),
            model_layout,
            lightfield_layout,
            species_layout,
            format,
            pipelines: HashMap::new(),
            species,
            mode: scene.render.trees,
        };
        pass.set_mode(device, scene.render.trees);
        pass
    }

    /// Switches how trees are drawn, building that mode's pipeline the first time. A species
    /// without a light field is drawn as geometry whatever the mode.
    pub fn set_mode(&mut self, device: &wgpu::Device, mode: TreeMode) {
        self.mode = mode;
        let needs_geometry = mode == TreeMode::Geometry || self.species.iter().any(|s| s.lightfield.is_none());
        for m in [mode, TreeMode::Geometry] {
            if (m != TreeMode::Geometry || needs_geometry) && !self.pipelines.contains_key(&m) {
                let pipeline = self.pipeline(device, m);
                self.pipelines.insert(m, pipeline);
            }
        }
    }


    fn pipeline(&self, device: &wgpu::Device, mode: TreeMode) -> wgpu::RenderPipeline {
        let geometry = mode == TreeMode::Geometry;
        let name = if geometry { "tree_mesh" } else { "impostor" };
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(name),
            source: wgpu::ShaderSource::Wgsl(shaders::source(name).into()),
        });
        let layouts: Vec<Option<&wgpu::BindGroupLayout>> = if geometry {
            vec![Some(&self.frame_layout), Some(&self.model_layout)]
        } else {
            vec![Some(&self.frame_layout), Some(&self.lightfield_layout), Some(&self.species_layout)]
        };
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some(name), bind_group_layouts: &layouts, immediate_size: 0 });
        let mode_constant = [("MODE", f64::from(match mode {
            TreeMode::Billboard => 1u32,
            TreeMode::Iterative => 2,
            TreeMode::Raycast => 3,
            TreeMode::Hybrid | TreeMode::Geometry => 4,
        }))];
        let options = wgpu::PipelineCompilationOptions { constants: if geometry { &[] } else { &mode_constant }, ..Default::default() };
        let vertex_buffers = if geometry { vec![Some(vertex_layout()), Some(instance_layout())] } else { vec![Some(instance_layout())] };
        let (vs, fs) = if geometry { ("vs_scene", "fs_scene") } else { ("vs_main", "fs_main") };
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(mode.name()),
            layout: Some(&layout),
            vertex: wgpu::VertexState { module: &module, entry_point: Some(vs), compilation_options: options.clone(), buffers: &vertex_buffers },
            // Impostors draw the far faces of their proxy cube, so the eye may be inside it.
            primitive: wgpu::PrimitiveState { cull_mode: if geometry { None } else { Some(wgpu::Face::Front) }, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Greater),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState { module: &module, entry_point: Some(fs), compilation_options: options, targets: &[Some(self.format.into())] }),
            multiview_mask: None,
            cache: None,
        })
    }

    /// Uploads this frame's visible trees (of `trees`) and the reconstruction parameters;
    /// returns the number of trees to draw. Instance buffers grow as needed.
    #[allow(clippy::too_many_arguments)]
    pub fn prepare<'t>(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        trees: impl Iterator<Item = &'t Tree>,
        input: &FrameInput,
        frustum: &Frustum,
        draw_distance: f64,
        params: &ImpostorParams,
        pixel_angle: f64,
    ) -> u64 {
        let eye = input.camera.position;
        let mut per_species: Vec<Vec<TreeInstance>> = vec![Vec::new(); self.species.len()];
        for t in trees {
            let bounds = self.species[t.species].bounds;
            let radius = f64::from(bounds.radius) * t.height;
            let centre = t.base + glam::DVec3::Z * (f64::from(bounds.center.z) * t.height) - eye;
            let near = centre.length() - radius;
            let r = glam::DVec3::splat(radius);
            if near > draw_distance || !frustum.intersects_box(centre - r, centre + r) {
                continue;
            }
            let yaw = t.yaw_deg.to_radians();
            let base = (t.base - eye).as_vec3();
            per_species[t.species].push(TreeInstance { base: base.to_array(), height: t.height as f32, yaw: [yaw.cos() as f32, yaw.sin() as f32] });
        }
        let mut drawn = 0;
        for (s, list) in self.species.iter_mut().zip(&per_species) {
            let bytes: &[u8] = bytemuck::cast_slice(list);
            if bytes.len() as u64 > s.instances.size() {
                s.instances = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("tree instances"),
                    size: (bytes.len() as u64).next_power_of_two(),
                    usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
            }
            queue.write_buffer(&s.instances, 0, bytes);
            s.drawn = list.len() as u32;
            drawn += u64::from(s.drawn);
            if let Some((_, bake)) = &s.lightfield {
                let b = bake.bounds;
                let u = SpeciesUniforms {
                    sphere: [b.center.x, b.center.y, b.center.z, b.radius],
                    counts: [bake.settings.layout.n, params.max_iterations, params.ray_steps, bake.settings.resolution],
                    params: [params.tolerance as f32, params.hybrid_threshold as f32, pixel_angle as f32, 0.0],
                };
                queue.write_buffer(&s.uniforms, 0, bytemuck::bytes_of(&u));
            }
        }
        drawn
    }

    /// Records the pass over the terrain's colour and depth.
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        color: &wgpu::TextureView,
        depth: &wgpu::TextureView,
        frame_bind_group: &wgpu::BindGroup,
        timestamp_writes: Option<wgpu::RenderPassTimestampWrites<'_>>,
    ) {
        let mut pass = super::begin_scene_pass(encoder, "forest", color, depth, wgpu::LoadOp::Load, timestamp_writes);
        pass.set_bind_group(0, frame_bind_group, &[]);
        for s in self.species.iter().filter(|s| s.drawn > 0) {
            match (&s.lightfield, self.mode) {
                (Some((textures, _)), mode) if mode != TreeMode::Geometry => {
                    pass.set_pipeline(&self.pipelines[&mode]);
                    pass.set_bind_group(1, &textures.bind_group, &[]);
                    pass.set_bind_group(2, &s.uniform_group, &[]);
                    pass.set_vertex_buffer(0, s.instances.slice(..));
                    pass.draw(0..36, 0..s.drawn);
                }
                _ => {
                    pass.set_pipeline(&self.pipelines[&TreeMode::Geometry]);
                    pass.set_bind_group(1, &s.model.bind_group, &[]);
                    pass.set_vertex_buffer(0, s.model.vertices.slice(..));
                    pass.set_vertex_buffer(1, s.instances.slice(..));
                    pass.set_index_buffer(s.model.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..s.model.index_count, 0, 0..s.drawn);
                }
            }
        }
    }
}
