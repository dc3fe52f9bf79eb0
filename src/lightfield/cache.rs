//! The on-disk cache of cooked light fields, keyed by a hash of everything a bake depends on:
//! the model's vertices, indices and texture, the bake settings and the format version.

use super::bake::{BakeSettings, LightFieldBake};
use super::views::ViewLayout;
use crate::forest::{Bounds, TreeModel};
use glam::Vec3;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Bumped whenever the bake's output or the file's layout changes for the same inputs
/// (2: the payload's SHA-256 at the end).
const FORMAT_VERSION: u32 = 2;
const MAGIC: &[u8; 8] = b"SYLVALF\0";
/// Bytes of the header (magic, four words, the bounds) and of the checksum that ends a file.
const HEADER_BYTES: usize = 40;
const CHECKSUM_BYTES: usize = 32;

/// What the cache holds for a bake.
#[derive(Debug, PartialEq)]
pub enum Cached {
    /// A whole bake of these settings.
    Hit(LightFieldBake),
    /// No file, or one of another format version or settings: bake, quietly.
    Miss,
    /// A file that is not what it says: the reason. Bake again, and say so.
    Corrupt(String),
}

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
    let checksum = Sha256::digest(&bytes[MAGIC.len()..]);
    bytes.extend_from_slice(&checksum);
    // Write then rename, so a crash never leaves a truncated bake under the real name; the
    // temporary name is this writer's own, so that two processes (or threads) storing the same
    // bake at once each rename a whole file, and the entry is valid whichever lands last.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = file.with_extension(format!("{}-{n}.partial", std::process::id()));
    std::fs::write(&tmp, bytes).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })?;
    std::fs::rename(&tmp, file)
}

/// Reads the cached bake made with `settings` from `file`.
pub fn load(file: &Path, settings: &BakeSettings) -> Cached {
    let bytes = match std::fs::read(file) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Cached::Miss,
        Err(e) => return Cached::Corrupt(format!("cannot read it: {e}")),
    };
    let word = |i: usize| bytes.get(8 + 4 * i..12 + 4 * i).map(|b| u32::from_le_bytes(b.try_into().unwrap()));
    let float = |i: usize| word(i).map_or(f32::NAN, f32::from_bits);
    if bytes.get(..8) != Some(MAGIC.as_slice()) || bytes.len() < HEADER_BYTES + CHECKSUM_BYTES {
        return Cached::Corrupt(format!("not a sylva light field ({} bytes, no header)", bytes.len()));
    }
    let (found_version, n, resolution, depth_bits) = (word(0), word(1), word(2), word(3));
    if found_version != Some(FORMAT_VERSION) {
        return Cached::Miss;
    }
    let found = BakeSettings { layout: ViewLayout { n: n.unwrap_or(0) }, resolution: resolution.unwrap_or(0), depth_bits: depth_bits.unwrap_or(0) };
    if found != *settings {
        return Cached::Miss;
    }
    let texels = settings.layout.count() as usize * (settings.resolution as usize).pow(2);
    if bytes.len() != HEADER_BYTES + texels * 8 + CHECKSUM_BYTES {
        return Cached::Corrupt(format!("{} bytes where these settings make {}", bytes.len(), HEADER_BYTES + texels * 8 + CHECKSUM_BYTES));
    }
    let (payload, checksum) = bytes.split_at(bytes.len() - CHECKSUM_BYTES);
    if Sha256::digest(&payload[MAGIC.len()..]).as_slice() != checksum {
        return Cached::Corrupt("its checksum does not match its contents".into());
    }
    let bounds = Bounds { center: Vec3::new(float(4), float(5), float(6)), radius: float(7) };
    let (color, data) = payload[HEADER_BYTES..].split_at(texels * 4);
    Cached::Hit(LightFieldBake {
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
        assert_eq!(load(&file, &s), Cached::Miss, "no file");
        store(&file, &bake).unwrap();
        assert_eq!(load(&file, &s), Cached::Hit(bake));
        assert_eq!(load(&file, &BakeSettings { resolution: 32, ..s }), Cached::Miss);
        std::fs::write(&file, b"SYLVALF\0garbage").unwrap();
        assert!(matches!(load(&file, &s), Cached::Corrupt(_)));
        std::fs::remove_file(file).ok();
    }

    fn sample_bake() -> LightFieldBake {
        let s = BakeSettings { layout: ViewLayout { n: 1 }, resolution: 16, depth_bits: 16 };
        let texels = 5 * 16 * 16;
        LightFieldBake {
            settings: s,
            bounds: Bounds { center: Vec3::new(0.0, 0.0, 0.5), radius: 0.7 },
            color: (0..texels * 4).map(|i| (i * 7) as u8).collect(),
            data: (0..texels * 2).map(|i| (i * 3) as u16).collect(),
        }
    }

    #[test]
    fn flipped_or_cut_bytes_are_corruption_not_a_bake() {
        let bake = sample_bake();
        let file = std::env::temp_dir().join(format!("sylva-cache-corrupt-{}.lightfield", std::process::id()));
        store(&file, &bake).unwrap();
        let whole = std::fs::read(&file).unwrap();
        // 8 bytes flipped in the middle of the payload: the header still reads right.
        let mut flipped = whole.clone();
        let mid = flipped.len() / 2;
        for b in &mut flipped[mid..mid + 8] {
            *b ^= 0xff;
        }
        std::fs::write(&file, &flipped).unwrap();
        assert_eq!(load(&file, &bake.settings), Cached::Corrupt("its checksum does not match its contents".into()));
        // A flipped bit in the bounds, in the checksum itself, or a file cut short.
        for (at, len) in [(28, 1), (whole.len() - 1, 1)] {
            let mut bad = whole.clone();
            bad[at] ^= 1 << len;
            std::fs::write(&file, &bad).unwrap();
            assert!(matches!(load(&file, &bake.settings), Cached::Corrupt(_)), "byte {at}");
        }
        std::fs::write(&file, &whole[..whole.len() - 100]).unwrap();
        assert!(matches!(load(&file, &bake.settings), Cached::Corrupt(m) if m.contains("bytes where")));
        std::fs::write(&file, &whole).unwrap();
        assert_eq!(load(&file, &bake.settings), Cached::Hit(bake));
        std::fs::remove_file(file).ok();
    }

    #[test]
    fn writers_storing_one_entry_at_once_leave_it_valid() {
        let bake = sample_bake();
        let file = std::env::temp_dir().join(format!("sylva-cache-race-{}.lightfield", std::process::id()));
        std::thread::scope(|scope| {
            for _ in 0..4 {
                scope.spawn(|| {
                    for _ in 0..10 {
                        store(&file, &bake).unwrap();
                        assert_eq!(load(&file, &bake.settings), Cached::Hit(bake.clone()), "every read of the entry is whole");
                    }
                });
            }
        });
        assert_eq!(load(&file, &bake.settings), Cached::Hit(bake));
        let dir = std::fs::read_dir(std::env::temp_dir()).unwrap();
        let stem = file.file_stem().unwrap().to_string_lossy().into_owned();
        assert!(dir.filter_map(Result::ok).all(|e| !(e.file_name().to_string_lossy().starts_with(&stem) && e.file_name().to_string_lossy().ends_with(".partial"))), "no temporary file left");
        std::fs::remove_file(file).ok();
    }
}
