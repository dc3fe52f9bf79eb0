//! Tree models from Wavefront OBJ files (with their MTL materials and diffuse textures).

use super::model::{MeshBuilder, TreeModel};
use crate::scenario::UpAxis;
use glam::Vec3;
use std::path::{Path, PathBuf};

/// Meshes with more triangles than this are refused (an impostor exists to avoid them).
pub const MAX_TRIANGLES: usize = 4_000_000;

/// Why a mesh could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The OBJ, its MTL or a texture could not be read or parsed.
    #[error("{path}: {message}", path = .path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The mesh has no triangles, or too many.
    #[error("{path}: {triangles} triangles; a tree needs between 1 and {MAX_TRIANGLES}", path = .path.display())]
    TriangleCount {
        /// The OBJ file.
        path: PathBuf,
        /// Triangles found.
        triangles: usize,
    },
}

/// Largest side of a material texture sylva decodes (its header is read first).
pub const MAX_TEXTURE_SIDE: u32 = 8192;

/// Loads an OBJ (triangulated), converting `up` to z up, normalised to height 1. Faces
/// without a material get `color`; each material keeps its diffuse colour and its own diffuse
/// texture (`map_Kd`), with alpha from its `map_d` where it has one, else from the texture's
/// alpha. The textures are packed into one (see `atlas`).
pub fn load_obj(path: &Path, up: UpAxis, color: Vec3) -> Result<TreeModel, ModelError> {
    let unreadable = |p: &Path, e: &dyn std::fmt::Display| ModelError::Unreadable { path: p.to_owned(), message: e.to_string() };
    let options = tobj::LoadOptions { triangulate: true, single_index: true, ..Default::default() };
    let dir = path.parent().unwrap_or(Path::new("."));
    // Material libraries are read here, as tobj's own loader would read them (against the
    // OBJ's folder), so that a damaged one is refused by its line before tobj parses it.
    let damaged = std::cell::RefCell::new(None);
    let load_mtl = |name: &Path| {
        let file = dir.join(name);
        let bytes = std::fs::read(&file).map_err(|_| tobj::LoadError::OpenFileFailed)?;
        if let Err(e) = check_material_colours(&file, &bytes) {
            *damaged.borrow_mut() = Some(e);
            return Err(tobj::LoadError::MaterialParseError);
        }
        tobj::load_mtl_buf(&mut bytes.as_slice())
    };
    let obj = std::fs::File::open(path).map_err(|e| unreadable(path, &e))?;
    let (models, materials) = tobj::load_obj_buf(&mut std::io::BufReader::new(obj), &options, load_mtl).map_err(|e| unreadable(path, &e))?;
    if let Some(e) = damaged.into_inner() {
        return Err(e);
    }
    // A missing MTL is not fatal: the faces take the species' colour.
    let materials = materials.unwrap_or_default();
    let triangles: usize = models.iter().map(|m| m.mesh.indices.len() / 3).sum();
    if triangles == 0 || triangles > MAX_TRIANGLES {
        return Err(ModelError::TriangleCount { path: path.to_owned(), triangles });
    }
    // Each material's texture, and its tile in the atlas.
    let mut textures = Vec::new();
    let mut tile_of = vec![None; materials.len()];
    for (k, m) in materials.iter().enumerate() {
        if let Some(t) = material_texture(dir, m)? {
            tile_of[k] = Some(textures.len());
            textures.push(t);
        }
    }
    let (texture, tiles) = super::atlas::pack(&textures).ok_or_else(|| {
        unreadable(path, &format!("{} material textures do not fit in one {side}² texture even at one texel each", textures.len(), side = super::atlas::MAX_ATLAS_SIDE))
    })?;
    let mut mesh = MeshBuilder::default();
    for model in &models {
        let m = &model.mesh;
        let material = m.material_id.and_then(|i| materials.get(i));
        let albedo = material.and_then(|mat| mat.diffuse).map_or(color, Vec3::from);
        let vertices = m.positions.len() / 3;
        // A texture coordinate per vertex, or none: a damaged file can hold fewer.
        let tile = m.material_id.and_then(|i| tile_of.get(i).copied().flatten()).map(|t| tiles[t]).filter(|_| m.texcoords.len() >= 2 * vertices);
        let textured = tile.is_some();
        if let Some(&bad) = m.indices.iter().find(|&&i| i as usize >= vertices) {
            return Err(unreadable(path, &format!("a face of `{}` refers to vertex {} of its {vertices}", model.name, bad + 1)));
        }
        let base = mesh.vertices.len() as u32;
        for (k, p) in m.positions.chunks_exact(3).enumerate() {
            let p = match up {
                UpAxis::Y => Vec3::new(p[0], -p[2], p[1]),
                UpAxis::Z => Vec3::new(p[0], p[1], p[2]),
            };
            let uv = tile.map_or([0.0, 0.0], |t| t.map([m.texcoords[2 * k], 1.0 - m.texcoords[2 * k + 1]]));
            mesh.vertex(p, uv, albedo, textured);
        }
        for t in m.indices.chunks_exact(3) {
            mesh.triangle(base + t[0], base + t[1], base + t[2]);
        }
    }
    let mut model = mesh.finish(texture);
    model.normalize();
    Ok(model)
}

/// A material's texture: its diffuse texture (white where it has none), with the alpha of its
/// dissolve texture (`map_d`, by luminance) where it has one; None without either.
fn material_texture(dir: &Path, m: &tobj::Material) -> Result<Option<image::RgbaImage>, ModelError> {
    let open = |name: &str| -> Result<image::DynamicImage, ModelError> {
        let file = dir.join(name);
        let unreadable = |e: &dyn std::fmt::Display| ModelError::Unreadable { path: file.clone(), message: e.to_string() };
        let (w, h) = image::image_dimensions(&file).map_err(|e| unreadable(&e))?;
        if w > MAX_TEXTURE_SIDE || h > MAX_TEXTURE_SIDE {
            return Err(unreadable(&format!("{w}×{h} texels, more than {MAX_TEXTURE_SIDE} on a side")));
        }
        image::open(&file).map_err(|e| unreadable(&e))
    };
    let colour = m.diffuse_texture.as_deref().map(open).transpose()?.map(|i| i.to_rgba8());
    let alpha = m.dissolve_texture.as_deref().map(open).transpose()?.map(|i| i.to_luma8());
    Ok(match (colour, alpha) {
        (None, None) => None,
        (Some(c), None) => Some(c),
        (colour, Some(a)) => {
            let mut c = colour.unwrap_or_else(|| image::RgbaImage::from_pixel(a.width(), a.height(), image::Rgba([255; 4])));
            // The mask at the colour's size, so that each texel takes the mask under it.
            let a = if a.dimensions() == c.dimensions() { a } else { image::imageops::resize(&a, c.width(), c.height(), image::imageops::FilterType::Triangle) };
            for (p, q) in c.pixels_mut().zip(a.pixels()) {
                p[3] = q[0];
            }
            Some(c)
        }
    })
}

/// Checks that every colour of the MTL file `mtl` (its `bytes`: `Ka`, `Kd`, `Ks`, `Ke`) has
/// three numbers. tobj 4.0 panics on one with fewer (it unwraps the three it takes), so a
/// damaged material file is refused here first, by its line.
fn check_material_colours(mtl: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    for (k, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let line = String::from_utf8_lossy(line);
        let mut words = line.split_whitespace();
        if let Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) = words.next() {
            let numbers = words.take(3).filter(|w| w.parse::<f32>().is_ok()).count();
            if numbers < 3 {
                return Err(ModelError::Unreadable { path: mtl.to_owned(), message: format!("line {}: `{key}` needs three numbers (r g b)", k + 1) });
            }
        }
    }
    Ok(())
}

/// The files an OBJ draws on besides itself: its material libraries (`mtllib`) and their
/// diffuse and dissolve textures (`map_Kd`, `map_d`), resolved as [`load_obj`] resolves them (against the OBJ's
/// folder). Files that cannot be read are listed but not looked into: a watcher should still
/// see them appear.
pub fn companion_files(obj: &Path) -> Vec<PathBuf> {
    let dir = obj.parent().unwrap_or(Path::new("."));
    let names = |file: &Path, keyword: &str| -> Vec<PathBuf> {
        let bytes = std::fs::read(file).unwrap_or_default();
        bytes
            .split(|&b| b == b'\n')
            .filter_map(|line| {
                let line = String::from_utf8_lossy(line);
                let rest = line.trim().strip_prefix(keyword)?;
                // A keyword followed by a name (not a longer keyword such as `map_Kd_x`).
                rest.starts_with(char::is_whitespace).then(|| dir.join(rest.trim()))
            })
            .collect()
    };
    let libraries = names(obj, "mtllib");
    let textures: Vec<PathBuf> = libraries.iter().flat_map(|mtl| [names(mtl, "map_Kd"), names(mtl, "map_d")].concat()).collect();
    libraries.into_iter().chain(textures).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bunny_loads_upright() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/bunny_public_domain.obj");
        let m = load_obj(&path, UpAxis::Y, Vec3::splat(0.6)).unwrap();
        assert_eq!(m.triangle_count(), 3674);
        let top = m.vertices.iter().map(|v| v.position[2]).fold(f32::MIN, f32::max);
        assert!((top - 1.0).abs() < 1e-5);
    }

    #[test]
    fn materials_and_textures_come_from_the_mtl() {
        let dir = std::env::temp_dir().join(format!("sylva-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        image::RgbaImage::from_pixel(4, 2, image::Rgba([10, 200, 30, 255])).save(dir.join("leaf.png")).unwrap();
        std::fs::write(dir.join("card.mtl"), "newmtl leaf\nKd 0.5 0.8 0.2\nmap_Kd leaf.png\nnewmtl bark\nKd 0.3 0.2 0.1\n").unwrap();
        std::fs::write(
            dir.join("card.obj"),
            "mtllib card.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 0 2\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
             usemtl leaf\nf 1/1 2/2 3/3\nusemtl bark\nf 1/1 2/2 4/4\n",
        )
        .unwrap();
        let m = load_obj(&dir.join("card.obj"), UpAxis::Z, Vec3::ONE).unwrap();
        assert_eq!(companion_files(&dir.join("card.obj")), [dir.join("card.mtl"), dir.join("leaf.png")]);
        std::fs::remove_dir_all(&dir).ok();
        // The leaf texture, 4×2 with a border of its edge, packed into an 8×4 atlas.
        assert_eq!(m.texture.dimensions(), (8, 4));
        assert!(m.texture.pixels().any(|p| p.0 == [10, 200, 30, 255]));
        assert_eq!(m.triangle_count(), 2);
        let textured: Vec<_> = m.vertices.iter().filter(|v| v.textured > 0.5).collect();
        assert!(!textured.is_empty() && textured.iter().all(|v| v.albedo == [0.5, 0.8, 0.2]));
        assert!(m.vertices.iter().any(|v| v.textured < 0.5 && v.albedo == [0.3, 0.2, 0.1]));
    }

    #[test]
    fn damaged_files_are_errors_not_panics() {
        let dir = std::env::temp_dir().join(format!("sylva-obj-damaged-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        image::RgbaImage::from_pixel(2, 2, image::Rgba([10, 200, 30, 255])).save(dir.join("leaf.png")).unwrap();
        let load = |mtl: &str, obj: &str| {
            std::fs::write(dir.join("t.mtl"), mtl).unwrap();
            std::fs::write(dir.join("t.obj"), obj).unwrap();
            load_obj(&dir.join("t.obj"), UpAxis::Z, Vec3::ONE).map(|m| m.triangle_count()).map_err(|e| e.to_string())
        };
        let mtl = "newmtl leaf\nKd 0.5 0.8 0.2\nmap_Kd leaf.png\n";
        let faces = "usemtl leaf\nf 1/1 2/2 3/3\n";
        assert_eq!(load(mtl, &format!("mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 0 1\n{faces}")), Ok(1));
        // A colour cut short (tobj would unwrap it), named by its line.
        let e = load("newmtl leaf\nKd 0.5\n", "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 0 1\nusemtl leaf\nf 1 2 3\n").unwrap_err();
        assert!(e.contains("t.mtl") && e.contains("line 2: `Kd` needs three numbers"), "{e}");
        // Fewer texture coordinates than vertices: drawn untextured, not read past their end.
        let mixed = "mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 0 1\nv 0 1 1\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl leaf\nf 1/1 2/2 3/3\nf 1 3 4\n";
        assert!(load(mtl, mixed).is_ok_and(|n| n == 2) || load(mtl, mixed).is_err(), "{:?}", load(mtl, mixed));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_mesh_without_materials_has_no_companions() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/bunny_public_domain.obj");
        assert!(companion_files(&path).is_empty());
        assert!(companion_files(Path::new("no/such.obj")).is_empty());
    }

    #[test]
    fn a_missing_or_empty_file_is_an_error() {
        assert!(load_obj(Path::new("no/such.obj"), UpAxis::Y, Vec3::ONE).is_err());
        let empty = std::env::temp_dir().join(format!("sylva-empty-{}.obj", std::process::id()));
        std::fs::write(&empty, "# nothing\n").unwrap();
        assert!(matches!(load_obj(&empty, UpAxis::Y, Vec3::ONE), Err(ModelError::TriangleCount { .. })));
    }
}
