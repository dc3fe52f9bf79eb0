//! The forest pass: every tree drawn instanced per species, either as its mesh (geometry) or
//! as a light field impostor reconstructed per pixel (billboard, iterative, raycast, hybrid).
//! Pipelines are made on demand, one per mode, looked up by mode.

mod far_switch;
mod instances;
mod light;
mod pipelines;
mod prepare;

pub(super) use pipelines::{planned_names, wanted_far, wanted_mid};
use instances::{instance_layout, InstanceList};
use super::shaders::ShaderSet;
use crate::lightfield::bake::{model_bind_group_layout, ModelBuffers};
use crate::lightfield::crown_light::CrownLight;
use crate::lightfield::far_field::FarField;
use crate::lightfield::{textures, LightFieldBake, LightFieldTextures, SpeciesLightFields};
use crate::scenario::{ImpostorParams, TreeMode};
use crate::scene::Scene;
use crate::budget::{PassProbe, PassWork, ProbedPass};
use bytemuck::{Pod, Zeroable};
use std::collections::HashMap;
use std::sync::Arc;

/// Keep in sync with `Species` in impostor.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct SpeciesUniforms {
    sphere: [f32; 4],
    counts: [u32; 4],
    params: [f32; 4],
    lod: [f32; 4],
    /// The crowns' silhouette area at view zenith cosine μ: x + y·μ + z·μ² (`FarField::area_fit`).
    area: [f32; 4],
    /// x: `FarSwitch::mid_metres_per_radius`; y: 1 when the mid mode is drawn this frame.
    mid: [f32; 4],
}

/// Which side of the distance crossfade a pipeline draws: keep in sync with `ROLE` in
/// impostor.wgsl.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Role {
    /// Every tree, no crossfade.
    All = 0,
    /// Trees nearer than the far distance, fading out across the band.
    Near = 1,
    /// Trees beyond the start of the band, fading in.
    Far = 2,
    /// Trees between the main and the far mode's bands, fading in from the one and out into
    /// the other.
    Mid = 3,
}

struct SpeciesGpu {
    model: ModelBuffers,
    /// The model's bounding sphere (computed once: it walks every vertex).
    bounds: crate::forest::Bounds,
    lightfield: Option<(LightFieldTextures, LightFieldBake)>,
    /// For a species in use without a light field in a pass built to draw meshes: a blank
    /// one's bind group, which its meshes bind (they then read the shadow map instead: see
    /// `ForestPass::meshes_read_map`).
    blank: Option<LightFieldTextures>,
    /// The far-field statistics: the crowns' silhouette towards the sun, for the stand's shade
    /// beyond the shadow maps, and the canopy layer's. From the light field, or from the mesh's
    /// own views where the species in use has none (`FarField::from_mesh`).
    far_field: Option<FarField>,
    /// The own crown's sunlit fraction by view and sun, from the light field (`None`: it has
    /// none), made the first time the canopy layer asks for it.
    crown_light: std::sync::OnceLock<Option<Arc<CrownLight>>>,
    uniforms: wgpu::Buffer,
    uniform_group: wgpu::BindGroup,
    /// All trees, or those before the first switch when the crossfade is on.
    near: InstanceList,
    /// Trees from the start of the mid band to the far switch (drawn by the mid mode).
    mid: InstanceList,
    /// Trees past the start of the far crossfade band (drawn by the far mode).
    far: InstanceList,
    /// Whether this frame crossfades to the far mode.
    crossfade: bool,
    /// The part of the picture this frame's far billboards cover (their light's scissor).
    light_rect: light::CoveredRect,
    /// Whether this frame draws the mid mode between the two.
    mid_drawn: bool,
    /// Per shadow cascade, the trees casting into its map as of its last drawing, piece by
    /// piece of its job: piece i's are instances `caster_ranges[cascade][i]`.
    casters: [InstanceList; crate::render::shadow::CASCADES],
    caster_ranges: [Vec<std::ops::Range<u32>>; crate::render::shadow::CASCADES],
}

/// What each tree of a list is drawn as.
#[derive(Clone, Copy)]
enum Proxy<'a> {
    /// The species' mesh.
    Mesh,
    /// The 36 vertices of the impostor's proxy (`vs_main` in shaders/impostor.wgsl).
    Cube,
    /// A silhouette card's 4 corners, through the card's 6 indices.
    Card(&'a wgpu::Buffer),
}

impl SpeciesGpu {
    /// Binds the species' light field (group 2) and uniforms (group 3), which every tree
    /// pipeline reads; for meshes (`geometry`), a blank light field where the species has
    /// none. False, binding nothing, for impostors of a species without a light field (they
    /// are not drawn).
    fn bind(&self, pass: &mut wgpu::RenderPass<'_>, geometry: bool) -> bool {
        let group = match (&self.lightfield, &self.blank) {
            (Some((textures, _)), _) => &textures.bind_group,
            (None, Some(blank)) if geometry => &blank.bind_group,
            _ => return false,
        };
        pass.set_bind_group(2, group, &[]);
        pass.set_bind_group(3, &self.uniform_group, &[]);
        true
    }

    /// Draws `list`'s instances with the bound pipeline, each as `proxy`.
    fn draw_list(&self, pass: &mut ProbedPass<'_>, list: &InstanceList, proxy: Proxy<'_>) {
        self.draw_instances(pass, list, 0..list.count, proxy);
    }

    /// Draws instances `range` of `list` with the bound pipeline, each as `proxy`.
    fn draw_instances(&self, pass: &mut ProbedPass<'_>, list: &InstanceList, range: std::ops::Range<u32>, proxy: Proxy<'_>) {
        match proxy {
            Proxy::Mesh => {
                pass.set_bind_group(1, &self.model.bind_group, &[]);
                pass.set_vertex_buffer(0, self.model.vertices.slice(..));
                pass.set_vertex_buffer(1, list.buffer.slice(..));
                pass.set_index_buffer(self.model.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..self.model.index_count, 0, range);
            }
            Proxy::Cube => {
                pass.set_vertex_buffer(0, list.buffer.slice(..));
                pass.draw(0..36, range);
            }
            Proxy::Card(indices) => {
                pass.set_vertex_buffer(0, list.buffer.slice(..));
                pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint16);
                pass.draw_indexed(0..6, 0, range);
            }
        }
    }
}

/// Forest pipelines and per-species resources.
pub struct ForestPass {
    frame_layout: wgpu::BindGroupLayout,
    model_layout: wgpu::BindGroupLayout,
    lightfield_layout: wgpu::BindGroupLayout,
    species_layout: wgpu::BindGroupLayout,
    /// The billboards' deferred light's inputs (group 1 of its pipeline): the scene's depth,
    /// the ids and the species' instances.
    card_light_layout: wgpu::BindGroupLayout,
    /// The ids the billboards' coverage writes, of the targets' size (made at the first
    /// frame and when the size changes).
    card_ids: Option<light::CardIds>,
    format: wgpu::TextureFormat,
    pipelines: HashMap<(TreeMode, Role), wgpu::RenderPipeline>,
    /// The coverage passes of the pipelines that draw cards (their depth, ids and stencil
    /// marks), by the same key.
    depth_pipelines: HashMap<(TreeMode, Role), wgpu::RenderPipeline>,
    /// Depth-only pipelines into the sun's shadow map, by mode.
    shadow_pipelines: HashMap<TreeMode, wgpu::RenderPipeline>,
    species: Vec<SpeciesGpu>,
    /// A card's two triangles over its four corners (`card_corner` in shaders/cards.inc.wgsl).
    card_indices: wgpu::Buffer,
    mode: TreeMode,
    /// The far and mid modes and their switches' settings, as last set.
    impostor: ImpostorParams,
    /// The shaders pipelines are built from (on demand, when a mode is first drawn).
    shaders: Arc<ShaderSet>,
    /// One tree no pixel shows (`TreeInstance::behind`), which `warm_up` draws.
    hidden_tree: InstanceList,
    /// Whether pipelines were built since the last frame: the next one warms them up.
    unwarmed: bool,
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
        lightfields: &(impl SpeciesLightFields + ?Sized),
        shaders: Arc<ShaderSet>,
        mode: TreeMode,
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
        let mut pass = ForestPass {
            frame_layout: frame_layout.clone(),
            model_layout,
            lightfield_layout,
            species_layout,
            card_light_layout: light::card_light_layout(device),
            card_ids: None,
            format,
            pipelines: HashMap::new(),
            depth_pipelines: HashMap::new(),
            shadow_pipelines: HashMap::new(),
            species: Vec::new(),
            card_indices: wgpu::util::DeviceExt::create_buffer_init(device, &wgpu::util::BufferInitDescriptor {
                label: Some("card indices"),
                contents: bytemuck::cast_slice(&[0u16, 1, 2, 0, 2, 3]),
                usage: wgpu::BufferUsages::INDEX,
            }),
            mode: scene.render.trees,
            impostor: scene.render.impostor,
            shaders,
            hidden_tree: InstanceList::new(device, 1),
            unwarmed: true,
        };
        let in_use = scene.species_in_use();
        let meshes = mode == TreeMode::Geometry;
        pass.species = (0..scene.species.len()).map(|k| pass.upload_species(device, queue, scene, k, lightfields.of(k), in_use[k] && meshes)).collect();
        if !meshes {
            for (k, s) in scene.species.iter().enumerate().filter(|&(k, _)| in_use[k] && lightfields.of(k).is_none()) {
                tracing::warn!("species {k} ({}) has no light field: its trees are not drawn", s.name);
            }
        }
        pass.set_mode(device, mode, &scene.render.impostor);
        pass
    }

    /// Uploads species `k` of `scene` with its light field. Without one, its trees are drawn
    /// only where `meshes` (trees use it and the pass is built to draw meshes): it then gets a
    /// blank light field and the far-field statistics of its mesh. Otherwise they are not drawn.
    fn upload_species(&self, device: &wgpu::Device, queue: &wgpu::Queue, scene: &Scene, k: usize, lightfield: Option<&LightFieldBake>, meshes: bool) -> SpeciesGpu {
        let s = &scene.species[k];
        let count = scene.trees.iter().filter(|t| t.species == k).count().max(1);
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("species uniforms"),
            size: std::mem::size_of::<SpeciesUniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("species"),
            layout: &self.species_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniforms.as_entire_binding() }],
        });
        SpeciesGpu {
            model: ModelBuffers::new(device, queue, &self.model_layout, &s.model),
            bounds: s.model.bounds(),
            lightfield: lightfield.map(|b| (LightFieldTextures::new(device, queue, &self.lightfield_layout, b), b.clone())),
            blank: (lightfield.is_none() && meshes).then(|| LightFieldTextures::new(device, queue, &self.lightfield_layout, &LightFieldBake::blank())),
            far_field: match lightfield {
                Some(bake) => Some(FarField::from_bake(bake)),
                None => meshes.then(|| FarField::in_place_of_bake(&s.name, &s.model, scene.bake)),
            },
            crown_light: std::sync::OnceLock::new(),
            uniforms,
            uniform_group,
            near: InstanceList::new(device, count),
            mid: InstanceList::new(device, 1),
            far: InstanceList::new(device, 1),
            crossfade: false,
            light_rect: light::CoveredRect::EMPTY,
            mid_drawn: false,
            casters: std::array::from_fn(|_| InstanceList::new(device, 1)),
            caster_ranges: Default::default(),
        }
    }

    /// Each species' far-field statistics, read from its light field (`None`: it has none).
    pub fn far_fields(&self) -> Vec<Option<FarField>> {
        self.species.iter().map(|s| s.far_field).collect()
    }

    /// Each species' own-crown sunlit tables, read from its light field (`None`: it has none).
    /// Made at the first call (about 0.4 s a species on two cores), so a scene that draws no
    /// canopy layer never pays for them.
    pub fn crown_lights(&self) -> Vec<Option<Arc<CrownLight>>> {
        let made = |k: usize, bake: &LightFieldBake| {
            let start = std::time::Instant::now();
            let light = CrownLight::from_bake(bake);
            tracing::info!("species {k}: own-crown sunlit tables from its light field in {:.2} s ({} KiB)", start.elapsed().as_secs_f64(), light.bytes() / 1024);
            Arc::new(light)
        };
        self.species.iter().enumerate().map(|(k, s)| s.crown_light.get_or_init(|| s.lightfield.as_ref().map(|(_, bake)| made(k, bake))).clone()).collect()
    }

    /// Each species' bounding radius in tree heights and its light field's resolution (0:
    /// none), from which the canopy layer finds the mip level its billboards read.
    pub fn species_spheres(&self) -> Vec<(f32, u32)> {
        self.species.iter().map(|s| (s.bounds.radius, s.lightfield.as_ref().map_or(0, |(_, b)| b.settings.resolution))).collect()
    }

    /// Bytes of the species' light field textures.
    pub fn texture_bytes(&self) -> u64 {
        self.species.iter().filter_map(|s| s.lightfield.as_ref()).map(|(t, _)| t.bytes).sum()
    }

    /// Replaces species `k`'s mesh and light field after its model changed; the other
    /// species and the pipelines stay.
    pub fn replace_species(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, scene: &Scene, k: usize, lightfield: &LightFieldBake) {
        self.species[k] = self.upload_species(device, queue, scene, k, Some(lightfield), false);
    }

    /// Records the forest's two passes over the terrain's colour and depth: the trees, with
    /// the billboards' coverage last, then the billboards' deferred light. `clear_stencil`:
    /// whether the stencil still needs clearing (the terrain's depth pass clears it). Returns
    /// each pass's draws and the tree instances each mode's pipeline drew.
    pub fn record(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        targets: &crate::render::RenderTargets<'_>,
        frame_bind_group: &wgpu::BindGroup,
        probes: [Option<PassProbe<'_>>; 2],
        clear_stencil: bool,
    ) -> ([PassWork; 2], Vec<(&'static str, u64)>) {
        let mut by_mode: Vec<(&'static str, u64)> = Vec::new();
        let mut count = |mode: TreeMode, n: u32| match by_mode.iter_mut().find(|(m, _)| *m == mode.name()) {
            Some((_, total)) => *total += u64::from(n),
            None => by_mode.push((mode.name(), u64::from(n))),
        };
        if self.card_ids.as_ref().is_none_or(|ids| ids.size != targets.size) {
            self.card_ids = Some(light::CardIds::new(device, targets.size));
        }
        let Some(ids) = &self.card_ids else { unreachable!("made above") };
        let [forest_probe, light_probe] = probes;
        let stencil = if clear_stencil { wgpu::LoadOp::Clear(0) } else { wgpu::LoadOp::Load };
        let depth = crate::render::DepthUse { depth: Some(wgpu::LoadOp::Load), stencil: Some(stencil) };
        let mut pass = crate::render::begin_scene_pass(encoder, "forest", targets, depth, Some(&ids.view), forest_probe);
        pass.set_bind_group(0, frame_bind_group, &[]);
        // Every tree that writes depth first, so that the billboards' marks stand only where
        // they are nearest.
        let mut cards: Vec<light::CardDraw<'_>> = Vec::new();
        let geometry = self.mode == TreeMode::Geometry;
        for (k, s) in self.species.iter().enumerate() {
            if !s.bind(&mut pass, geometry) {
                continue;
            }
            if geometry {
                if s.near.count > 0 {
                    pass.set_pipeline(&self.pipelines[&(TreeMode::Geometry, Role::All)]);
                    s.draw_list(&mut pass, &s.near, Proxy::Mesh);
                    count(TreeMode::Geometry, s.near.count);
                }
                continue;
            }
            let near_role = if s.crossfade { Role::Near } else { Role::All };
            let mid = s.mid_drawn.then_some((&s.mid, (self.impostor.mid_mode, Role::Mid)));
            let far = s.crossfade.then_some((&s.far, (self.impostor.far_mode, Role::Far)));
            for (list, key) in std::iter::once((&s.near, (self.mode, near_role))).chain(mid).chain(far) {
                if list.count == 0 {
                    continue;
                }
                count(key.0, list.count);
                if pipelines::card_proxy(key.0, key.1, false) {
                    cards.push((k, list, key));
                } else {
                    pass.set_pipeline(&self.pipelines[&key]);
                    s.draw_list(&mut pass, list, Proxy::Cube);
                }
            }
        }
        for &(k, list, key) in &cards {
            let s = &self.species[k];
            s.bind(&mut pass, false);
            pass.set_stencil_reference(light::stencil_mark(k));
            pass.set_pipeline(&self.depth_pipelines[&key]);
            s.draw_list(&mut pass, list, Proxy::Card(&self.card_indices));
        }
        if self.unwarmed {
            self.warm_up(&mut pass);
        }
        let forest_work = pass.finish();

        let light_work = self.record_light(device, encoder, targets, frame_bind_group, ids, &cards, light_probe);
        self.unwarmed = false;
        ([forest_work, light_work], by_mode)
    }

    /// Draws the tree behind the camera (`TreeInstance::behind`) with each of the forest
    /// pass's pipelines in use, for each species, after they are built. llvmpipe compiles a
    /// pipeline's shaders for the state they are drawn with at their first draw, 10–20 ms a
    /// pipeline on the testbed: a mode first drawn in mid-flight would pay it in that frame
    /// (the demo's first tree near enough for the mid mode, at frame 499, cost 15 ms more).
    /// The clipper drops every triangle, so no pixel changes. The billboards' light is warmed
    /// up in `record_light`.
    fn warm_up(&self, pass: &mut ProbedPass<'_>) {
        let geometry = self.mode == TreeMode::Geometry;
        for s in &self.species {
            if !s.bind(pass, geometry) {
                continue;
            }
            for (key, pipeline) in &self.pipelines {
                // A card's colour pipeline is its light; geometry draws only in its own mode
                // (a species without a light field is not drawn).
                if pipelines::card_proxy(key.0, key.1, false) || (key.0 == TreeMode::Geometry) != (self.mode == TreeMode::Geometry) {
                    continue;
                }
                pass.set_pipeline(pipeline);
                s.draw_list(pass, &self.hidden_tree, if key.0 == TreeMode::Geometry { Proxy::Mesh } else { Proxy::Cube });
            }
            for pipeline in self.depth_pipelines.values() {
                pass.set_pipeline(pipeline);
                s.draw_list(pass, &self.hidden_tree, Proxy::Card(&self.card_indices));
            }
        }
    }

    /// Draws cascade `cascade`'s casters into piece `piece` of its shadow pass
    /// (`frame_bind_group` holds the sun's view of the piece), in the caster mode of the tree
    /// mode.
    pub fn draw_shadow(&self, pass: &mut ProbedPass<'_>, cascade: usize, piece: usize, frame_bind_group: &wgpu::BindGroup) {
        let mode = pipelines::caster_mode(self.mode);
        let Some(pipeline) = self.shadow_pipelines.get(&mode) else {
            return;
        };
        pass.set_bind_group(0, frame_bind_group, &[]);
        pass.set_pipeline(pipeline);
        for s in &self.species {
            // Drawn even when empty: a band's draws are then one per species, whatever trees it
            // holds, and the bench compares work, not where the trees fall.
            if !s.bind(pass, mode == TreeMode::Geometry) {
                continue;
            }
            let proxy = if mode == TreeMode::Geometry {
                Proxy::Mesh
            } else if pipelines::card_proxy(mode, Role::All, true) {
                Proxy::Card(&self.card_indices)
            } else {
                Proxy::Cube
            };
            let range = s.caster_ranges[cascade].get(piece).cloned().unwrap_or(0..0);
            s.draw_instances(pass, &s.casters[cascade], range, proxy);
        }
    }
}
