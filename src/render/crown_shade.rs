//! The canopy layer's own-crown shade for this frame: each coverage channel's species'
//! sunlit tables (`lightfield::crown_light`) read at the frame's sun and τ, mixed by the
//! species' share of the channel, as a small 3D texture the terrain shader reads by view
//! zenith, azimuth from the sun, the stand's optical depth along the view and the mip level a
//! billboard would read at the pixel's distance: so that at every distance the canopy shows
//! what the billboards there show, wherever the impostor range ends.

use crate::forest::canopy::{channel_of, CHANNELS};
use crate::lightfield::crown_light::{analytic_sunlit, corners, density_depth, node, CrownLight, AZIMUTH_NODES, DENSITY_NODES, FIRST_LEVEL, LEVEL_NODES, SUN_NODES, VIEW_NODES};
use crate::lighting::luminance;
use glam::DVec3;
use half::f16;
use std::sync::Arc;

/// What the layer needs of one species for its crowns' own shade.
#[derive(Debug, Clone)]
pub struct CrownSpecies {
    /// Its sunlit tables (`None`: no light field; the analytic crown stands in).
    pub light: Option<Arc<CrownLight>>,
    /// Bounding radius, tree heights.
    pub radius: f32,
    /// Its light field's texels a side (0: none).
    pub resolution: u32,
    /// Its share of its channel's crowns (`CoverageMap::species_weight`; 0: none drawn).
    pub weight: f64,
}

/// What one frame's table depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrownFrame {
    /// Towards the sun.
    pub sun: DVec3,
    /// Extinction through a crown per tree height (`TreeLightDesc::tau`).
    pub tau: f64,
    /// Radians a pixel spans vertically (for the level factors only: the table does not
    /// depend on it).
    pub pixel_angle: f64,
}

/// The table on the GPU: AZIMUTH_NODES × VIEW_NODES × (LEVEL_NODES · DENSITY_NODES) texels,
/// one channel per coverage channel; the layers run through the densities of level
/// `FIRST_LEVEL`, then the next level's.
pub struct CrownShade {
    pub view: wgpu::TextureView,
    texture: wgpu::Texture,
    species: Vec<CrownSpecies>,
    /// The channels' crowns as the eye sees them, which the table's sun term is relative to.
    crowns: VisibleCrowns,
    /// Each channel's root-mean-square tree height, metres (0: no trees).
    heights: [f32; CHANNELS],
    last: Option<CrownFrame>,
    /// For the τ of the last frame, the table at each of the sun's zenith nodes: the sun
    /// moves every frame of a flight (the demo's 20 minutes in 20 s), and between nodes the
    /// table is linear in its cosine, so a frame only mixes two (evaluating the histograms
    /// afresh took 4 ms of CPU every fourth frame of the demo).
    by_sun: Option<(f64, Vec<Vec<[f32; CHANNELS]>>)>,
}

/// The move of the sun's zenith cosine that makes the table anew.
const SUN_MU_STEP: f64 = 2e-4;

/// Texels of the table.
pub const TEXELS: usize = AZIMUTH_NODES * VIEW_NODES * DENSITY_NODES * LEVEL_NODES;
/// Layers of the texture.
const LAYERS: u32 = (DENSITY_NODES * LEVEL_NODES) as u32;

impl CrownShade {
    /// The table for `species` (each channel's trees `heights` metres tall, its crowns seen
    /// as `crowns`), written at the first frame.
    pub fn new(device: &wgpu::Device, species: Vec<CrownSpecies>, heights: [f32; CHANNELS], crowns: VisibleCrowns) -> Self {
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("canopy crown shade"),
            size: wgpu::Extent3d { width: AZIMUTH_NODES as u32, height: VIEW_NODES as u32, depth_or_array_layers: LAYERS },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format: wgpu::TextureFormat::Rgba16Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        CrownShade { view: texture.create_view(&Default::default()), texture, species, crowns, heights, last: None, by_sun: None }
    }

    /// GPU memory of the table, bytes.
    pub fn texture_bytes(&self) -> u64 {
        crate::gpu::texture_bytes(&self.texture)
    }

    /// This frame's level factors (`level_scales`).
    pub fn level_scales(&self, frame: &CrownFrame) -> [f32; CHANNELS] {
        level_scales(&self.species, &self.heights, frame.pixel_angle)
    }

    /// Uploads the table for `frame` when its sun's zenith cosine or τ moved from the last
    /// table's (the table is linear in the sun's cosine between nodes 0.11 apart: a move of
    /// `SUN_MU_STEP` changes it by under 0.2 %); neither the sun's azimuth nor the view enters
    /// it. A new τ evaluates the histograms at every sun node first.
    pub fn write_frame(&mut self, queue: &wgpu::Queue, frame: CrownFrame) {
        if self.last.is_some_and(|last| (last.sun.z - frame.sun.z).abs() < SUN_MU_STEP && last.tau == frame.tau) {
            return;
        }
        self.last = Some(frame);
        if self.by_sun.as_ref().is_none_or(|(tau, _)| *tau != frame.tau) {
            let at_node = |k: usize| sunlit_table(&self.species, &self.crowns, &CrownFrame { sun: DVec3::new((1.0 - node(k, SUN_NODES).powi(2)).sqrt(), 0.0, node(k, SUN_NODES)), ..frame });
            self.by_sun = Some((frame.tau, (0..SUN_NODES).map(at_node).collect()));
        }
        let Some((_, nodes)) = &self.by_sun else { return };
        let table = between_sun_nodes(nodes, frame.sun.z);
        let bytes: Vec<u8> = table.iter().flat_map(|t| t.map(|v| f16::from_f32(v).to_bits().to_le_bytes())).flatten().collect();
        queue.write_texture(
            wgpu::TexelCopyTextureInfo { texture: &self.texture, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            &bytes,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(8 * AZIMUTH_NODES as u32), rows_per_image: Some(VIEW_NODES as u32) },
            wgpu::Extent3d { width: AZIMUTH_NODES as u32, height: VIEW_NODES as u32, depth_or_array_layers: LAYERS },
        );
    }
}

/// Per density node of `crown_light` (τ_v = `density_depth`), each channel's crowns as the
/// eye sees them: albedo red, green, blue and sky visibility δ, each one value per channel.
pub type VisibleCrowns = [[[f32; CHANNELS]; 4]; DENSITY_NODES];

/// A species' crowns as the eye sees them at density node `d`: `CrownLight::visible_crown`'s
/// mean over the view and level nodes (what is left by view and level, a few per cent, the
/// sunlit table carries: `sunlit_table`); `whole` (its far field's mean over whole views)
/// with no light field.
fn species_crown(s: &CrownSpecies, d: usize, whole: [f32; 4]) -> [f64; 4] {
    let Some(light) = &s.light else { return whole.map(f64::from) };
    let mut sum = [0.0; 4];
    for vk in 0..VIEW_NODES {
        for m in 0..LEVEL_NODES {
            let v = light.visible_crown(node(vk, VIEW_NODES), (FIRST_LEVEL + m) as f64, density_depth(d));
            (0..4).for_each(|k| sum[k] += v[k] / (VIEW_NODES * LEVEL_NODES) as f64);
        }
    }
    sum
}

/// Each channel's crowns as the eye sees them (`VisibleCrowns`), its `species` weighed by
/// their share; a channel with none keeps `whole`, as does a species with no light field.
pub fn visible_crowns(species: &[CrownSpecies], whole: &[[f32; CHANNELS]; 4]) -> VisibleCrowns {
    std::array::from_fn(|d| {
        let mut sum = [[0.0f64; CHANNELS]; 4];
        let mut weight = [0.0f64; CHANNELS];
        for (k, s) in species.iter().enumerate().filter(|(_, s)| s.weight > 0.0) {
            let c = channel_of(k);
            let v = species_crown(s, d, std::array::from_fn(|i| whole[i][c]));
            weight[c] += s.weight;
            (0..4).for_each(|i| sum[i][c] += s.weight * v[i]);
        }
        std::array::from_fn(|i| std::array::from_fn(|c| if weight[c] > 0.0 { (sum[i][c] / weight[c]) as f32 } else { whole[i][c] }))
    })
}

/// Layer m·DENSITY_NODES + d (level FIRST_LEVEL + m, density node d), row k (view zenith
/// cosine k/(VIEW_NODES − 1)), column a ((1 − cos Δφ)/2 = a/(AZIMUTH_NODES − 1)): each
/// channel's sun term relative to its `crowns` at that density node, its `species` weighed
/// by their share (1 where a channel has none): the sunlit fraction times the luminance of
/// the crown that view sees at that level over that of the channel's crowns (1 for a species
/// with no light field), so that the crowns' albedo times the table is the billboards' mean
/// sun term (its luminance; the colour is the density node's).
pub fn sunlit_table(species: &[CrownSpecies], crowns: &VisibleCrowns, frame: &CrownFrame) -> Vec<[f32; CHANNELS]> {
    let sun_mu = frame.sun.z;
    let mut sum = vec![[0.0f64; CHANNELS]; TEXELS];
    let mut weight = [0.0f64; CHANNELS];
    for (k, s) in species.iter().enumerate().filter(|(_, s)| s.weight > 0.0) {
        let c = channel_of(k);
        weight[c] += s.weight;
        for (i, texel) in sum.iter_mut().enumerate() {
            let (view_mu, cos_azimuth) = (node(i / AZIMUTH_NODES % VIEW_NODES, VIEW_NODES), 1.0 - 2.0 * node(i % AZIMUTH_NODES, AZIMUTH_NODES));
            let layer = i / (AZIMUTH_NODES * VIEW_NODES);
            let (level, tau_v) = ((FIRST_LEVEL + layer / DENSITY_NODES) as f64, density_depth(layer % DENSITY_NODES));
            let node_crown = &crowns[layer % DENSITY_NODES];
            let channel_luminance = luminance([0, 1, 2].map(|i| f64::from(node_crown[i][c])));
            let lit = match &s.light {
                Some(light) => {
                    let seen = light.visible_crown(view_mu, level, tau_v);
                    let relative = if channel_luminance > 0.0 { luminance([seen[0], seen[1], seen[2]]) / channel_luminance } else { 1.0 };
                    light.sunlit(view_mu, sun_mu, cos_azimuth, frame.tau, level, tau_v) * relative
                }
                None => analytic_sunlit(view_mu, sun_mu.max(0.0), cos_azimuth, frame.tau, f64::from(s.radius)),
            };
            texel[c] += s.weight * lit;
        }
    }
    sum.iter().map(|t| std::array::from_fn(|c| if weight[c] > 0.0 { (t[c] / weight[c]) as f32 } else { 1.0 })).collect()
}

/// The table for a sun of zenith cosine `sun_mu` (clamped to [0, 1]) from the tables at the
/// sun nodes, linear between the two around it as `CrownLight::sunlit` is.
pub fn between_sun_nodes(nodes: &[Vec<[f32; CHANNELS]>], sun_mu: f64) -> Vec<[f32; CHANNELS]> {
    let [(k0, w0), (k1, w1)] = corners(sun_mu, SUN_NODES);
    let (w0, w1) = (w0 as f32, w1 as f32);
    nodes[k0].iter().zip(&nodes[k1]).map(|(a, b)| std::array::from_fn(|c| w0 * a[c] + w1 * b[c])).collect()
}

/// Per channel, the factor k of the mip level log2(k · distance) a billboard of its species
/// reads at a distance (the shaders' `mip_level`: light-field texels per pixel), `heights` the
/// channels' tree heights, metres; its species' weighed mean (0: no light field).
pub fn level_scales(species: &[CrownSpecies], heights: &[f32; CHANNELS], pixel_angle: f64) -> [f32; CHANNELS] {
    let mut sum = [0.0f64; CHANNELS];
    let mut weight = [0.0f64; CHANNELS];
    for (k, s) in species.iter().enumerate().filter(|(_, s)| s.weight > 0.0 && s.resolution > 0) {
        let c = channel_of(k);
        let radius_m = f64::from(s.radius) * f64::from(heights[c]);
        if radius_m > 0.0 {
            sum[c] += s.weight * f64::from(s.resolution) * 0.5 * pixel_angle / radius_m;
            weight[c] += s.weight;
        }
    }
    std::array::from_fn(|c| if weight[c] > 0.0 { (sum[c] / weight[c]) as f32 } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(sun: DVec3) -> CrownFrame {
        CrownFrame { sun, tau: 10.0, pixel_angle: 0.002 }
    }

    #[test]
    fn channels_mix_their_species_by_share_and_an_empty_channel_is_lit() {
        let analytic = |radius, weight| CrownSpecies { light: None, radius, resolution: 0, weight };
        // Species 3 and 4 share channel 3 (`channel_of`); 0 to 2 are drawn nowhere.
        let species = [analytic(0.5, 0.0), analytic(0.5, 0.0), analytic(0.5, 0.0), analytic(0.5, 3.0), analytic(0.3, 1.0)];
        let sun = DVec3::new(0.6, 0.0, 0.8);
        let table = sunlit_table(&species, &visible_crowns(&species, &[[0.05; CHANNELS]; 4]), &frame(sun));
        assert_eq!(table.len(), TEXELS);
        for (i, t) in table.iter().enumerate() {
            let (view_mu, cos_azimuth) = ((i / AZIMUTH_NODES % VIEW_NODES) as f64 / 9.0, 1.0 - 2.0 * (i % AZIMUTH_NODES) as f64 / 9.0);
            let lit = |radius| analytic_sunlit(view_mu, 0.8, cos_azimuth, 10.0, radius);
            let expected = (3.0 * lit(0.5) + lit(0.3)) / 4.0;
            assert!((f64::from(t[3]) - expected).abs() < 1e-6, "texel {i}: {} against {expected}", t[3]);
            assert_eq!(&t[..3], &[1.0, 1.0, 1.0]);
        }
        // Looking down the sun's own direction: all lit; straight against it, through the crown.
        let down_sun = (VIEW_NODES - 2) * AZIMUTH_NODES;
        assert!(table[down_sun][3] > table[down_sun + AZIMUTH_NODES - 1][3]);
    }

    #[test]
    fn a_sun_between_nodes_mixes_the_two_around_it() {
        let nodes: Vec<Vec<[f32; CHANNELS]>> = (0..SUN_NODES).map(|k| vec![[k as f32, 1.0, 2.0, 3.0 * k as f32]; 2]).collect();
        let mid = between_sun_nodes(&nodes, (2.25) / (SUN_NODES - 1) as f64);
        assert!(mid.iter().all(|t| (t[0] - 2.25).abs() < 1e-5 && t[1] == 1.0 && (t[3] - 6.75).abs() < 1e-5), "{mid:?}");
        assert_eq!(between_sun_nodes(&nodes, 1.0)[0][0], (SUN_NODES - 1) as f32);
        assert_eq!(between_sun_nodes(&nodes, -0.3)[0][0], 0.0, "a sun under the horizon takes the horizon's");
    }

    #[test]
    fn the_level_factor_gives_the_level_billboards_read() {
        let s = |weight| CrownSpecies { light: None, radius: 0.5, resolution: 128, weight };
        // 64 texels a radius of 10 m, a pixel 2.4 m wide at 1.2 km: 15.4 texels a pixel.
        let k = level_scales(&[s(1.0), s(0.0)], &[20.0, 15.0, 0.0, 0.0], 0.002);
        assert!((f64::from(k[0]) * 1200.0 - 64.0 * 2.4 / 10.0).abs() < 1e-4, "{k:?}");
        assert_eq!(&k[1..], &[0.0, 0.0, 0.0], "a channel with no trees drawn has none");
    }
}
