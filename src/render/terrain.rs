//! The terrain pass: heightmap textures, one template mesh per level of detail, and the chunks
//! of the frame drawn instanced, each at its level.

use super::canopy::CanopyLayer;
use super::terrain_pipelines::TerrainPipelines;
use super::{shaders::ShaderSet, uniforms, FrameInput};
use crate::scenario::RenderDesc;
use crate::terrain::{Frustum, Terrain};
use bytemuck::{Pod, Zeroable};
use glam::DVec2;
use wgpu::util::DeviceExt;

/// Keep in sync with `TerrainParams` in shaders/terrain.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct TerrainUniforms {
    spacing: [f32; 2],
    grid_size: [u32; 2],
    height_min: f32,
    height_inv_range: f32,
    /// This frame's camera less the heightmap's south-west corner, metres.
    camera_on_grid: [f32; 2],
}

/// Per-instance data of one chunk; matches `TerrainIn` locations 1–3.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(super) struct ChunkInstance {
    rel_origin: [f32; 2],
    cell_origin: [u32; 2],
    skirt_depth: f32,
}

struct LodMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    index_count: u32,
}

/// Terrain pipeline and GPU resources.
pub struct TerrainPass {
    pipelines: TerrainPipelines,
    /// The terrain's own bind group layout, for rebuilding the pipelines.
    layout: wgpu::BindGroupLayout,
    bind_group: wgpu::BindGroup,
    /// The host's device (a shared handle), for the bind group of each depth target it hands in.
    device: wgpu::Device,
    /// The layout of the shading pass's view of the scene's depth.
    depth_layout: wgpu::BindGroupLayout,
    /// The host's depth target last shaded from, and its bind group (made again when the host
    /// hands in another).
    depth_group: Option<(wgpu::TextureView, wgpu::BindGroup)>,
    /// Whether the terrain holds water, which the shading pipeline then compiles in.
    water: bool,
    params: wgpu::Buffer,
    params_data: TerrainUniforms,
    /// The heightmap's south-west corner, metres.
    grid_origin: DVec2,
    lods: Vec<LodMesh>,
    /// The chunks the camera sees this frame.
    view: ChunkSet,
    /// The chunks each shadow cascade's map covers, as of its last drawing.
    shadow: [ChunkSet; super::shadow::CASCADES],
    /// Bytes of the height, normal and coverage textures.
    texture_bytes: u64,
    /// The far forest drawn on the ground beyond the impostors.
    canopy: CanopyLayer,
}

/// A set of chunks to draw: their instances and each level's range of them.
struct ChunkSet {
    instances: wgpu::Buffer,
    draws: Vec<(u32, std::ops::Range<u32>)>,
}

impl ChunkSet {
    fn new(device: &wgpu::Device, terrain: &Terrain) -> Self {
        let chunk_count = u64::from(terrain.chunks.chunks_x * terrain.chunks.chunks_y);
        let instances = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("terrain chunk instances"),
            size: chunk_count * std::mem::size_of::<ChunkInstance>() as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ChunkSet { instances, draws: Vec::new() }
    }

    /// Uploads the chunks `frustum` (camera-relative) holds, seen from `input`'s camera: one
    /// draw per level, levels near to far, and each level's chunks front to back, so that the
    /// nearer ground hides the farther before it is shaded (early depth test).
    fn upload(&mut self, queue: &wgpu::Queue, terrain: &Terrain, input: &FrameInput, frustum: &Frustum, settings: &RenderDesc, lods: &[LodMesh]) -> TerrainStats {
        let hm = &terrain.heightmap;
        let eye = input.camera.position;
        let mut selected = terrain.chunks.select(hm, eye, frustum, settings.draw_distance_m, settings.lod_distance_m);
        selected.sort_by(|a, b| a.lod.cmp(&b.lod).then(a.distance_m.total_cmp(&b.distance_m)));
        let cells = terrain.chunks.chunk_cells;
        let instances: Vec<ChunkInstance> = selected
            .iter()
            .map(|d| {
                let cell = (d.chunk.0 * cells, d.chunk.1 * cells);
                // f64 subtraction first: only the small camera-relative offset reaches f32.
                let corner = hm.origin + DVec2::new(f64::from(cell.0), f64::from(cell.1)) * hm.spacing;
                let rel = corner - eye.truncate();
                ChunkInstance {
                    rel_origin: rel.as_vec2().to_array(),
                    cell_origin: [cell.0, cell.1],
                    skirt_depth: terrain.chunks.skirt_depth(d.chunk.0, d.chunk.1),
                }
            })
            .collect();
        queue.write_buffer(&self.instances, 0, bytemuck::cast_slice(&instances));
        self.draws.clear();
        let mut stats = TerrainStats { chunks: selected.len() as u32, triangles: 0 };
        let mut start = 0usize;
        while start < selected.len() {
            let lod = selected[start].lod;
            let end = start + selected[start..].iter().take_while(|d| d.lod == lod).count();
            self.draws.push((lod, start as u32..end as u32));
            stats.triangles += u64::from(lods[lod as usize].index_count / 3) * (end - start) as u64;
            start = end;
        }
        stats
    }
}

/// What the terrain pass drew in a frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TerrainStats {
    /// Chunks drawn.
    pub chunks: u32,
    /// Triangles submitted, skirts included.
    pub triangles: u64,
}

impl TerrainPass {
    /// Uploads `terrain` (heights, normals, templates) and builds the pipeline. `height_range`
    /// is the scenario's (min, max), which the shading maps to relative altitude; `canopy` is
    /// the far forest on it.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame_layout: &wgpu::BindGroupLayout,
        format: wgpu::TextureFormat,
        terrain: &Terrain,
        height_range: (f64, f64),
        shaders: &ShaderSet,
        canopy: CanopyLayer,
    ) -> Self {
        let hm = &terrain.heightmap;
        let size = wgpu::Extent3d { width: hm.width as u32, height: hm.height as u32, depth_or_array_layers: 1 };
        let mut texture_bytes = 0;
        let mut texture = |label, format, data: &[u8], bytes_per_texel: u32| {
            let t = device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            queue.write_texture(
                t.as_image_copy(),
                data,
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(size.width * bytes_per_texel), rows_per_image: None },
                size,
            );
            texture_bytes += crate::gpu::texture_bytes(&t);
            t.create_view(&Default::default())
        };
        let heights = texture("terrain heights", wgpu::TextureFormat::R32Float, bytemuck::cast_slice(&hm.heights), 4);
        let snorm = |v: f32| (v.clamp(-1.0, 1.0) * 127.0).round() as i8;
        // w: 1 for water samples (terrain.sea_level_m), filtered by the sampler into the shore.
        let water = hm.has_water();
        let normal_texels: Vec<i8> = hm.normals().iter().enumerate().flat_map(|(k, n)| [snorm(n.x), snorm(n.y), snorm(n.z), if hm.is_water_sample(k) { 127 } else { 0 }]).collect();
        let normals = texture("terrain normals", wgpu::TextureFormat::Rgba8Snorm, bytemuck::cast_slice(&normal_texels), 4);
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("terrain normals"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let range = height_range.1 - height_range.0;
        let params = TerrainUniforms {
            spacing: hm.spacing.as_vec2().to_array(),
            grid_size: [hm.width as u32, hm.height as u32],
            height_min: height_range.0 as f32,
            height_inv_range: if range > 1e-6 { (1.0 / range) as f32 } else { 0.0 },
            camera_on_grid: [0.0; 2],
        };
        let params_data = params;
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("terrain params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
            ty,
            count: None,
        };
        let texture_ty = |filterable| wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("terrain"),
            entries: &[
                entry(0, wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None }),
                entry(1, texture_ty(false)),
                entry(2, texture_ty(true)),
                entry(3, wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering)),
                entry(4, texture_ty(true)),
                entry(5, wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering)),
                entry(6, wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None }),
                entry(7, wgpu::BindingType::Texture { sample_type: wgpu::TextureSampleType::Float { filterable: true }, view_dimension: wgpu::TextureViewDimension::D3, multisampled: false }),
            ],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("terrain"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&heights) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&normals) },
                wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::Sampler(&sampler) },
                wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::TextureView(&canopy.view) },
                wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::Sampler(&canopy.sampler) },
                wgpu::BindGroupEntry { binding: 6, resource: canopy.uniforms.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 7, resource: wgpu::BindingResource::TextureView(&canopy.crown.view) },
            ],
        });
        let lods = (0..terrain.chunks.lod_count())
            .map(|lod| {
                let (v, i) = terrain.chunks.template(lod);
                let buffer = |label, contents: &[u8], usage| {
                    device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
                };
                LodMesh {
                    vertices: buffer("terrain template vertices", bytemuck::cast_slice(&v), wgpu::BufferUsages::VERTEX),
                    indices: buffer("terrain template indices", bytemuck::cast_slice(&i), wgpu::BufferUsages::INDEX),
                    index_count: i.len() as u32,
                }
            })
            .collect();
        let depth_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("terrain scene depth"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Depth,
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let pipelines = TerrainPipelines::new(device, frame_layout, &layout, &depth_layout, format, shaders, canopy.drawn, water);
        let view = ChunkSet::new(device, terrain);
        let shadow = std::array::from_fn(|_| ChunkSet::new(device, terrain));
        texture_bytes += canopy.texture_bytes;
        TerrainPass {
            device: device.clone(),
            pipelines,
            layout,
            bind_group,
            depth_layout,
            depth_group: None,
            params,
            params_data,
            grid_origin: hm.origin,
            lods,
            view,
            shadow,
            texture_bytes,
            canopy,
            water,
        }
    }

    /// Whether the shading pipeline has the canopy layer and water compiled in.
    pub fn shading_features(&self) -> (bool, bool) {
        (self.canopy.drawn, self.water)
    }

    /// Bytes of the terrain's textures.
    pub fn texture_bytes(&self) -> u64 {
        self.texture_bytes
    }

    /// Builds the pipelines anew from `shaders`; returns the old ones, for
    /// [`TerrainPass::restore_pipelines`] (the host checks for errors around this).
    pub fn rebuild_pipelines(
        &mut self,
        device: &wgpu::Device,
        frame_layout: &wgpu::BindGroupLayout,
        format: wgpu::TextureFormat,
        shaders: &ShaderSet,
    ) -> TerrainPipelines {
        let new = TerrainPipelines::new(device, frame_layout, &self.layout, &self.depth_layout, format, shaders, self.canopy.drawn, self.water);
        std::mem::replace(&mut self.pipelines, new)
    }

    /// Puts back pipelines [`TerrainPass::rebuild_pipelines`] replaced.
    pub fn restore_pipelines(&mut self, old: TerrainPipelines) {
        self.pipelines = old;
    }

    /// Chooses this frame's chunks and their levels, and uploads their instances; the canopy
    /// layer fades in over `forest_fade` (from, to, metres), where the trees fade out.
    pub fn prepare(
        &mut self,
        queue: &wgpu::Queue,
        terrain: &Terrain,
        input: &FrameInput,
        settings: &RenderDesc,
        size: (u32, u32),
        forest_fade: (f64, f64),
    ) -> TerrainStats {
        let crown = super::crown_shade::CrownFrame {
            sun: input.sun.direction(),
            tau: settings.tree_light.tau,
            pixel_angle: 2.0 * (input.fov_y_deg.to_radians() * 0.5).tan() / f64::from(size.1.max(1)),
        };
        self.canopy.write_frame(queue, crown, forest_fade.0, forest_fade.1);
        // f64 subtraction first: the camera may be far from the origin.
        self.params_data.camera_on_grid = (input.camera.position.truncate() - self.grid_origin).as_vec2().to_array();
        queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&self.params_data));
        let aspect = f64::from(size.0) / f64::from(size.1);
        let frustum = Frustum::from_view_proj(uniforms::culling_view_proj(input, aspect, settings.draw_distance_m));
        self.view.upload(queue, terrain, input, &frustum, settings, &self.lods)
    }

    /// Chooses the chunks inside shadow cascade `cascade`'s volume, `sun_view_proj`
    /// (camera-relative, as the camera of `input` sees them), at the levels the camera draws.
    pub fn prepare_shadow(&mut self, queue: &wgpu::Queue, terrain: &Terrain, input: &FrameInput, settings: &RenderDesc, cascade: usize, sun_view_proj: glam::DMat4) {
        self.shadow[cascade].upload(queue, terrain, input, &Frustum::from_view_proj(sun_view_proj), settings, &self.lods);
    }

    /// Records the two passes: the prepared chunks into `depth` (cleared), then the light
    /// of every pixel it holds ground in, over `color` (loaded: the sky, drawn after, covers
    /// what they leave). Returns the work of each.
    pub fn record(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &super::RenderTargets<'_>,
        frame_bind_group: &wgpu::BindGroup,
        probes: [Option<crate::budget::PassProbe<'_>>; 2],
    ) -> [crate::budget::PassWork; 2] {
        let [depth_probe, shade_probe] = probes;
        let desc = wgpu::RenderPassDescriptor {
            label: Some("terrain"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: targets.depth.view(),
                // Reversed Z: depth clears to 0, infinitely far.
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0.0), store: wgpu::StoreOp::Store }),
                stencil_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(0), store: wgpu::StoreOp::Store }),
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        };
        let mut pass = crate::budget::ProbedPass::begin(encoder, desc, depth_probe);
        targets.restrict(&mut pass);
        self.draw_chunks(&mut pass, &self.view, &self.pipelines.depth, frame_bind_group);
        let depth_work = pass.finish();

        let depth_view = targets.depth.depth_only();
        if self.depth_group.as_ref().is_none_or(|(view, _)| view != depth_view) {
            let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("terrain scene depth"),
                layout: &self.depth_layout,
                entries: &[wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(depth_view) }],
            });
            self.depth_group = Some((depth_view.clone(), group));
        }
        let Some((_, depth_group)) = &self.depth_group else { unreachable!("made above") };
        let mut pass = super::begin_scene_pass(encoder, "terrain_shade", targets, super::DepthUse::default(), None, shade_probe);
        pass.set_pipeline(&self.pipelines.shade);
        pass.set_bind_group(0, frame_bind_group, &[]);
        pass.set_bind_group(1, &self.bind_group, &[]);
        pass.set_bind_group(2, depth_group, &[]);
        pass.draw(0..3, 0..1);
        [depth_work, pass.finish()]
    }

    /// Draws cascade `cascade`'s chunks into its shadow pass (`frame_bind_group` holds the
    /// sun's view).
    pub fn draw_shadow(&self, pass: &mut crate::budget::ProbedPass<'_>, cascade: usize, frame_bind_group: &wgpu::BindGroup) {
        self.draw_chunks(pass, &self.shadow[cascade], &self.pipelines.shadow, frame_bind_group);
    }

    /// The prepared chunks of `set`, one instanced draw per level of detail.
    fn draw_chunks(&self, pass: &mut crate::budget::ProbedPass<'_>, set: &ChunkSet, pipeline: &wgpu::RenderPipeline, frame_bind_group: &wgpu::BindGroup) {
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, frame_bind_group, &[]);
        pass.set_bind_group(1, &self.bind_group, &[]);
        pass.set_vertex_buffer(1, set.instances.slice(..));
        for (lod, range) in &set.draws {
            let mesh = &self.lods[*lod as usize];
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.index_count, 0, range.clone());
        }
    }
}
