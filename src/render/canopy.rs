//! The far forest on the GPU: the coverage map (`forest::canopy`) as a mipmapped texture and
//! each coverage channel's far-field statistics (`lightfield::far_field`), which the terrain
//! shader turns into a canopy layer beyond the impostors.

use super::crown_shade::{visible_crowns, CrownFrame, CrownShade, CrownSpecies, VisibleCrowns};
use crate::forest::canopy::{channel_of, CoverageMap, CHANNELS};
use crate::lightfield::far_field::FarField;
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

/// Keep in sync with `Canopy` in shaders/terrain.wgsl. Every vector holds one value per
/// coverage channel, so that the shader mixes the channels with dot products.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable, PartialEq)]
pub struct CanopyUniforms {
    /// The silhouette area of a tree of height 1 at view zenith cosine μ is
    /// area[0] + area[1]·μ + area[2]·μ² (`FarField::area_fit`).
    pub area: [[f32; 4]; 3],
    /// a(θ) / cos θ towards this frame's sun, and at 60° (the sky hemisphere's mean).
    pub sun_depth: [f32; 4],
    pub sky_depth: [f32; 4],
    /// 1 / h² (0: no trees), h the root-mean-square tree height, metres; and h.
    pub inv_height2: [f32; 4],
    pub height: [f32; 4],
    /// The crowns as the eye sees them at each density node of `crown_light` (τ_v = 0, 1, 3,
    /// 7, 15, 31): linear albedo red, green, blue and sky visibility δ (Ao)
    /// (`crown_shade::visible_crowns`).
    pub crowns: VisibleCrowns,
    /// x, y: the distances over which the impostors fade out and the canopy fades in.
    pub fade: [f32; 4],
    /// The density a texel value of 1 stands for (texels store √(density / scale)).
    pub density_scale: [f32; 4],
    /// k of the mip level log2(k · distance) the channel's billboards read (`crown_shade::
    /// level_scales`), for this frame.
    pub level_scale: [f32; 4],
}

/// Each channel's statistics: the far fields of the species summed into it, weighted by
/// their trees (`fields[k]` is species k's; `None`: it has no light field and adds nothing).
/// Also returns each channel's far field, for the per-frame sun depth.
pub fn canopy_uniforms(map: &CoverageMap, fields: &[Option<FarField>]) -> (CanopyUniforms, [Option<FarField>; CHANNELS]) {
    let mut u = CanopyUniforms::zeroed();
    let mut channel_fields = [None; CHANNELS];
    for c in 0..CHANNELS {
        let members: Vec<(FarField, f64)> = fields
            .iter()
            .enumerate()
            .filter(|(k, _)| channel_of(*k) == c)
            .filter_map(|(k, f)| f.map(|f| (f, map.species_weight.get(k).copied().unwrap_or(0.0))))
            .collect();
        if members.is_empty() {
            continue;
        }
        let f = FarField::mean(&members);
        let fit = f.area_fit();
        for (row, value) in u.area.iter_mut().zip(fit) {
            row[c] = value;
        }
        u.sky_depth[c] = f.sun_area(0.5) as f32;
        let (weight, trees): (f64, f64) = (0..fields.len())
            .filter(|&k| channel_of(k) == c)
            .map(|k| (map.species_weight.get(k).copied().unwrap_or(0.0), map.species_trees.get(k).copied().unwrap_or(0.0)))
            .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        let h = if trees > 0.0 { (weight / trees).sqrt() } else { 0.0 };
        u.height[c] = h as f32;
        u.inv_height2[c] = if h > 0.0 { (1.0 / (h * h)) as f32 } else { 0.0 };
        // Until the crowns' light fields are read (`CanopyLayer::new`), at every density the
        // far field's means over whole views.
        for node in &mut u.crowns {
            for k in 0..3 {
                node[k][c] = f.albedo[k];
            }
            node[3][c] = f.occlusion;
        }
        channel_fields[c] = Some(f);
    }
    (u, channel_fields)
}

/// The canopy layer's GPU resources (group 1, bindings 4–7, of the terrain pass).
pub struct CanopyLayer {
    pub view: wgpu::TextureView,
    pub sampler: wgpu::Sampler,
    pub uniforms: wgpu::Buffer,
    /// The statistics, for writing the sun and the fade each frame.
    values: CanopyUniforms,
    channel_fields: [Option<FarField>; CHANNELS],
    /// The crowns' own shade by view and sun, for this frame.
    pub crown: CrownShade,
    /// Whether any tree is on the map (else the terrain shader leaves the layer out).
    pub drawn: bool,
    pub texture_bytes: u64,
}

impl CanopyLayer {
    /// Uploads `map` with its mip chain and the channels' statistics; `crowns` gives each
    /// species' sunlit tables, asked for only when the layer is drawn (their weights are the
    /// map's).
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue, map: &CoverageMap, fields: &[Option<FarField>], crowns: impl FnOnce() -> Vec<CrownSpecies>) -> Self {
        let levels = mip_chain(map);
        let scale = density_scale(map);
        let size = wgpu::Extent3d { width: map.width as u32, height: map.height as u32, depth_or_array_layers: 1 };
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("canopy coverage"),
            size,
            mip_level_count: levels.len() as u32,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        for (level, (w, h, texels)) in levels.iter().enumerate() {
            let bytes: Vec<u8> = texels.iter().flat_map(|t| encode(t, &scale)).collect();
            queue.write_texture(
                wgpu::TexelCopyTextureInfo { texture: &texture, mip_level: level as u32, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
                &bytes,
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * *w as u32), rows_per_image: None },
                wgpu::Extent3d { width: *w as u32, height: *h as u32, depth_or_array_layers: 1 },
            );
        }
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("canopy coverage"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let (mut values, channel_fields) = canopy_uniforms(map, fields);
        values.density_scale = scale;
        for (c, f) in channel_fields.iter().enumerate().filter(|(c, _)| values.height[*c] > 0.0) {
            let f = f.expect("a channel with trees has statistics");
            tracing::info!(
                "far forest channel {c}: crown albedo ({:.3}, {:.3}, {:.3}), sky visibility {:.2}, silhouette {:.3} (from above) to {:.3} (from the side) tree heights², trees {:.1} m tall",
                f.albedo[0], f.albedo[1], f.albedo[2], f.occlusion, f.area_by_zenith[0], f.area_by_zenith[9], values.height[c]
            );
        }
        let drawn = map.density.iter().any(|d| d.iter().any(|&v| v > 0.0)) && values.height.iter().any(|&h| h > 0.0);
        let species = if drawn {
            let mut species = crowns();
            for (k, s) in species.iter_mut().enumerate() {
                s.weight = if fields.get(k).is_some_and(Option::is_some) { map.species_weight.get(k).copied().unwrap_or(0.0) } else { 0.0 };
            }
            species
        } else {
            Vec::new()
        };
        values.crowns = visible_crowns(&species, &values.crowns[0]);
        for c in (0..CHANNELS).filter(|&c| drawn && values.height[c] > 0.0) {
            let dense = values.crowns[4];
            tracing::info!("far forest channel {c}: its crowns seen in a stand of τ_v 15: albedo ({:.3}, {:.3}, {:.3}), sky visibility {:.2}", dense[0][c], dense[1][c], dense[2][c], dense[3][c]);
        }
        let crown = CrownShade::new(device, species, values.height, values.crowns);
        let uniforms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("canopy"),
            contents: bytemuck::bytes_of(&values),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        CanopyLayer { texture_bytes: crate::gpu::texture_bytes(&texture) + crown.texture_bytes(), view: texture.create_view(&Default::default()), sampler, uniforms, values, channel_fields, crown, drawn }
    }

    /// Sets the frame's sun and crown light (`crown`) and where the impostors fade out (from,
    /// to, metres from the eye): the canopy fades in across the same band, so that the forest
    /// hands over instead of ending.
    pub fn write_frame(&mut self, queue: &wgpu::Queue, crown: CrownFrame, from_m: f64, to_m: f64) {
        let sun_mu = crown.sun.z;
        if self.drawn {
            self.crown.write_frame(queue, crown);
        }
        let mut v = self.values;
        v.level_scale = self.crown.level_scales(&crown);
        v.fade = [from_m as f32, to_m as f32, 0.0, 0.0];
        for (c, f) in self.channel_fields.iter().enumerate() {
            v.sun_depth[c] = f.map_or(0.0, |f| f.sun_area(sun_mu) as f32);
        }
        if v != self.values {
            self.values = v;
            queue.write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&self.values));
        }
    }
}

/// Each channel's largest density (1 where it has none): the texture stores density / scale.
fn density_scale(map: &CoverageMap) -> [f32; CHANNELS] {
    std::array::from_fn(|c| {
        let most = map.density.iter().map(|d| d[c]).fold(0.0f32, f32::max);
        if most > 0.0 { most } else { 1.0 }
    })
}

/// A texel as 8-bit square roots of its densities over the channels' scales: the sampler
/// filters 8-bit texels fastest on llvmpipe, and the square root keeps sparse stands (a
/// hundredth of the densest) at 26 levels instead of 3.
fn encode(texel: &[f32; CHANNELS], scale: &[f32; CHANNELS]) -> [u8; CHANNELS] {
    std::array::from_fn(|c| ((texel[c] / scale[c]).clamp(0.0, 1.0).sqrt() * 255.0).round() as u8)
}

/// The map's levels: level 0, then each a box filter of the one before over each texel's
/// footprint (`footprints`: density averages, so the mean over any area stays), down to 1×1.
fn mip_chain(map: &CoverageMap) -> Vec<(usize, usize, Vec<[f32; CHANNELS]>)> {
    let mut levels = vec![(map.width, map.height, map.density.clone())];
    while let Some((w, h, prev)) = levels.last().filter(|(w, h, _)| *w > 1 || *h > 1) {
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let (along_x, along_y) = (footprints(*w, nw), footprints(*h, nh));
        let mut next = vec![[0.0f32; CHANNELS]; nw * nh];
        for (j, rows) in along_y.iter().enumerate() {
            for (i, columns) in along_x.iter().enumerate() {
                let mut sum = [0.0f32; CHANNELS];
                for &(y, wy) in rows {
                    for &(x, wx) in columns {
                        for (s, v) in sum.iter_mut().zip(prev[y * w + x]) {
                            *s += wx * wy * v;
                        }
                    }
                }
                next[j * nw + i] = sum;
            }
        }
        levels.push((nw, nh, next));
    }
    levels
}

/// For each of the `to` texels of the next level along one axis, the texels of the `from` of
/// this one that its footprint covers, with the share of the footprint each covers (summing
/// to 1). The GPU sizes a level by halving and rounding down, so a texel of the next level
/// spans `from / to` texels: 2 where `from` is even, a little more where it is odd. Averaging
/// two by two would leave the odd last texel out, and draw each coarser level's forest a
/// little past where it stands (up to a texel of the level before, at the far edge).
fn footprints(from: usize, to: usize) -> Vec<Vec<(usize, f32)>> {
    let span = from as f64 / to as f64;
    (0..to)
        .map(|i| {
            let (lo, hi) = (i as f64 * span, (i + 1) as f64 * span);
            (lo.floor() as usize..(hi.ceil() as usize).min(from))
                .map(|x| (x, ((hi.min(x as f64 + 1.0) - lo.max(x as f64)) / span) as f32))
                .filter(|&(_, w)| w > 0.0)
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    fn map(w: usize, h: usize, value: impl Fn(usize, usize) -> f32) -> CoverageMap {
        CoverageMap {
            width: w,
            height: h,
            origin: DVec2::ZERO,
            texel_m: DVec2::splat(32.0),
            density: (0..w * h).map(|k| [value(k % w, k / w), 0.0, 0.0, 0.0]).collect(),
            species_weight: vec![400.0, 0.0],
            species_trees: vec![1.0, 0.0],
            counted: true,
        }
    }

    #[test]
    fn the_mip_chain_keeps_the_mean_density_to_one_texel() {
        let m = map(8, 4, |i, j| (i * 3 + j) as f32);
        let levels = mip_chain(&m);
        assert_eq!(levels.iter().map(|l| (l.0, l.1)).collect::<Vec<_>>(), vec![(8, 4), (4, 2), (2, 1), (1, 1)]);
        let mean = |t: &[[f32; 4]]| t.iter().map(|v| v[0]).sum::<f32>() / t.len() as f32;
        for l in &levels {
            assert!((mean(&l.2) - mean(&m.density)).abs() < 1e-4);
        }
    }

    /// An odd-sized map keeps its mean at every level, and a forest in its last column stays
    /// at the far edge of the coarser levels. Averaged two by two, the 5×3 map's last column
    /// and row were left out: its level 1 read no forest at all.
    #[test]
    fn odd_sized_levels_keep_the_last_column_and_row() {
        let m = map(5, 3, |i, j| if i == 4 || j == 2 { 1.0 } else { 0.0 });
        let levels = mip_chain(&m);
        assert_eq!(levels.iter().map(|l| (l.0, l.1)).collect::<Vec<_>>(), vec![(5, 3), (2, 1), (1, 1)]);
        let mean = |t: &[[f32; 4]]| t.iter().map(|v| v[0]).sum::<f32>() / t.len() as f32;
        for l in &levels {
            assert!((mean(&l.2) - mean(&m.density)).abs() < 1e-5, "level {}×{}: {:?}", l.0, l.1, l.2);
        }
        // Level 1's right texel spans columns 2.5..5: its share of the forest column is 0.4,
        // the bottom row a third of each; the left texel, columns 0..2.5, holds only the row.
        let level1 = &levels[1].2;
        assert!((level1[0][0] - 1.0 / 3.0).abs() < 1e-5 && (level1[1][0] - (0.4 + 0.6 / 3.0)).abs() < 1e-5, "{level1:?}");
    }

    #[test]
    fn footprints_share_each_texel_out_whole() {
        for (from, to) in [(8, 4), (9, 4), (939, 469), (3, 1), (1, 1)] {
            let f = footprints(from, to);
            assert_eq!(f.len(), to);
            for row in &f {
                assert!((row.iter().map(|&(_, w)| w).sum::<f32>() - 1.0).abs() < 1e-5, "{from}→{to}: {row:?}");
            }
            // Every source texel counts in all as much as every other: from/to of a target.
            let mut total = vec![0.0f64; from];
            for row in &f {
                for &(x, w) in row {
                    total[x] += f64::from(w);
                }
            }
            assert!(total.iter().all(|&t| (t - to as f64 / from as f64).abs() < 1e-5), "{from}→{to}: {total:?}");
        }
    }

    #[test]
    fn texels_decode_to_their_density_within_a_level() {
        let m = map(4, 1, |i, _| [0.0, 0.3, 3.0, 30.0][i]);
        let scale = density_scale(&m);
        assert_eq!(scale, [30.0, 1.0, 1.0, 1.0]);
        for t in &m.density {
            let e = encode(t, &scale)[0];
            let back = (f32::from(e) / 255.0).powi(2) * scale[0];
            let step = 2.0 * (t[0] / 30.0).sqrt().max(1.0 / 255.0) / 255.0 * 30.0;
            assert!((back - t[0]).abs() <= step, "{} decodes to {back}", t[0]);
        }
    }

    #[test]
    fn channels_take_their_species_statistics_and_their_mean_height() {
        let f = FarField { area_by_zenith: [0.25; 10], albedo: [0.05, 0.08, 0.03], occlusion: 0.7, radius: 0.55 };
        let (u, fields) = canopy_uniforms(&map(1, 1, |_, _| 1.0), &[Some(f), None]);
        assert!((u.area[0][0] - 0.25).abs() < 1e-5 && u.area[1][0].abs() < 1e-5 && u.area[2][0].abs() < 1e-5);
        assert!(u.crowns.iter().all(|node| [node[0][0], node[1][0], node[2][0], node[3][0]] == [0.05, 0.08, 0.03, 0.7]));
        assert!((u.sky_depth[0] - 0.5).abs() < 1e-6);
        // 400 m² of squared height for one tree: 20 m tall.
        assert_eq!((u.height[0], u.inv_height2[0]), (20.0, 1.0 / 400.0));
        assert_eq!((u.height[1], u.crowns[0][0][1]), (0.0, 0.0));
        assert!(fields[0].is_some() && fields[1].is_none());
    }
}
