//! The on-disk cache of cooked light fields, keyed by a hash of everything a bake depends on:
//! the model's vertices, indices and texture, the bake settings and the format version.

use super::bake::{BakeSettings, LightFieldBake};
use super::views::ViewLayout;
use crate::forest::{Bounds, TreeModel};
use glam::Vec3;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Bumped whenever the bake's output changes for the same inputs.
const FORMAT_VERSION: u32 = 1;
const MAGIC: &[u8; 8] = b"SYLVALF\0";

/// The cache key of a bake: hex SHA-256 of its inputs.
pub fn key(model: &TreeModel, settings: &BakeSettings) -> String {
    let mut h = Sha256::new();
    h.update(FORMAT_VERSION.to_le_bytes());
    h.update(bytemuck::cast_slice(&model.vertices));
    h.update(bytemuck::cast_slice(&model.indices));
    h.update(model.texture.width().to_le_bytes());
    h.update(model.texture.as_raw());
    for v in [settings.layout.n, settings.resolution, settings.depth_bits] {
        h.update(v.to_le_bytes());
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The file a bake is cached in.
pub fn path(dir: &Path, species: &str, key: &str) -> PathBuf {
    let safe: String = species.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    dir.join(format!("{safe}-{}.lightfield", &key[..16]))
}

/// Writes a bake (directory created as needed).
pub fn store(file: &Path, bake: &LightFieldBake) -> std::io::Result<()> {
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let s = &bake.settings;
    let mut bytes = Vec::with_capacity(64 + bake.color.len() + 2 * bake.data.len());
    bytes.extend_from_slice(MAGIC);
    for v in [FORMAT_VERSION, s.layout.n, s.resolution, s.depth_bits] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    for v in [bake.bounds.center.x, bake.bounds.center.y, bake.bounds.center.z, bake.bounds.radius] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    bytes.extend_from_slice(&bake.color);
    bytes.extend_from_slice(bytemuck::cast_slice(&bake.data));
    // Write then rename, so a crash never leaves a truncated bake under the real name.
    let tmp = file.with_extension("partial");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(tmp, file)
}

/// Reads a cached bake made with `settings`; `None` if it is absent or does not match.
pub fn load(file: &Path, settings: &BakeSettings) -> Option<LightFieldBake> {
    let bytes = std::fs::read(file).ok()?;
    let word = |i: usize| bytes.get(8 + 4 * i..12 + 4 * i).map(|b| u32::from_le_bytes(b.try_into().unwrap()));
    let float = |i: usize| word(i).map(f32::from_bits);
    if bytes.get(..8)? != MAGIC || word(0)? != FORMAT_VERSION {
        return None;
    }
    let found = BakeSettings { layout: ViewLayout { n: word(1)? }, resolution: word(2)?, depth_bits: word(3)? };
    if found != *settings {
        return None;
    }
    let bounds = Bounds { center: Vec3::new(float(4)?, float(5)?, float(6)?), radius: float(7)? };
    let texels = settings.layout.count() as usize * (settings.resolution as usize).pow(2);
    let body = bytes.get(40..)?;
    if body.len() != texels * 8 {
        return None;
    }
    let (color, data) = body.split_at(texels * 4);
    Some(LightFieldBake {
        settings: *settings,
        bounds,
        color: color.to_vec(),
        data: data.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::model::MeshBuilder;

    fn tiny_model(z: f32) -> TreeModel {
        let mut b = MeshBuilder::default();
        let (p, q, r) = (b.vertex(Vec3::ZERO, [0.0; 2], Vec3::ONE, false), b.vertex(Vec3::X, [0.0; 2], Vec3::ONE, false), b.vertex(Vec3::new(0.0, 0.0, z), [0.0; 2], Vec3::ONE, false));
        b.triangle(p, q, r);
        b.finish(image::RgbaImage::new(1, 1))
    }

    #[test]
    fn keys_change_with_the_model_and_the_settings() {
        let s = BakeSettings { layout: ViewLayout { n: 4 }, resolution: 16, depth_bits: 16 };
        let k = key(&tiny_model(1.0), &s);
        assert_eq!(k, key(&tiny_model(1.0), &s));
        assert_ne!(k, key(&tiny_model(2.0), &s));
        assert_ne!(k, key(&tiny_model(1.0), &BakeSettings { depth_bits: 8, ..s }));
    }

    #[test]
    fn a_bake_round_trips_and_a_mismatch_is_a_miss() {
        let s = BakeSettings { layout: ViewLayout { n: 1 }, resolution: 16, depth_bits: 16 };
        let texels = 5 * 16 * 16;
        let bake = LightFieldBake {
            settings: s,
            bounds: Bounds { center: Vec3::new(0.0, 0.0, 0.5), radius: 0.7 },
            color: (0..texels * 4).map(|i| i as u8).collect(),
            data: (0..texels * 2).map(|i| i as u16).collect(),
        };
        let file = std::env::temp_dir().join(format!("sylva-cache-test-{}.lightfield", std::process::id()));
        store(&file, &bake).unwrap();
        assert_eq!(load(&file, &s), Some(bake));
        assert_eq!(load(&file, &BakeSettings { resolution: 32, ..s }), None);
        std::fs::write(&file, b"SYLVALF\0garbage").unwrap();
        assert_eq!(load(&file, &s), None);
        std::fs::remove_file(file).ok();
    }
}
