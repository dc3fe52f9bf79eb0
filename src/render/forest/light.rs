//! The distant billboards' deferred light: the target of ids their coverage pass writes, the
//! stencil mark of each species, the rectangle of the picture each species' billboards cover,
//! and the `forest_light` pass that lights the marked pixels.

use super::{pipelines, ForestPass, InstanceList, Role};
use crate::budget::{PassProbe, PassWork};
use crate::scenario::TreeMode;
use glam::{DMat4, DVec2, DVec3};

/// The target of the billboards' ids (`CARD_ID_FORMAT`), and its size.
pub(super) struct CardIds {
    pub(super) size: (u32, u32),
    pub(super) view: wgpu::TextureView,
}

impl CardIds {
    pub(super) fn new(device: &wgpu::Device, size: (u32, u32)) -> Self {
        let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING;
        let texture = crate::render::frame_texture(device, "billboard ids", (size.0.max(1), size.1.max(1)), pipelines::CARD_ID_FORMAT, usage);
        CardIds { size, view: texture.create_view(&Default::default()) }
    }
}

/// The layout of the billboards' deferred light's inputs (`card_depth`, `card_ids` and
/// `card_instances` in shaders/cards.inc.wgsl).
pub(super) fn card_light_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let texture = |binding, sample_type| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture { sample_type, view_dimension: wgpu::TextureViewDimension::D2, multisampled: false },
        count: None,
    };
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("billboard light"),
        entries: &[
            texture(0, wgpu::TextureSampleType::Depth),
            texture(1, wgpu::TextureSampleType::Uint),
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only: true }, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            },
        ],
    })
}

/// The stencil mark of species `k`'s billboards: 1 + k (0 is no billboard; the scenario
/// holds at most `MAX_SPECIES`, within the stencil's 8 bits).
pub(super) fn stencil_mark(k: usize) -> u32 {
    const _: () = assert!(crate::scenario::MAX_SPECIES < NO_MARK as usize);
    k as u32 + 1
}

/// A stencil value no species' mark takes.
const NO_MARK: u32 = 255;

/// A camera-relative view-projection, with how far each clip coordinate can move over a cube
/// of unit half-side: the projection is linear, so over a cube each coordinate ranges over the
/// centre's ± the half-side times the absolute row sums of the matrix's first three columns.
pub(super) struct Projection {
    view_proj: DMat4,
    spread: glam::DVec4,
}

impl Projection {
    pub(super) fn new(view_proj: DMat4) -> Self {
        Projection { view_proj, spread: view_proj.x_axis.abs() + view_proj.y_axis.abs() + view_proj.z_axis.abs() }
    }
}

/// The part of the picture, in normalised device coordinates, that a set of bounding spheres
/// may cover: their light needs no pixel outside it. llvmpipe bins a full-screen triangle
/// into every tile of the picture and tests the stencil of every stamp, so each species'
/// light is scissored to its billboards' rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct CoveredRect {
    min: DVec2,
    max: DVec2,
}

impl CoveredRect {
    pub(super) const EMPTY: CoveredRect = CoveredRect { min: DVec2::splat(f64::INFINITY), max: DVec2::splat(f64::NEG_INFINITY) };

    /// Grows the rectangle by the sphere at camera-relative `centre` of `radius`, as
    /// `projection` projects it: by the bounds of its surrounding cube's projection, or to
    /// the whole picture when the cube reaches the eye's plane.
    pub(super) fn add_sphere(&mut self, projection: &Projection, centre: DVec3, radius: f64) {
        let m = projection.view_proj * centre.extend(1.0);
        let spread = projection.spread * radius;
        let (w_lo, w_hi) = (m.w - spread.w, m.w + spread.w);
        if w_lo <= 1e-6 {
            *self = CoveredRect { min: DVec2::splat(-1.0), max: DVec2::splat(1.0) };
            return;
        }
        let bound = |v: f64, s: f64| {
            let (lo, hi) = (v - s, v + s);
            (lo / if lo < 0.0 { w_lo } else { w_hi }, hi / if hi > 0.0 { w_lo } else { w_hi })
        };
        let (x0, x1) = bound(m.x, spread.x);
        let (y0, y1) = bound(m.y, spread.y);
        self.min = self.min.min(DVec2::new(x0, y0));
        self.max = self.max.max(DVec2::new(x1, y1));
    }

    /// The rectangle in a picture of `size` pixels (x, y from the top left, width, height),
    /// a pixel wider each side than the projection for the rasteriser's rounding; `None` when
    /// it holds no pixel of the picture.
    pub(super) fn pixels(&self, size: (u32, u32)) -> Option<[u32; 4]> {
        let (w, h) = (f64::from(size.0), f64::from(size.1));
        let lo = DVec2::new((self.min.x + 1.0) * 0.5 * w, (1.0 - self.max.y) * 0.5 * h).floor() - 1.0;
        let hi = DVec2::new((self.max.x + 1.0) * 0.5 * w, (1.0 - self.min.y) * 0.5 * h).ceil() + 1.0;
        let lo = lo.clamp(DVec2::ZERO, DVec2::new(w, h));
        let hi = hi.clamp(DVec2::ZERO, DVec2::new(w, h));
        (hi.x > lo.x && hi.y > lo.y).then(|| [lo.x as u32, lo.y as u32, (hi.x - lo.x) as u32, (hi.y - lo.y) as u32])
    }
}

/// A species' billboards to light: the species, its card list and its pipeline's key.
pub(super) type CardDraw<'a> = (usize, &'a InstanceList, (TreeMode, Role));

impl ForestPass {
    /// Records `forest_light`: for each species of `cards`, one full-screen triangle, its
    /// stencil test `Equal` to the species' mark and scissored to its billboards' rectangle,
    /// that lights the pixels its cards kept (the ids in `ids`, the depth of `targets`); while
    /// the pipelines are unwarmed, each light pipeline once more on a pixel it leaves alone.
    pub(super) fn record_light(
        &self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        targets: &crate::render::RenderTargets<'_>,
        frame_bind_group: &wgpu::BindGroup,
        ids: &CardIds,
        cards: &[CardDraw<'_>],
        probe: Option<PassProbe<'_>>,
    ) -> PassWork {
        let mut pass = crate::render::begin_scene_pass(encoder, "forest_light", targets, crate::render::DepthUse::default(), None, probe);
        pass.set_bind_group(0, frame_bind_group, &[]);
        let origin = targets.viewport.map_or((0, 0), |[x, y, _, _]| (x, y));
        for &(k, list, key) in cards {
            let s = &self.species[k];
            let Some([x, y, w, h]) = s.light_rect.pixels(targets.view_size()) else {
                continue;
            };
            pass.set_scissor_rect(origin.0 + x, origin.1 + y, w, h);
            pass.set_bind_group(1, &self.light_inputs(device, targets, ids, list), &[]);
            s.bind(&mut pass, false);
            pass.set_stencil_reference(stencil_mark(k));
            pass.set_pipeline(&self.pipelines[&key]);
            pass.draw(0..3, 0..1);
        }
        if self.unwarmed {
            // As `ForestPass::warm_up`: each light pipeline drawn once per species on one pixel
            // whose stencil no species marks, so that none is compiled in mid-flight.
            pass.set_scissor_rect(origin.0, origin.1, 1, 1);
            pass.set_bind_group(1, &self.light_inputs(device, targets, ids, &self.hidden_tree), &[]);
            pass.set_stencil_reference(NO_MARK);
            let lights = self.pipelines.iter().filter(|(key, _)| super::pipelines::card_proxy(key.0, key.1, false));
            for (_, pipeline) in lights {
                pass.set_pipeline(pipeline);
                for s in &self.species {
                    if s.bind(&mut pass, false) {
                        pass.draw(0..3, 0..1);
                    }
                }
            }
        }
        pass.finish()
    }

    /// The light's inputs (group 1) for the billboards of `list`.
    fn light_inputs(&self, device: &wgpu::Device, targets: &crate::render::RenderTargets<'_>, ids: &CardIds, list: &InstanceList) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("billboard light"),
            layout: &self.card_light_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(targets.depth.depth_only()) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&ids.view) },
                wgpu::BindGroupEntry { binding: 2, resource: list.buffer.as_entire_binding() },
            ],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> DMat4 {
        // Looking north from the origin, z up, 90° vertical field of view, square picture.
        let view = DMat4::look_at_rh(DVec3::ZERO, DVec3::Y, DVec3::Z);
        DMat4::perspective_rh(90f64.to_radians(), 1.0, 0.5, 10_000.0) * view
    }

    #[test]
    fn a_sphere_ahead_covers_the_pixels_around_its_centre_and_little_more_than_its_cube() {
        let mut rect = CoveredRect::EMPTY;
        assert_eq!(rect.pixels((100, 100)), None, "nothing added: no pixel");
        // 100 m ahead, radius 10: its cube spans ±10/90…±10/110 of the picture's half-width.
        rect.add_sphere(&Projection::new(camera()), DVec3::new(0.0, 100.0, 0.0), 10.0);
        let [x, y, w, h] = rect.pixels((100, 100)).unwrap();
        assert!(x <= 44 && x + w >= 56 && y <= 44 && y + h >= 56, "{x} {y} {w} {h} holds the sphere's outline (±5 px)");
        assert!(x >= 41 && x + w <= 59 && y >= 41 && y + h <= 59, "{x} {y} {w} {h} little wider than its cube's projection (±6.1 px) and a pixel");
    }

    #[test]
    fn rectangles_grow_by_each_sphere_and_clamp_to_the_picture() {
        let mut rect = CoveredRect::EMPTY;
        rect.add_sphere(&Projection::new(camera()), DVec3::new(-50.0, 100.0, 0.0), 1.0);
        rect.add_sphere(&Projection::new(camera()), DVec3::new(50.0, 100.0, 20.0), 1.0);
        let [x, y, w, h] = rect.pixels((200, 100)).unwrap();
        // x: 50 m left and right of 100 m ahead (±0.5 of the half-width); y: from the horizon up.
        assert!(x <= 50 && x + w >= 150 && x >= 45 && x + w <= 155, "{x} {w}");
        assert!(y <= 40 && y + h >= 50 && y >= 35 && y + h <= 55, "{y} {h}");
        // A sphere past the picture's edge is clamped to it.
        rect.add_sphere(&Projection::new(camera()), DVec3::new(500.0, 100.0, 0.0), 1.0);
        let [x, _, w, _] = rect.pixels((200, 100)).unwrap();
        assert_eq!(x + w, 200);
    }

    #[test]
    fn a_sphere_at_or_behind_the_eye_covers_the_whole_picture() {
        for centre in [DVec3::new(0.0, -100.0, 0.0), DVec3::new(0.0, 0.5, 0.0)] {
            let mut rect = CoveredRect::EMPTY;
            rect.add_sphere(&Projection::new(camera()), centre, 2.0);
            assert_eq!(rect.pixels((64, 48)), Some([0, 0, 64, 48]), "{centre}");
        }
        // Wholly off the picture: no pixel.
        let mut rect = CoveredRect::EMPTY;
        rect.add_sphere(&Projection::new(camera()), DVec3::new(1000.0, 100.0, 0.0), 1.0);
        assert_eq!(rect.pixels((64, 48)), None);
    }
}
