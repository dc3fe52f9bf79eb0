//! `Renderer`: draws a scene into the host's targets, on the host's device.
//!
//! The renderer owns pipelines and GPU resources but never the device or the queue: a
//! simulator hands in its own, and the command line is just one more host. Everything a frame
//! depends on arrives in a [`FrameInput`]; nothing here reads a clock or a file.

mod canopy;
mod crown_shade;
mod forest;
mod plan;
mod reload;
mod shaders;
mod shadow;
mod shadow_cache;
mod shadow_job;
mod sky;
mod terrain;
mod targets;
mod terrain_pipelines;
mod uniforms;

pub use shaders::{all as shader_sources, source as shader_source, views_include, ShaderSet};
pub use plan::{pipelines_for, trees_may_be_in_view, RenderPlan};
pub use targets::{DepthTarget, RenderTargets, DEPTH_FORMAT};
pub(crate) use targets::{begin_scene_pass, frame_texture, DepthUse};
pub use terrain::TerrainStats;
pub use uniforms::{FrameUniforms, NEAR_M};

/// GPU bytes of the shadow maps (every layer of both cascades), for the scenario's estimate.
pub fn shadow_map_bytes() -> u64 {
    shadow::LAYERS as u64 * u64::from(shadow::SHADOW_SIZE).pow(2) * 4
}

use crate::budget::{GpuTimer, PassProbe, PassWork, ProbedPass};
use crate::forest::canopy::CoverageMap;
use crate::lightfield::LightFieldBake;
use crate::scenario::TreeMode;
use crate::camera::CameraPose;
use crate::scene::Scene;
use crate::scenario::RenderDesc;
use crate::sun::SunPosition;
use std::sync::Arc;

/// Everything one frame depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameInput {
    /// Camera pose, f64 world coordinates.
    pub camera: CameraPose,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f64,
    /// Simulation time, seconds.
    pub sim_time_s: f64,
    /// The sun.
    pub sun: SunPosition,
}

/// The probes of the next passes, `names`, when the frame is timed.
fn pass_probes<'t, const N: usize>(timer: Option<&'t mut GpuTimer>, names: [&'static str; N]) -> [Option<PassProbe<'t>>; N] {
    match timer {
        Some(t) => t.passes(names).map(Some),
        None => [const { None }; N],
    }
}

/// What a frame drew.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Terrain chunks and triangles.
    pub terrain: TerrainStats,
    /// Trees drawn.
    pub trees_drawn: u64,
    /// Draw calls and instances of each pass recorded, in recording order, under the plan's
    /// pass names.
    pub passes: Vec<(&'static str, PassWork)>,
    /// Tree instances the forest pass drew with each mode's pipeline (a tree in the
    /// crossfade band counts in both modes).
    pub trees_by_mode: Vec<(&'static str, u64)>,
}

/// Pieces a shadow job's rectangle may split into on the toroidal map (`shadow_job`).
const SHADOW_PIECES: usize = 4;
const SHADOW_SLOTS: usize = shadow::CASCADES * SHADOW_PIECES;

/// Draws scenes on a host's device.
pub struct Renderer {
    /// The host's device (a shared handle), for buffers that grow with the forest.
    device: wgpu::Device,
    frame_buffer: wgpu::Buffer,
    frame_bind_group: wgpu::BindGroup,
    shadow_map: shadow::ShadowMap,
    /// Per cascade and piece of its job (`SHADOW_PIECES` each, cascade k's from
    /// k·SHADOW_PIECES): the frame as the sun sees it.
    shadow_frame_buffers: [wgpu::Buffer; SHADOW_SLOTS],
    shadow_frame_bind_groups: [wgpu::BindGroup; SHADOW_SLOTS],
    /// What each cascade's two layers hold.
    shadow_cache: [shadow_cache::CascadeCache; shadow::CASCADES],
    /// The world point the last frame's maps were centred on, the ground under its camera
    /// (None before the first frame and after the maps were dropped).
    shadow_centre: Option<glam::DVec3>,
    /// Whether this frame samples each cascade (the near one only when the camera sees
    /// ground inside it).
    cascades_used: [bool; shadow::CASCADES],
    sky: sky::SkyPass,
    terrain: terrain::TerrainPass,
    /// The scattered forest over the whole terrain, which the terrain pass's canopy layer
    /// draws (kept to rebuild that pass when only the species' light fields change).
    canopy_map: CoverageMap,
    forest: Option<forest::ForestPass>,
    /// The scattered forest's tiles near the camera.
    tiles: crate::forest::stream::TileCache,
    settings: RenderDesc,
    plan: RenderPlan,
    /// Kept to rebuild passes on a reload.
    frame_layout: wgpu::BindGroupLayout,
    color_format: wgpu::TextureFormat,
    shaders: Arc<ShaderSet>,
}

/// Where the band starts over which the streamed forest's trees fade out and the canopy
/// layer fades in, as a share of the forest's distance (the band ends at the distance).
pub const FOREST_FADE_FROM: f64 = 0.8;

/// The distances (from, to) over which the streamed forest's trees fade out by dithering,
/// the last fifth of its distance, and the terrain's canopy layer fades in; (0, 0) when no
/// forest is streamed.
fn forest_fade(settings: &RenderDesc, scene: &Scene) -> (f64, f64) {
    let fd = settings.forest_distance_m;
    if scene.streams_forest() { (FOREST_FADE_FROM * fd, fd) } else { (0.0, 0.0) }
}

/// The canopy layer for `map`, with each species' far-field statistics as the forest pass
/// read them from its light field (none without a forest pass: no tree is drawn, near or far).
fn canopy_layer(device: &wgpu::Device, queue: &wgpu::Queue, map: &CoverageMap, forest: Option<&forest::ForestPass>) -> canopy::CanopyLayer {
    let crowns = || {
        forest.map_or_else(Vec::new, |f| {
            f.crown_lights().into_iter().zip(f.species_spheres()).map(|(light, (radius, resolution))| crown_shade::CrownSpecies { light, radius, resolution, weight: 0.0 }).collect()
        })
    };
    canopy::CanopyLayer::new(device, queue, map, &forest.map_or_else(Vec::new, forest::ForestPass::far_fields), crowns)
}

impl Renderer {
    /// Uploads `scene` and builds the pipelines its plan needs, for colour targets of
    /// `color_format`. `lightfields` holds one cooked light field per species, in order (see
    /// `lightfield::cook`): every impostor mode reads it, and so do the meshes (for the sun's
    /// path through the crown, lit as the impostors are). A species without one draws no
    /// impostor; drawn as geometry, its meshes find that path in the shadow map instead. It
    /// may be empty for scenes without trees.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        lightfields: &[LightFieldBake],
        color_format: wgpu::TextureFormat,
    ) -> Self {
        Self::with_tree_mode(device, queue, scene, lightfields, color_format, scene.render.trees)
    }

    /// [`Renderer::new`], drawing trees as `mode` instead of the scenario's: only `mode`'s
    /// pipelines are compiled (`fly --trees`). `lightfields` may leave out the species that
    /// no tree uses (see [`crate::lightfield::SpeciesLightFields`]).
    pub fn with_tree_mode(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        scene: &Scene,
        lightfields: &(impl crate::lightfield::SpeciesLightFields + ?Sized),
        color_format: wgpu::TextureFormat,
        mode: crate::scenario::TreeMode,
    ) -> Self {
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 3,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let frame_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame uniforms"),
            size: std::mem::size_of::<FrameUniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let shadow_map = shadow::ShadowMap::new(device, queue);
        let shadow_frame_buffers: [wgpu::Buffer; SHADOW_SLOTS] = std::array::from_fn(|_| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("shadow frame uniforms"),
                size: std::mem::size_of::<FrameUniforms>() as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        });
        let frame_group = |label, buffer: &wgpu::Buffer, map: &wgpu::TextureView| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout: &frame_layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(map) },
                    wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::Sampler(&shadow_map.sampler) },
                ],
            })
        };
        let frame_bind_group = frame_group("frame", &frame_buffer, &shadow_map.view);
        // The shadow passes draw into the maps, so their frames bind the blank ones.
        let shadow_frame_bind_groups: [wgpu::BindGroup; SHADOW_SLOTS] =
            std::array::from_fn(|k| frame_group("shadow frame", &shadow_frame_buffers[k], &shadow_map.blank));
        let shaders = Arc::new(ShaderSet::built_in());
        let sky = sky::SkyPass::new(device, &frame_layout, color_format, &shaders);
        let forest = scene
            .draws_trees()
            .then(|| forest::ForestPass::new(device, queue, &frame_layout, color_format, scene, lightfields, shaders.clone(), mode));
        let canopy_map = CoverageMap::for_scene(scene);
        let canopy = canopy_layer(device, queue, &canopy_map, forest.as_ref());
        let terrain = terrain::TerrainPass::new(device, queue, &frame_layout, color_format, &scene.terrain, scene.height_range_m, &shaders, canopy);
        let settings = RenderDesc { trees: mode, ..scene.render.clone() };
        let plan = RenderPlan::for_scene(scene, &settings, lightfields.count());
        tracing::info!("{plan}");
        Renderer {
            device: device.clone(),
            frame_buffer,
            frame_bind_group,
            shadow_map,
            shadow_frame_buffers,
            shadow_frame_bind_groups,
            shadow_cache: Default::default(),
            cascades_used: [false; shadow::CASCADES],
            shadow_centre: None,
            sky,
            terrain,
            canopy_map,
            forest,
            tiles: Default::default(),
            settings,
            plan,
            frame_layout,
            color_format,
            shaders,
        }
    }

    /// Rebuilds the terrain pass, with its canopy layer, for `scene` (the coverage map and the
    /// forest pass as they stand).
    fn rebuild_terrain(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, scene: &Scene) {
        let canopy = canopy_layer(device, queue, &self.canopy_map, self.forest.as_ref());
        self.terrain = terrain::TerrainPass::new(device, queue, &self.frame_layout, self.color_format, &scene.terrain, scene.height_range_m, &self.shaders, canopy);
    }

    /// Scatters every forest tile the camera of `input` needs at once, instead of a few a
    /// frame: for single frames such as previews, where a half-filled forest would mislead.
    pub fn stream_forest_now(&mut self, scene: &Scene, input: &FrameInput) {
        if self.forest.is_some() {
            let eye = input.camera.position.truncate();
            self.tiles.update(&scene.forest, &scene.terrain.heightmap, eye, self.settings.forest_distance_m, usize::MAX);
        }
    }

    /// The tree mode in use.
    pub fn tree_mode(&self) -> TreeMode {
        self.settings.trees
    }

    /// Switches how trees are drawn (building that mode's pipeline the first time).
    pub fn set_tree_mode(&mut self, device: &wgpu::Device, mode: TreeMode) {
        self.settings.trees = mode;
        self.invalidate_shadows();
        if let Some(f) = &mut self.forest {
            f.set_mode(device, mode, &self.settings.impostor);
        }
    }

    /// Bytes of the textures this renderer holds: the shadow maps, the terrain's heights and
    /// normals, and the species' light fields (not the host's targets).
    pub fn texture_bytes(&self) -> u64 {
        self.shadow_map.bytes + self.terrain.texture_bytes() + self.forest.as_ref().map_or(0, |f| f.texture_bytes())
    }

    /// Forgets the cached shadow maps: the next frame draws them anew (after anything that
    /// changes what casts: the scene, its shaders, the tree mode or the settings).
    pub fn invalidate_shadows(&mut self) {
        self.shadow_cache.iter_mut().for_each(shadow_cache::CascadeCache::invalidate);
        self.shadow_centre = None;
    }

    /// The passes this renderer records, and what it left out.
    pub fn plan(&self) -> &RenderPlan {
        &self.plan
    }

    /// Every render pipeline compiled so far, by name, sorted (see [`plan::pipelines_for`]).
    pub fn pipeline_names(&self) -> Vec<String> {
        let (canopy, water) = self.terrain.shading_features();
        let mut names = plan::base_pipelines(canopy, water);
        names.extend(self.forest.as_ref().map_or_else(Vec::new, forest::ForestPass::pipeline_names));
        names.sort();
        names
    }

    /// Replaces the view settings (draw distance, haze, exposure, impostor parameters…); a
    /// new tree mode builds its pipeline the first time.
    pub fn set_settings(&mut self, device: &wgpu::Device, settings: RenderDesc) {
        let mode = settings.trees;
        self.settings = settings;
        self.set_tree_mode(device, mode);
    }

    /// Records one frame of `scene` into `encoder`. With a `timer`, each pass is timed on the
    /// GPU under its plan name.
    pub fn render(
        &mut self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        scene: &Scene,
        input: &FrameInput,
        targets: &RenderTargets<'_>,
        timer: Option<&mut GpuTimer>,
    ) -> FrameStats {
        self.record_frame(queue, encoder, scene, input, targets, timer, true)
    }

    /// Brings the renderer to the state that rendering `input` leaves, without drawing the
    /// frame: the forest streams and the shadow maps draw as `render` would, but no colour pass
    /// is recorded. Frames after it come out byte for byte as after `render`: a recording's
    /// part reaches its first frame this way, at the cost of the shadow passes alone.
    pub fn advance(&mut self, queue: &wgpu::Queue, encoder: &mut wgpu::CommandEncoder, scene: &Scene, input: &FrameInput, targets: &RenderTargets<'_>) {
        self.record_frame(queue, encoder, scene, input, targets, None, false);
    }

    #[allow(clippy::too_many_arguments)]
    fn record_frame(
        &mut self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        scene: &Scene,
        input: &FrameInput,
        targets: &RenderTargets<'_>,
        mut timer: Option<&mut GpuTimer>,
        colour: bool,
    ) -> FrameStats {
        // Shadows need trees to cast them and a sun to cast them with: otherwise no shadow pass.
        let shadows = scene.draws_trees() && crate::lighting::lighting(&input.sun).sun_irradiance.max_element() > 0.0;
        let size = targets.view_size();
        let jobs = if shadows { self.plan_shadows(scene, input, size) } else { [None, None] };
        self.write_frame_uniforms(queue, scene, input, targets, shadows);
        let terrain = self.terrain.prepare(queue, &scene.terrain, input, &self.settings, size, forest_fade(&self.settings, scene));
        let trees_drawn = self.prepare_forest(queue, scene, input, size);
        let mut passes = Vec::new();
        for (k, job) in jobs.iter().enumerate() {
            let Some(job) = job else {
                continue;
            };
            let name = ["shadow", "shadow_far"][k];
            self.prepare_shadow_job(queue, scene, input, size, k, job);
            let probe = timer.as_deref_mut().map(|t| t.pass(name));
            // A new map's first band clears the whole layer; other jobs clear their own texels.
            let load = if job.clears_layer { wgpu::LoadOp::Clear(1.0) } else { wgpu::LoadOp::Load };
            let desc = wgpu::RenderPassDescriptor {
                label: Some(name),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.shadow_map.layers[2 * k + job.layer as usize],
                    depth_ops: Some(wgpu::Operations { load, store: wgpu::StoreOp::Store }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            };
            let mut pass = ProbedPass::begin(encoder, desc, probe);
            for (i, piece) in job.pieces().iter().enumerate() {
                let [x, y, w, h] = piece.scissor;
                pass.set_scissor_rect(x, y, w, h);
                if !job.clears_layer {
                    self.shadow_map.clear_scissor(&mut pass);
                }
                // The trees first, nearest the sun first, then the ground below them: each pixel
                // hidden by a nearer caster fails the early depth test (the cards only discard).
                let frame = &self.shadow_frame_bind_groups[k * SHADOW_PIECES + i];
                if let Some(forest) = &self.forest {
                    forest.draw_shadow(&mut pass, k, i, frame);
                }
                self.terrain.draw_shadow(&mut pass, k, frame);
            }
            passes.push((name, pass.finish()));
        }
        if !colour {
            return FrameStats { terrain, trees_drawn, passes, trees_by_mode: Vec::new() };
        }
        let probes = pass_probes(timer.as_deref_mut(), ["terrain", "terrain_shade"]);
        let [depth, shade] = self.terrain.record(encoder, targets, &self.frame_bind_group, probes);
        passes.push(("terrain", depth));
        passes.push(("terrain_shade", shade));
        let mut trees_by_mode = Vec::new();
        // No tree in view, no forest pass: once its pipelines have drawn (the first frame
        // warms them up with a tree behind the camera), a frame without trees skips it.
        if let Some(forest) = self.forest.as_mut().filter(|f| trees_drawn > 0 || !f.is_warm()) {
            let probes = pass_probes(timer.as_deref_mut(), ["forest", "forest_light"]);
            let ([work, light], by_mode) = forest.record(&self.device, encoder, targets, &self.frame_bind_group, probes, false);
            passes.push(("forest", work));
            passes.push(("forest_light", light));
            trees_by_mode = by_mode;
        }
        let probe = timer.as_deref_mut().map(|t| t.pass("sky"));
        passes.push(("sky", self.sky.record(encoder, targets, &self.frame_bind_group, probe)));
        FrameStats { terrain, trees_drawn, passes, trees_by_mode }
    }

    /// Records only the trees, over the colour and depth already in `targets` (which the host
    /// has drawn or cleared: depth uses reversed Z, so clear it to 0; the stencil is cleared
    /// here). For hosts that draw their own terrain and sky, and for measuring the trees
    /// alone. Returns the trees drawn.
    pub fn render_forest(
        &mut self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        scene: &Scene,
        input: &FrameInput,
        targets: &RenderTargets<'_>,
        timer: Option<&mut GpuTimer>,
    ) -> u64 {
        // The trees alone carry no shadows: nothing else is drawn to cast them.
        self.write_frame_uniforms(queue, scene, input, targets, false);
        let drawn = self.prepare_forest(queue, scene, input, targets.view_size());
        if let Some(forest) = &mut self.forest {
            let probes = pass_probes(timer, ["forest", "forest_light"]);
            forest.record(&self.device, encoder, targets, &self.frame_bind_group, probes, true);
        }
        drawn
    }

    /// Decides which cascades this frame samples and what each draws: nothing while its map
    /// still serves, else the strip a scrolled map gains or a band of its successor (or all
    /// of a new map when nothing can be sampled).
    fn plan_shadows(&mut self, scene: &Scene, input: &FrameInput, size: (u32, u32)) -> [Option<shadow_job::ShadowJob>; shadow::CASCADES] {
        // The far cascade spans the streamed forest (or 400 m) each side of the camera, the
        // near one `near_shadow_m` (300 m by default), inside it (less what a kept map may
        // lag); 0 m: none.
        let reach = if scene.streams_forest() { self.settings.forest_distance_m } else { 400.0 };
        // The far map is sampled only within its held square (see `held_half_side`), which
        // must span the reach.
        let held = shadow_cache::held_half_side();
        let far = 2.0 * reach.clamp(100.0, 3_000.0) / held;
        let near = 2.0 * self.settings.near_shadow_m;
        let extents = [far.min(near), far];
        let depth = far + 2_000.0;
        let sun = input.sun.direction();
        // The maps are centred on the ground under the camera, not on the camera: from the
        // air, a map centred on the camera would hold ground the sun's ray through the camera
        // meets far away, and none of the ground around it.
        let camera = input.camera.position;
        let nadir = glam::DVec3::new(camera.x, camera.y, scene.terrain.heightmap.height_at(camera.truncate()));
        // How far the ground under the camera moved since the last frame: refreshes are drawn
        // for where it will be when they end.
        let per_frame = self.shadow_centre.map_or(glam::DVec3::ZERO, |last| nadir - last);
        self.shadow_centre = Some(nadir);
        let tallest = scene.tallest_tree_m();
        let mut jobs = [None, None];
        for (k, extent) in extents.into_iter().enumerate() {
            let wanted = shadow_cache::CascadeKey::wanted(nadir, sun, extent, depth).casting_up_to(tallest);
            self.cascades_used[k] = k + 1 == shadow::CASCADES || extent > 0.0 && sees_ground_inside(scene, input, size, self.settings.draw_distance_m, &wanted);
            if self.cascades_used[k] {
                let bands = wanted.refresh_bands(per_frame, shadow::REFRESH_BANDS[k]);
                // A refresh's bands share its trees out evenly rather than its rows, so that no
                // frame of it draws the whole forest's shade while the others draw bare ground.
                let tiles = &self.tiles;
                let plan = |key: &shadow_cache::CascadeKey, of: u32| {
                    shadow_job::balanced_edges(&shadow_job::row_costs(key, camera, scene.trees.iter().chain(tiles.trees())), of)
                };
                jobs[k] = self.shadow_cache[k].advance_planned(&wanted, &wanted.ahead(per_frame, bands), bands, plan);
            }
        }
        jobs
    }

    /// Uploads what cascade `k` draws for `job`: the sun's view of each of its pieces, and the
    /// terrain chunks and the trees inside its rectangle.
    fn prepare_shadow_job(&mut self, queue: &wgpu::Queue, scene: &Scene, input: &FrameInput, size: (u32, u32), k: usize, job: &shadow_job::ShadowJob) {
        let camera = input.camera.position;
        let mut sun_view = FrameUniforms::new(input, &self.settings, size, scene.height_range_m.0);
        for (i, piece) in job.pieces().iter().enumerate() {
            sun_view.view_proj = piece.view_proj(&job.key, camera).as_mat4().to_cols_array_2d();
            queue.write_buffer(&self.shadow_frame_buffers[k * SHADOW_PIECES + i], 0, bytemuck::bytes_of(&sun_view));
        }
        // What the job draws is culled in the window's own clip space, where its rectangle is
        // whole.
        let sun_view_proj = job.key.view_proj(camera);
        let band = job.volume(sun_view_proj);
        self.terrain.prepare_shadow(queue, &scene.terrain, input, &self.settings, k, band);
        let tiles = &self.tiles;
        if let Some(forest) = &mut self.forest {
            // The far cascade holds no scattered tree: beyond the near cascade the stands'
            // shade on their own crowns and floor is `stand_statistics`', and their crowns in
            // the far map shaded them again (a sun 20° high darkened the impostors 10 % below
            // the canopy layer beyond them). It keeps the ground and the placed trees, which
            // stand alone.
            let scattered = (k == 0).then(|| tiles.trees()).into_iter().flatten();
            let trees = scene.trees.iter().chain(scattered);
            let pieces: Vec<_> = job.pieces().iter().map(|p| shadow_job::window_clip_rect(p.window)).collect();
            forest.prepare_casters(&self.device, queue, trees, input, k, sun_view_proj, job.key.extent_m, &pieces);
        }
    }

    /// Writes the frame's uniforms, with `shadows` the cascades it samples.
    fn write_frame_uniforms(&self, queue: &wgpu::Queue, scene: &Scene, input: &FrameInput, targets: &RenderTargets<'_>, shadows: bool) {
        let mut uniforms = FrameUniforms::new(input, &self.settings, targets.view_size(), scene.height_range_m.0);
        if let Some([x, y, _, _]) = targets.viewport {
            uniforms.pixel_origin = [x as f32, y as f32, 0.0, 0.0];
        }
        if shadows {
            let mut matrices = [glam::Mat4::IDENTITY.to_cols_array_2d(); shadow::CASCADES];
            let mut biases = [0.0f32; shadow::CASCADES];
            let mut layers = [-1.0f32; shadow::CASCADES];
            for (k, cache) in self.shadow_cache.iter().enumerate() {
                let Some((layer, key)) = cache.front().filter(|_| self.cascades_used[k]) else {
                    continue;
                };
                matrices[k] = key.texture_view_proj(input.camera.position).as_mat4().to_cols_array_2d();
                // Three texels of slope bias (the filter reaches 1.5 texels out), in depth units.
                biases[k] = (3.0 * key.texel_m() / (2.0 * key.depth_m)) as f32;
                layers[k] = (2 * k) as f32 + layer as f32;
            }
            uniforms.shadow_view_proj = matrices[0];
            uniforms.shadow_far_view_proj = matrices[1];
            uniforms.shadow = [1.0, biases[0], 1.0 / shadow::SHADOW_SIZE as f32, biases[1]];
            uniforms.shadow_layers = [layers[0], layers[1], 0.0, 0.0];
            // The near cascade is sampled around this frame's own centre point, where every map
            // it may be holding reaches, fading to the far one over the last tenth of it.
            // Likewise the far one, fading to no shadow.
            let outer = shadow_cache::held_half_side();
            let region = |k: usize| {
                self.shadow_cache[k].front().map_or([0.0; 4], |(_, key)| {
                    let centre = key.texture_view_proj(input.camera.position).project_point3(self.shadow_centre.unwrap_or(input.camera.position) - input.camera.position);
                    [centre.x as f32, centre.y as f32, (outer - 0.1) as f32, outer as f32]
                })
            };
            uniforms.shadow_near_region = region(0);
            uniforms.shadow_far_region = region(1);
        }
        queue.write_buffer(&self.frame_buffer, 0, bytemuck::bytes_of(&uniforms));
    }

    /// Streams the forest's tiles and uploads this frame's visible trees; returns their number.
    fn prepare_forest(&mut self, queue: &wgpu::Queue, scene: &Scene, input: &FrameInput, size: (u32, u32)) -> u64 {
        let Some(forest) = &mut self.forest else {
            return 0;
        };
        // At most this many new tiles a frame, so that no frame pays for a whole new view.
        const TILES_PER_FRAME: usize = 64;
        let eye = input.camera.position.truncate();
        self.tiles.update(&scene.forest, &scene.terrain.heightmap, eye, self.settings.forest_distance_m, TILES_PER_FRAME);
        let aspect = f64::from(size.0) / f64::from(size.1);
        let far = self.settings.draw_distance_m;
        let view_proj = uniforms::culling_view_proj(input, aspect, far);
        let pixel_angle = 2.0 * (input.fov_y_deg.to_radians() * 0.5).tan() / f64::from(size.1);
        let trees = scene.trees.iter().chain(self.tiles.trees());
        let fade = forest_fade(&self.settings, scene);
        forest.prepare(&self.device, queue, trees, input, view_proj, far, &self.settings.impostor, pixel_angle, fade)
    }

}

/// Whether the camera of `input` may see ground (or trees on it) inside the cascade of `key`:
/// the box around the map's footprint on the ground, from the lowest ground under it to the
/// trees over the highest.
fn sees_ground_inside(scene: &Scene, input: &FrameInput, size: (u32, u32), draw_distance: f64, key: &shadow_cache::CascadeKey) -> bool {
    /// Above the highest ground sample: the tallest trees, and peaks between the samples read.
    const ABOVE_GROUND_M: f64 = 80.0;
    let eye = input.camera.position;
    // The footprint over the scenario's whole height range first, then over the ground's
    // own range under that.
    let (lo, hi) = scene.height_range_m;
    let (a, b) = key.ground_box(lo, hi + ABOVE_GROUND_M);
    let (lo, hi) = scene.terrain.heightmap.height_bounds_in(a.truncate(), b.truncate());
    let (a, b) = key.ground_box(f64::from(lo) - 1.0, f64::from(hi) + ABOVE_GROUND_M);
    let aspect = f64::from(size.0) / f64::from(size.1);
    let frustum = crate::terrain::Frustum::from_view_proj(uniforms::culling_view_proj(input, aspect, draw_distance));
    frustum.intersects_box(a - eye, b - eye)
}
