//! Which trees each of the forest's pipelines draws this frame: the trees culled to the view
//! and the forest's fade, split by distance between the main, mid and far modes (the early
//! depth test's lists nearest first), the rectangle each species' billboards cover, and the
//! trees casting into each shadow map.

use super::far_switch::{self, FarSwitch, FADE_FROM};
use super::instances::TreeInstance;
use super::{light, pipelines, ForestPass, Role, SpeciesUniforms};
use crate::render::FrameInput;
use crate::scenario::ImpostorParams;
use crate::scene::Tree;
use crate::terrain::Frustum;

impl ForestPass {
    /// Uploads this frame's visible trees (of `trees`) and the reconstruction parameters;
    /// returns the number of trees to draw. Instance buffers grow as needed.
    #[allow(clippy::too_many_arguments)]
    pub fn prepare<'t>(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        trees: impl Iterator<Item = &'t Tree>,
        input: &FrameInput,
        view_proj: glam::DMat4,
        draw_distance: f64,
        params: &ImpostorParams,
        pixel_angle: f64,
        forest_fade: (f64, f64),
    ) -> u64 {
        let eye = input.camera.position;
        let sun_mu = input.sun.direction().z;
        let frustum = Frustum::from_view_proj(view_proj);
        let switch = FarSwitch::new(params, pixel_angle);
        let lod_on = self.pipelines.contains_key(&(self.impostor.far_mode, Role::Far)) && self.impostor.far_mode != self.mode;
        let mid_on = lod_on && switch.has_mid() && pipelines::wanted_mid(self.mode, &self.impostor);
        let mut near_lists: Vec<Vec<TreeInstance>> = vec![Vec::new(); self.species.len()];
        // With their distances: the mid and far modes keep early depth testing, so they draw
        // front to back.
        let mut mid_lists: Vec<Vec<(f64, TreeInstance)>> = vec![Vec::new(); self.species.len()];
        let mut far_lists: Vec<Vec<(f64, TreeInstance)>> = vec![Vec::new(); self.species.len()];
        let mut far_rects = vec![light::CoveredRect::EMPTY; self.species.len()];
        let projection = light::Projection::new(view_proj);
        if self.unwarmed {
            let (forward, _, _) = input.camera.basis();
            self.hidden_tree.upload(device, queue, &[TreeInstance::behind(forward)]);
        }
        let mut drawn = 0;
        for t in trees {
            let (centre, radius) = self.bounding_sphere(t, eye);
            let near = centre.length() - radius;
            let r = glam::DVec3::splat(radius);
            if near > draw_distance || !frustum.intersects_box(centre - r, centre + r) {
                continue;
            }
            let distance = centre.length();
            // The streamed tiles reach farther than the forest's fade, and from the air most of
            // their trees lie past it, where the shader would dither away every pixel.
            if far_switch::past_fade(distance, radius, forest_fade) {
                continue;
            }
            let instance = TreeInstance::of(t, eye);
            let crossfades = lod_on && self.species[t.species].lightfield.is_some();
            let switch_m = switch.distance_m(radius);
            drawn += 1;
            if !crossfades {
                near_lists[t.species].push(instance);
                continue;
            }
            // The main mode up to the first switch; the mid mode, when on, from its band to the
            // far switch; the far mode from its band on (the bands never overlap).
            let mid_m = if mid_on { switch.mid_distance_m(radius) } else { switch_m };
            if distance < mid_m {
                near_lists[t.species].push(instance);
            }
            if mid_on && distance > FADE_FROM * mid_m && distance < switch_m {
                mid_lists[t.species].push((distance, instance));
            }
            if distance > FADE_FROM * switch_m {
                far_lists[t.species].push((distance, instance));
                far_rects[t.species].add_sphere(&projection, centre, radius);
            }
        }
        for ((((s, near), mid), far), rect) in self.species.iter_mut().zip(&near_lists).zip(&mut mid_lists).zip(&mut far_lists).zip(far_rects) {
            s.light_rect = rect;
            s.near.upload(device, queue, near);
            s.mid.upload_sorted(device, queue, mid);
            s.far.upload_sorted(device, queue, far);
            s.crossfade = lod_on && s.lightfield.is_some();
            s.mid_drawn = mid_on && s.crossfade;
            // A species without a light field is drawn only as meshes, which read its sphere,
            // far field and fade; they read no views (its blank light field's are 1 texel).
            if s.lightfield.is_some() || s.blank.is_some() {
                let b = s.lightfield.as_ref().map_or(s.bounds, |(_, bake)| bake.bounds);
                let (views, resolution) = s.lightfield.as_ref().map_or((1, 1), |(_, bake)| (bake.settings.layout.n, bake.settings.resolution));
                let u = SpeciesUniforms {
                    sphere: [b.center.x, b.center.y, b.center.z, b.radius],
                    counts: [views, params.max_iterations, params.ray_steps, resolution],
                    params: [params.tolerance as f32, params.hybrid_threshold as f32, pixel_angle as f32, s.far_field.map_or(0.0, |f| f.sun_area(sun_mu)) as f32],
                    lod: [switch.far_distance_m as f32, switch.metres_per_radius as f32, forest_fade.0 as f32, forest_fade.1 as f32],
                    area: s.far_field.map_or([0.0; 4], |f| { let c = f.area_fit(); [c[0], c[1], c[2], 0.0] }),
                    mid: [switch.mid_metres_per_radius as f32, if s.mid_drawn { 1.0 } else { 0.0 }, 0.0, 0.0],
                };
                queue.write_buffer(&s.uniforms, 0, bytemuck::bytes_of(&u));
            }
        }
        drawn
    }

    /// Uploads the trees (of `trees`) that cast into shadow cascade `cascade`'s map while it
    /// draws the clip-space rectangles `pieces` (each x low, x high, y low, y high, the parts of
    /// its job that do not wrap across the texture's edges) of `sun_view_proj` (camera-relative,
    /// a map `extent_m` metres across), for the camera of `input`. Each piece gets the trees
    /// that reach into it, nearest the sun first: a tree is set up and binned only for the
    /// pieces it can darken, not for every piece of its band.
    #[allow(clippy::too_many_arguments)]
    pub fn prepare_casters<'t>(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        trees: impl Iterator<Item = &'t Tree>,
        input: &FrameInput,
        cascade: usize,
        sun_view_proj: glam::DMat4,
        extent_m: f64,
        pieces: &[(f64, f64, f64, f64)],
    ) {
        let eye = input.camera.position;
        // Clip space is two units across the map's `extent_m`.
        let to_clip = 2.0 / extent_m;
        // Per species and piece, with their depths from the sun: casters are drawn nearest
        // the sun first.
        let mut lists: Vec<Vec<Vec<(f64, TreeInstance)>>> = vec![vec![Vec::new(); pieces.len()]; self.species.len()];
        for t in trees {
            let (centre, radius) = self.bounding_sphere(t, eye);
            let p = sun_view_proj.project_point3(centre);
            let r = radius * to_clip;
            for (i, &(x0, x1, y0, y1)) in pieces.iter().enumerate() {
                if p.x >= x0 - r && p.x <= x1 + r && p.y >= y0 - r && p.y <= y1 + r {
                    lists[t.species][i].push((p.z, TreeInstance::of(t, eye)));
                }
            }
        }
        for (s, by_piece) in self.species.iter_mut().zip(&mut lists) {
            let mut all = Vec::new();
            s.caster_ranges[cascade].clear();
            for list in by_piece {
                list.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
                let start = all.len() as u32;
                all.extend(list.iter().map(|(_, t)| *t));
                s.caster_ranges[cascade].push(start..all.len() as u32);
            }
            s.casters[cascade].upload(device, queue, &all);
        }
    }

    /// Tree `t`'s bounding sphere, centre relative to world point `eye` and radius, metres.
    fn bounding_sphere(&self, t: &Tree, eye: glam::DVec3) -> (glam::DVec3, f64) {
        let bounds = self.species[t.species].bounds;
        let centre = t.base + glam::DVec3::Z * (f64::from(bounds.center.z) * t.height) - eye;
        (centre, f64::from(bounds.radius) * t.height)
    }
}
