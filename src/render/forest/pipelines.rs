//! The forest's pipelines: one per tree mode and crossfade role, plus the depth-only shadow
//! variants, built on demand (a mode never drawn costs nothing) and rebuilt when the shaders
//! change.

use super::{instance_layout, ForestPass, Role};
use crate::lightfield::bake::vertex_layout;
use crate::render::shaders::ShaderSet;
use crate::render::DEPTH_FORMAT;
use crate::scenario::{ImpostorParams, TreeMode};
use std::collections::HashMap;
use std::sync::Arc;

/// The forest's pipelines and the shaders they came from, kept while new ones are checked.
pub struct ForestPipelines {
    pipelines: HashMap<(TreeMode, Role), wgpu::RenderPipeline>,
    depth_pipelines: HashMap<(TreeMode, Role), wgpu::RenderPipeline>,
    shadow_pipelines: HashMap<TreeMode, wgpu::RenderPipeline>,
    shaders: Arc<ShaderSet>,
}

/// Whether `far_mode` takes over distant trees drawn in `mode`.
pub(crate) fn wanted_far(mode: TreeMode, far_mode: TreeMode) -> bool {
    mode != TreeMode::Geometry && far_mode != mode && far_mode != TreeMode::Geometry
}

/// Whether `impostor.mid_mode` takes over, between the main and the far mode, trees drawn in
/// `mode`.
pub(crate) fn wanted_mid(mode: TreeMode, impostor: &ImpostorParams) -> bool {
    wanted_far(mode, impostor.far_mode) && impostor.mid_below_px > 0.0 && impostor.mid_mode != mode && impostor.mid_mode != TreeMode::Geometry
}

/// The forest's colour pipelines, by (mode, role), and the shadow casters' mode that drawing
/// trees in `mode` with `impostor` needs. (A species without a light field is drawn only in
/// geometry mode, so it needs no pipeline of its own.)
fn wanted(mode: TreeMode, impostor: &ImpostorParams) -> (Vec<(TreeMode, Role)>, TreeMode) {
    let mut keys = vec![(mode, Role::All)];
    if wanted_far(mode, impostor.far_mode) {
        keys.extend([(mode, Role::Near), (impostor.far_mode, Role::Far)]);
    }
    if wanted_mid(mode, impostor) {
        keys.push((impostor.mid_mode, Role::Mid));
    }
    if mode == TreeMode::Geometry {
        keys.push((TreeMode::Geometry, Role::All));
    }
    keys.dedup();
    (keys, caster_mode(mode))
}

/// The pipelines' names, as `budget.json` and `sylva plan` list them, sorted: `forest MODE
/// ROLE`, `forest MODE ROLE coverage` for a card's coverage pass, `forest MODE shadow`.
fn names(keys: &[(TreeMode, Role)], casters: &[TreeMode]) -> Vec<String> {
    let role = |r: Role| match r {
        Role::All => "all",
        Role::Near => "near",
        Role::Far => "far",
        Role::Mid => "mid",
    };
    let mut out: Vec<String> = keys.iter().map(|&(m, r)| format!("forest {} {}", m.name(), role(r))).collect();
    out.extend(keys.iter().filter(|&&(m, r)| card_proxy(m, r, false)).map(|&(m, r)| format!("forest {} {} coverage", m.name(), role(r))));
    out.extend(casters.iter().map(|m| format!("forest {} shadow", m.name())));
    out.sort();
    out.dedup();
    out
}

/// The forest pipelines a renderer compiles for trees drawn in `mode` with `impostor` (see
/// [`ForestPass::set_mode`]), without a device: what `sylva plan` prints.
pub(crate) fn planned_names(mode: TreeMode, impostor: &ImpostorParams) -> Vec<String> {
    let (keys, caster) = wanted(mode, impostor);
    names(&keys, &[caster])
}

impl ForestPass {
    /// Whether the meshes read the sun's path through their crowns from the shadow map: when
    /// a species they draw has no light field (`--trees geometry` bakes none), all of them do,
    /// so that every mesh is lit alike.
    fn meshes_read_map(&self) -> bool {
        self.species.iter().any(|s| s.blank.is_some())
    }

    /// The names of the pipelines compiled so far (see [`planned_names`]).
    pub fn pipeline_names(&self) -> Vec<String> {
        let keys: Vec<(TreeMode, Role)> = self.pipelines.keys().copied().collect();
        let casters: Vec<TreeMode> = self.shadow_pipelines.keys().copied().collect();
        names(&keys, &casters)
    }

    /// Whether every pipeline in use has drawn once (llvmpipe compiles a pipeline's shaders at
    /// its first draw, so the first frame warms them up).
    pub fn is_warm(&self) -> bool {
        !self.unwarmed
    }

    /// Builds every pipeline in use anew from `shaders`; returns the old ones, which
    /// [`ForestPass::restore_pipelines`] puts back (the host checks for errors around this).
    pub fn rebuild_pipelines(&mut self, device: &wgpu::Device, shaders: Arc<ShaderSet>) -> ForestPipelines {
        let old = ForestPipelines {
            pipelines: std::mem::take(&mut self.pipelines),
            depth_pipelines: std::mem::take(&mut self.depth_pipelines),
            shadow_pipelines: std::mem::take(&mut self.shadow_pipelines),
            shaders: std::mem::replace(&mut self.shaders, shaders),
        };
        let impostor = self.impostor;
        self.set_mode(device, self.mode, &impostor);
        old
    }

    /// Puts back pipelines [`ForestPass::rebuild_pipelines`] replaced.
    pub fn restore_pipelines(&mut self, old: ForestPipelines) {
        self.pipelines = old.pipelines;
        self.depth_pipelines = old.depth_pipelines;
        self.shadow_pipelines = old.shadow_pipelines;
        self.shaders = old.shaders;
    }

    /// Switches how trees are drawn, near, (impostor modes only) between the mid and the far
    /// switch, and beyond the far distance (`impostor`'s modes), building the pipelines needed
    /// the first time. A species without a light field is drawn only in geometry mode.
    pub fn set_mode(&mut self, device: &wgpu::Device, mode: TreeMode, impostor: &ImpostorParams) {
        self.mode = mode;
        self.impostor = *impostor;
        let (wanted, caster) = wanted(mode, impostor);
        for key in wanted {
            self.unwarmed |= !self.pipelines.contains_key(&key) || (card_proxy(key.0, key.1, false) && !self.depth_pipelines.contains_key(&key));
            if !self.pipelines.contains_key(&key) {
                let pipeline = self.pipeline(device, key.0, key.1, Variant::Colour);
                self.pipelines.insert(key, pipeline);
            }
            if card_proxy(key.0, key.1, false) && !self.depth_pipelines.contains_key(&key) {
                let pipeline = self.pipeline(device, key.0, key.1, Variant::CardDepth);
                self.depth_pipelines.insert(key, pipeline);
            }
        }
        if !self.shadow_pipelines.contains_key(&caster) {
            let pipeline = self.pipeline(device, caster, Role::All, Variant::Shadow);
            self.shadow_pipelines.insert(caster, pipeline);
        }
    }

    fn pipeline(&self, device: &wgpu::Device, mode: TreeMode, role: Role, variant: Variant) -> wgpu::RenderPipeline {
        let shadow = variant == Variant::Shadow;
        let geometry = mode == TreeMode::Geometry;
        let name = if geometry { "tree_mesh" } else { "impostor" };
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(name),
            source: wgpu::ShaderSource::Wgsl(self.shaders.source(name).into()),
        });
        let card = card_proxy(mode, role, shadow);
        // A card's colour is its deferred light: a full-screen triangle, no instances.
        let light = card && variant == Variant::Colour;
        // Both read the species' light field (group 2) and uniforms (group 3): the mesh for the
        // sun's path through its crown, so that both are lit alike; the billboards' light its
        // inputs (group 1).
        let group1 = if geometry { Some(&self.model_layout) } else if light { Some(&self.card_light_layout) } else { None };
        let layouts = [Some(&self.frame_layout), group1, Some(&self.lightfield_layout), Some(&self.species_layout)];
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some(name), bind_group_layouts: &layouts, immediate_size: 0 });
        let mode_constant = [
            ("MODE", f64::from(match mode {
                TreeMode::Billboard => 1u32,
                TreeMode::Iterative => 2,
                TreeMode::Raycast => 3,
                TreeMode::Hybrid | TreeMode::Geometry => 4,
            })),
            ("ROLE", f64::from(role as u32)),
        ];
        // Meshes find the sun's path through their crowns in the shadow map where a species
        // in use has no light field (`PATH_FROM_MAP` in shaders/tree_mesh.wgsl).
        let mesh_constant = [("PATH_FROM_MAP", if self.meshes_read_map() { 1.0 } else { 0.0 })];
        let options = wgpu::PipelineCompilationOptions { constants: if geometry { &mesh_constant } else { &mode_constant }, ..Default::default() };
        let vertex_buffers = if geometry {
            vec![Some(vertex_layout()), Some(instance_layout())]
        } else if light {
            vec![]
        } else {
            vec![Some(instance_layout())]
        };
        let (vs, fs) = entry_points(mode, role, variant);
        // The forest pass has two colour targets: the frame's, which the cards' coverage pass
        // leaves unwritten, and the billboards' ids, which only that pass writes. Their light
        // has the frame's alone.
        let writes = |on: bool| if on { wgpu::ColorWrites::ALL } else { wgpu::ColorWrites::empty() };
        let colour = wgpu::ColorTargetState { write_mask: writes(variant != Variant::CardDepth), ..self.format.into() };
        let ids = wgpu::ColorTargetState { write_mask: writes(variant == Variant::CardDepth), ..CARD_ID_FORMAT.into() };
        let forest_targets = [Some(colour.clone()), Some(ids)];
        let light_targets = [Some(colour)];
        let targets: &[Option<wgpu::ColorTargetState>] = if shadow {
            &[]
        } else if light {
            &light_targets
        } else {
            &forest_targets
        };
        // Reversed z in the scene: nearer is greater. A card's coverage marks its species in
        // the stencil, where its light then runs.
        let (depth_format, depth_compare, depth_write) = match variant {
            Variant::Shadow => (crate::render::shadow::SHADOW_FORMAT, wgpu::CompareFunction::Less, true),
            Variant::Colour if light => (DEPTH_FORMAT, wgpu::CompareFunction::Always, false),
            _ => (DEPTH_FORMAT, wgpu::CompareFunction::Greater, true),
        };
        let stencil = match variant {
            Variant::CardDepth => stencil_state(wgpu::CompareFunction::Always, wgpu::StencilOperation::Replace),
            Variant::Colour if light => stencil_state(wgpu::CompareFunction::Equal, wgpu::StencilOperation::Keep),
            _ => wgpu::StencilState::default(),
        };
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(mode.name()),
            layout: Some(&layout),
            vertex: wgpu::VertexState { module: &module, entry_point: Some(vs), compilation_options: options.clone(), buffers: &vertex_buffers },
            // Impostors draw the far faces of their proxy cube, so the eye may be inside it; cards
            // (distant billboards) face the eye, so neither side is culled.
            primitive: wgpu::PrimitiveState { cull_mode: if geometry || card { None } else { Some(wgpu::Face::Front) }, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: depth_format,
                depth_write_enabled: Some(depth_write),
                depth_compare: Some(depth_compare),
                stencil,
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState { module: &module, entry_point: Some(fs), compilation_options: options, targets }),
            multiview_mask: None,
            cache: None,
        })
    }
}

/// The billboards' ids, which their coverage pass writes for their deferred light
/// (`CardIdOut` in shaders/cards.inc.wgsl).
pub(super) const CARD_ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Uint;

/// A stencil test by `compare` against the pass's reference, which on passing does `pass`
/// (writing only when it replaces).
fn stencil_state(compare: wgpu::CompareFunction, pass: wgpu::StencilOperation) -> wgpu::StencilState {
    let face = wgpu::StencilFaceState { compare, fail_op: wgpu::StencilOperation::Keep, depth_fail_op: wgpu::StencilOperation::Keep, pass_op: pass };
    let write_mask = if pass == wgpu::StencilOperation::Keep { 0 } else { 0xff };
    wgpu::StencilState { front: face, back: face, read_mask: 0xff, write_mask }
}

/// What a pipeline draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Variant {
    /// The trees' colour (for cards: their deferred light, where their coverage pass left
    /// the nearest of their species).
    Colour,
    /// A card's coverage: its depth, its id and its species' stencil mark, no colour.
    CardDepth,
    /// Depth only, from the sun into a shadow map.
    Shadow,
}

/// How trees cast into the shadow maps when drawn in `mode`: meshes as meshes, and every
/// impostor as a billboard on the silhouette card of the view nearest the sun. The map is
/// sampled where the sun enters a crown, outside it, so a caster needs its silhouette as the sun sees it, which the view
/// nearest the sun holds, and not the depth within the crown that the costly modes find
/// (measured: a hybrid caster costs some hundred times a card).
pub(super) fn caster_mode(mode: TreeMode) -> TreeMode {
    if mode == TreeMode::Geometry { TreeMode::Geometry } else { TreeMode::Billboard }
}

/// Whether the pipeline draws each tree as a card (4 corners, 6 indices) instead of the 36
/// vertices of its near proxy: billboards beyond the far distance, seen from far outside their spheres, face the
/// camera; billboards in the shadow map face the sun.
pub(super) fn card_proxy(mode: TreeMode, role: Role, shadow: bool) -> bool {
    mode == TreeMode::Billboard && (role == Role::Far || shadow)
}

/// The vertex and fragment entry points of the pipeline drawing `mode` in `role` for
/// `variant`. Only the main mode's trees write their depth (`fs_main` in impostor.wgsl); the
/// mid mode's (`fs_early`) and the billboards' cards keep the early depth test.
fn entry_points(mode: TreeMode, role: Role, variant: Variant) -> (&'static str, &'static str) {
    let shadow = variant == Variant::Shadow;
    match (mode == TreeMode::Geometry, shadow) {
        (true, false) => ("vs_scene", "fs_scene"),
        (true, true) => ("vs_scene", "fs_shadow_mesh"),
        (false, false) => match (card_proxy(mode, role, shadow), variant) {
            (true, Variant::CardDepth) => ("vs_card_depth", "fs_card_depth"),
            (true, _) => ("vs_card_light", "fs_card_light"),
            (false, _) if role == Role::Mid => ("vs_main", "fs_early"),
            (false, _) => ("vs_main", "fs_main"),
        },
        // Impostors cast as billboards (see `caster_mode`).
        (false, true) => ("vs_shadow_card", "fs_shadow_card"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether entry point `name` of `module` writes the fragment's depth.
    fn writes_depth(module: &naga::Module, name: &str) -> bool {
        let entry = module.entry_points.iter().find(|e| e.name == name).unwrap_or_else(|| panic!("no entry point {name}"));
        let Some(result) = &entry.function.result else {
            return false;
        };
        let depth = |b: &Option<naga::Binding>| matches!(b, Some(naga::Binding::BuiltIn(naga::BuiltIn::FragDepth)));
        match &module.types[result.ty].inner {
            naga::TypeInner::Struct { members, .. } => members.iter().any(|m| depth(&m.binding)),
            _ => depth(&result.binding),
        }
    }

    #[test]
    fn only_the_main_modes_trees_write_their_depth() {
        // A pipeline that writes its depth has llvmpipe test depth after its shader, so every
        // pixel of every proxy runs whole; the mid trees of a dense stand seen from 300 m
        // cost two thirds of its forest pass so.
        let source = crate::render::shaders::source("impostor");
        let module = naga::front::wgsl::parse_str(&source).unwrap();
        for mode in [TreeMode::Billboard, TreeMode::Iterative, TreeMode::Raycast, TreeMode::Hybrid] {
            for (role, depth) in [(Role::All, true), (Role::Near, true), (Role::Mid, false)] {
                let (_, fs) = entry_points(mode, role, Variant::Colour);
                assert_eq!(writes_depth(&module, fs), depth, "{mode:?} in {role:?}: {fs}");
            }
        }
        for variant in [Variant::Colour, Variant::CardDepth] {
            let (_, fs) = entry_points(TreeMode::Billboard, Role::Far, variant);
            assert!(!writes_depth(&module, fs), "the far billboards' {variant:?}: {fs}");
        }
    }
}
