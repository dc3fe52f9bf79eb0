//! Serving a cooked light field: texture arrays (one layer per view) with mipmaps, and the
//! views' camera frames, as group 1 of impostor.wgsl. Also `cook`, which bakes through the
//! cache.

use super::bake::{self, BakeSettings, LightFieldBake, COLOR_FORMAT, DATA_FORMAT};
use super::cache;
use super::silhouette::{alpha_cut, silhouette_extent, ReadableRows, TaperedCard};
use crate::forest::TreeModel;
use bytemuck::{Pod, Zeroable};
use half::f16;
use std::path::Path;
use std::time::Instant;
use wgpu::util::DeviceExt;

/// Keep in sync with `ViewFrame` in shaders/lightfield.inc.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct ViewFrame {
    right: [f32; 4],
    up: [f32; 4],
    back: [f32; 4],
}

/// How a light field was obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CookReport {
    /// Loaded from the cache rather than baked.
    pub from_cache: bool,
    /// Seconds spent (baking or loading).
    pub seconds: f64,
    /// GPU memory of its textures with mipmaps, bytes.
    pub texture_bytes: u64,
}

/// The light field of `model` with `settings`: from `cache_dir` when a bake of the same inputs
/// is there, else baked on `device` (and stored, when a cache is given).
pub fn cook(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    name: &str,
    model: &TreeModel,
    settings: BakeSettings,
    cache_dir: Option<&Path>,
) -> (LightFieldBake, CookReport) {
    let start = Instant::now();
    let file = cache_dir.map(|dir| cache::path(dir, name, &cache::key(model, &settings)));
    if let Some(f) = file.as_deref() {
        match cache::load(f, &settings) {
            cache::Cached::Hit(bake) => {
                let report = CookReport { from_cache: true, seconds: start.elapsed().as_secs_f64(), texture_bytes: bake.texture_bytes() };
                return (bake, report);
            }
            cache::Cached::Corrupt(why) => tracing::warn!("{}: the cached light field of {name} is corrupt ({why}): baking it again", f.display()),
            cache::Cached::Miss => {}
        }
    }
    let bake = bake::bake(device, queue, model, settings);
    if let Some(f) = &file
        && let Err(e) = cache::store(f, &bake)
    {
        tracing::warn!("could not cache the light field of {name} in {}: {e}", f.display());
    }
    let report = CookReport { from_cache: false, seconds: start.elapsed().as_secs_f64(), texture_bytes: bake.texture_bytes() };
    (bake, report)
}

/// sRGB byte → linear, and back.
pub(crate) fn srgb_to_linear(v: u8) -> f32 {
    let c = f32::from(v) / 255.0;
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}
fn linear_to_srgb(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let s = if c <= 0.0031308 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0).round() as u8
}

/// Level 0 of one view as the shaders read every level: colour, depth and δ premultiplied by
/// the coverage a (colour as sRGB-encoded linear c·a). The bake stores them straight; the
/// shaders blend views and filter texels premultiplied and divide by the blended coverage
/// (`shade`, `fs_card_light`, `sample_view`, `view_light_path`), which is right only for
/// premultiplied texels. Straight colour at a texel of coverage a came out 1/a too bright,
/// which at the coarse levels distant trees read made a stand seen from afar up to four times
/// brighter than from near; straight δ filtered with the empty texels' 1 around the crowns
/// made their sky term 1.8 times the light field's mean; straight depth filtered with the
/// empty texels' 1 (the sphere's far side) moved the surface back at every silhouette, and
/// at the coarse levels shortened the sun's path through the crown, so a distant tree read
/// more sunlit than a near one.
fn premultiplied(color: &[u8], data: &[u16], lut: &[f32; 256]) -> (Vec<u8>, Vec<u16>) {
    let coverage = |t: &[u8]| f32::from(t[3]) / 255.0;
    let c = color
        .chunks_exact(4)
        .flat_map(|t| {
            let a = coverage(t);
            [linear_to_srgb(lut[t[0] as usize] * a), linear_to_srgb(lut[t[1] as usize] * a), linear_to_srgb(lut[t[2] as usize] * a), t[3]]
        })
        .collect();
    let d = color
        .chunks_exact(4)
        .zip(data.chunks_exact(2))
        .flat_map(|(t, d)| {
            let times_coverage = |v: u16| f16::from_f32(coverage(t) * f16::from_bits(v).to_f32()).to_bits();
            [times_coverage(d[0]), times_coverage(d[1])]
        })
        .collect();
    (c, d)
}

/// The next mip level of one view (`premultiplied` colour, depth and δ in, and out): each
/// averaged (colour in linear light), as filtering four texels averages them, so that depth
/// over coverage is the covered texels' mean depth, weighed by their coverage.
fn downsample(color: &[u8], data: &[u16], side: usize, lut: &[f32; 256]) -> (Vec<u8>, Vec<u16>) {
    let half_side = (side / 2).max(1);
    let mut c_out = Vec::with_capacity(half_side * half_side * 4);
    let mut d_out = Vec::with_capacity(half_side * half_side * 2);
    for y in 0..half_side {
        for x in 0..half_side {
            let mut acc = [0.0f32; 4];
            let (mut depth, mut occ) = (0.0f32, 0.0f32);
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (sx, sy) = ((2 * x + dx).min(side - 1), (2 * y + dy).min(side - 1));
                let i = sy * side + sx;
                let a = f32::from(color[4 * i + 3]) / 255.0;
                for k in 0..3 {
                    acc[k] += lut[color[4 * i + k] as usize];
                }
                acc[3] += a;
                depth += f16::from_bits(data[2 * i]).to_f32();
                occ += f16::from_bits(data[2 * i + 1]).to_f32();
            }
            for v in &acc[..3] {
                c_out.push(linear_to_srgb(v / 4.0));
            }
            c_out.push((acc[3] / 4.0 * 255.0).round() as u8);
            d_out.push(f16::from_f32(depth / 4.0).to_bits());
            d_out.push(f16::from_f32(occ / 4.0).to_bits());
        }
    }
    (c_out, d_out)
}

/// View `view` of `bake` at every mip level the GPU holds, level 0 first, down to 1×1: each
/// (side, `premultiplied` colour, depth and δ). The shaders read these texels, and so does
/// what the CPU derives from them (`crown_light`).
pub(crate) fn view_levels(bake: &LightFieldBake, view: usize, lut: &[f32; 256]) -> Vec<(usize, Vec<u8>, Vec<u16>)> {
    let res = bake.settings.resolution as usize;
    let texels = res * res;
    let (color, data) = premultiplied(&bake.color[view * texels * 4..(view + 1) * texels * 4], &bake.data[view * texels * 2..(view + 1) * texels * 2], lut);
    let mut levels = vec![(res, color, data)];
    while let Some((side, color, data)) = levels.last().filter(|l| l.0 > 1) {
        let (c, d) = downsample(color, data, *side, lut);
        levels.push((side / 2, c, d));
    }
    levels
}

/// A light field on the GPU.
pub struct LightFieldTextures {
    /// Group 1 of impostor.wgsl.
    pub bind_group: wgpu::BindGroup,
    /// Mip levels per view.
    pub mip_levels: u32,
    /// Bytes of its textures, mipmaps included.
    pub bytes: u64,
}

/// The layout of group 1 of impostor.wgsl.
pub fn bind_group_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    let texture = |binding| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: true },
            view_dimension: wgpu::TextureViewDimension::D2Array,
            multisampled: false,
        },
        count: None,
    };
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("light field"),
        entries: &[
            texture(0),
            texture(1),
            wgpu::BindGroupLayoutEntry {
                binding: 2,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 3,
                // The vertex stage places the billboards' cards in their views' planes.
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only: true }, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            },
            wgpu::BindGroupLayoutEntry {
                binding: 4,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only: true }, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            },
            // The billboards' tapered cards (`TaperedCard`); the fragment stage too, where
            // tests/cards.rs clips square cards to them.
            wgpu::BindGroupLayoutEntry {
                binding: 5,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Storage { read_only: true }, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            },
        ],
    })
}

impl LightFieldTextures {
    /// Uploads `bake` with its mipmaps.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue, layout: &wgpu::BindGroupLayout, bake: &LightFieldBake) -> Self {
        let s: BakeSettings = bake.settings;
        let views = s.layout.count();
        let mip_levels = s.resolution.trailing_zeros() + 1;
        let texture = |label, format| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width: s.resolution, height: s.resolution, depth_or_array_layers: views },
                mip_level_count: mip_levels,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            })
        };
        let (color_tex, data_tex) = (texture("light field colour", COLOR_FORMAT), texture("light field data", DATA_FORMAT));
        let lut: [f32; 256] = std::array::from_fn(|i| srgb_to_linear(i as u8));
        // Per view, then per mip level: where the level can read as tree.
        let mut extents: Vec<[f32; 4]> = Vec::with_capacity(views as usize * mip_levels as usize);
        // Per view, then per mip level: the card of that level and the next.
        let mut cards: Vec<TaperedCard> = Vec::with_capacity(views as usize * mip_levels as usize);
        for v in 0..views as usize {
            let mut levels = Vec::with_capacity(mip_levels as usize);
            for (level, (side, color, data)) in view_levels(bake, v, &lut).into_iter().enumerate() {
                let level = level as u32;
                let write = |tex: &wgpu::Texture, bytes: &[u8]| {
                    queue.write_texture(
                        wgpu::TexelCopyTextureInfo { texture: tex, mip_level: level, origin: wgpu::Origin3d { x: 0, y: 0, z: v as u32 }, aspect: wgpu::TextureAspect::All },
                        bytes,
                        wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * side as u32), rows_per_image: None },
                        wgpu::Extent3d { width: side as u32, height: side as u32, depth_or_array_layers: 1 },
                    );
                };
                write(&color_tex, &color);
                extents.push(silhouette_extent(&color, side));
                write(&data_tex, bytemuck::cast_slice(&data));
                levels.push((side, color));
            }
            // A tree at level lod in [l, l + 1) reads level l or the next, at the cut of its
            // lod, at least the cut of l + 1.
            cards.extend((0..levels.len()).map(|l| {
                let cut = alpha_cut(l as f32 + 1.0);
                let next = (l + 1).min(levels.len() - 1);
                let (fine, coarse) = (&levels[l], &levels[next]);
                TaperedCard::fit(&[&ReadableRows::of(&fine.1, fine.0, cut), &ReadableRows::of(&coarse.1, coarse.0, cut)])
            }));
        }
        let frames: Vec<ViewFrame> = (0..views)
            .map(|v| {
                let b = s.layout.basis(v);
                let f = |d: glam::DVec3| [d.x as f32, d.y as f32, d.z as f32, 0.0];
                ViewFrame { right: f(b.right), up: f(b.up), back: f(b.back) }
            })
            .collect();
        let frames = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("light field views"),
            contents: bytemuck::cast_slice(&frames),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let extents = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("light field silhouettes"),
            contents: bytemuck::cast_slice(&extents),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let cards = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("light field cards"),
            contents: bytemuck::cast_slice(&cards),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("light field"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let array_view = |t: &wgpu::Texture| t.create_view(&wgpu::TextureViewDescriptor { dimension: Some(wgpu::TextureViewDimension::D2Array), ..Default::default() });
        let (cv, dv) = (array_view(&color_tex), array_view(&data_tex));
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("light field"),
            layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&cv) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&dv) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&sampler) },
                wgpu::BindGroupEntry { binding: 3, resource: frames.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 4, resource: extents.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 5, resource: cards.as_entire_binding() },
            ],
        });
        let bytes = crate::gpu::texture_bytes(&color_tex) + crate::gpu::texture_bytes(&data_tex);
        LightFieldTextures { bind_group, mip_levels, bytes }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsampling_keeps_coverage_premultiplies_colour_and_ignores_empty_texels() {
        let lut: [f32; 256] = std::array::from_fn(|i| srgb_to_linear(i as u8));
        // 2×2: one covered red texel at depth 0.25, three empty (depth 1).
        let color = [255, 0, 0, 255, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        let one = f16::from_f32(1.0).to_bits();
        let data = [f16::from_f32(0.25).to_bits(), f16::from_f32(0.5).to_bits(), one, one, one, one, one, one];
        let (color, data) = premultiplied(&color, &data, &lut);
        // Depth and δ premultiplied: the covered texel's 0.25 and 0.5, the empty ones' 1
        // counting for nothing.
        assert_eq!(f16::from_bits(data[0]).to_f32(), 0.25);
        assert_eq!(f16::from_bits(data[1]).to_f32(), 0.5);
        assert_eq!(f16::from_bits(data[2]).to_f32(), 0.0);
        assert_eq!(f16::from_bits(data[3]).to_f32(), 0.0);
        let (c, d) = downsample(&color, &data, 2, &lut);
        // A quarter of the red in linear light, premultiplied: what filtering four texels
        // gives, so that colour / coverage is the covered texel's own red again.
        assert_eq!(c, vec![linear_to_srgb(0.25), 0, 0, 64]);
        assert!((srgb_to_linear(c[0]) / (f32::from(c[3]) / 255.0) - 1.0).abs() < 0.02);
        // Depth over coverage is the covered texel's own again, not pushed back towards the
        // empty texels' far side.
        assert!((f16::from_bits(d[0]).to_f32() / (f32::from(c[3]) / 255.0) - 0.25).abs() < 0.005, "{d:?}");
        // δ over coverage is the covered texel's own again.
        assert!((f16::from_bits(d[1]).to_f32() / (f32::from(c[3]) / 255.0) - 0.5).abs() < 0.01, "{d:?}");
        assert_eq!(linear_to_srgb(srgb_to_linear(200)), 200);
    }
}
