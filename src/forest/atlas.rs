//! A model's material textures packed into one texture, so that a tree's bark and leaves keep
//! their own pictures while the bake and the scene bind a single texture.
//!
//! Each texture gets a tile with a one-texel border copied from its edge, and a texture
//! coordinate (u, v) of the material maps to its tile's inner rectangle: filtered bilinearly at
//! the tile's edge, the border gives exactly what `ClampToEdge` gives on the texture alone,
//! which is how sylva samples a model's texture.

use image::RgbaImage;

/// Largest side of the packed texture: 4096² texels are 64 MiB; larger sets of textures are
/// halved until they fit.
pub const MAX_ATLAS_SIDE: u32 = 4096;

/// Where a texture lies in the atlas, in the atlas's texture coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tile {
    /// Texture coordinate of the texture's (0, 0) corner.
    pub offset: [f32; 2],
    /// Texture coordinate span of the texture's (1, 1).
    pub scale: [f32; 2],
}

impl Tile {
    /// The atlas coordinate of the texture's coordinate `uv`, held within the texture as
    /// `ClampToEdge` holds it.
    pub fn map(&self, uv: [f32; 2]) -> [f32; 2] {
        [self.offset[0] + uv[0].clamp(0.0, 1.0) * self.scale[0], self.offset[1] + uv[1].clamp(0.0, 1.0) * self.scale[1]]
    }
}

/// Packs `textures` in rows (tallest first) into one texture; returns it and each texture's
/// tile, in the order given. With no textures, a 1×1 white texture and no tiles. None when so
/// many textures do not fit even at one texel each (more than 1.8 million).
pub fn pack(textures: &[RgbaImage]) -> Option<(RgbaImage, Vec<Tile>)> {
    if textures.is_empty() {
        return Some((RgbaImage::from_pixel(1, 1, image::Rgba([255; 4])), Vec::new()));
    }
    let mut scaled: Vec<RgbaImage> = textures.to_vec();
    loop {
        if let Some(packed) = try_pack(&scaled) {
            return Some(packed);
        }
        if scaled.iter().all(|t| t.dimensions() == (1, 1)) {
            return None;
        }
        // Too large: halve every texture and pack again (each side stays at least 1).
        scaled = scaled.iter().map(|t| image::imageops::resize(t, (t.width() / 2).max(1), (t.height() / 2).max(1), image::imageops::FilterType::Triangle)).collect();
    }
}

/// Shelf packing within `MAX_ATLAS_SIDE`, or None when the textures do not fit.
fn try_pack(textures: &[RgbaImage]) -> Option<(RgbaImage, Vec<Tile>)> {
    let padded = |t: &RgbaImage| (t.width() + 2, t.height() + 2);
    let area: u64 = textures.iter().map(|t| u64::from(padded(t).0) * u64::from(padded(t).1)).sum();
    let widest = textures.iter().map(|t| padded(t).0).max().unwrap_or(1);
    let width = widest.max((area as f64).sqrt().ceil() as u32).next_power_of_two();
    if width > MAX_ATLAS_SIDE {
        return None;
    }
    let mut order: Vec<usize> = (0..textures.len()).collect();
    order.sort_by_key(|&k| std::cmp::Reverse(textures[k].height()));
    let mut corners = vec![(0u32, 0u32); textures.len()];
    let (mut x, mut y, mut row) = (0u32, 0u32, 0u32);
    for &k in &order {
        let (w, h) = padded(&textures[k]);
        if x + w > width {
            (x, y, row) = (0, y + row, 0);
        }
        corners[k] = (x, y);
        x += w;
        row = row.max(h);
    }
    let height = y + row;
    if height > MAX_ATLAS_SIDE {
        return None;
    }
    let mut atlas = RgbaImage::new(width, height);
    let tiles = textures
        .iter()
        .zip(&corners)
        .map(|(t, &(x0, y0))| {
            let (w, h) = (t.width(), t.height());
            for py in 0..h + 2 {
                for px in 0..w + 2 {
                    // The border repeats the edge texel.
                    let sx = px.saturating_sub(1).min(w - 1);
                    let sy = py.saturating_sub(1).min(h - 1);
                    atlas.put_pixel(x0 + px, y0 + py, *t.get_pixel(sx, sy));
                }
            }
            let (aw, ah) = (width as f32, height as f32);
            Tile { offset: [(x0 + 1) as f32 / aw, (y0 + 1) as f32 / ah], scale: [w as f32 / aw, h as f32 / ah] }
        })
        .collect();
    Some((atlas, tiles))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(w: u32, h: u32, c: [u8; 4]) -> RgbaImage {
        RgbaImage::from_pixel(w, h, image::Rgba(c))
    }

    /// The atlas texel under atlas coordinate `uv` (nearest).
    fn at(atlas: &RgbaImage, uv: [f32; 2]) -> [u8; 4] {
        let x = ((uv[0] * atlas.width() as f32) as u32).min(atlas.width() - 1);
        let y = ((uv[1] * atlas.height() as f32) as u32).min(atlas.height() - 1);
        atlas.get_pixel(x, y).0
    }

    #[test]
    fn each_texture_keeps_its_own_texels_and_a_border_of_its_edge() {
        let bark = solid(8, 32, [120, 80, 40, 255]);
        let mut leaves = solid(16, 16, [30, 140, 20, 255]);
        leaves.put_pixel(0, 0, image::Rgba([30, 140, 20, 0]));
        let (atlas, tiles) = pack(&[bark.clone(), leaves.clone()]).unwrap();
        assert_eq!(tiles.len(), 2);
        for (t, img) in tiles.iter().zip([&bark, &leaves]) {
            for (u, v) in [(0.5, 0.5), (0.99, 0.01), (0.01, 0.99)] {
                let x = ((u * img.width() as f32) as u32).min(img.width() - 1);
                let y = ((v * img.height() as f32) as u32).min(img.height() - 1);
                assert_eq!(at(&atlas, t.map([u, v])), img.get_pixel(x, y).0, "{t:?} at ({u}, {v})");
            }
            // Beyond the texture, clamped to its edge as ClampToEdge would.
            assert_eq!(at(&atlas, t.map([3.0, 0.5])), at(&atlas, t.map([0.999, 0.5])));
        }
        // The leaves' cut-out texel and the one-texel border beside it.
        assert_eq!(at(&atlas, tiles[1].map([0.0, 0.0]))[3], 0);
    }

    #[test]
    fn textures_too_large_together_are_halved_until_they_fit() {
        let big = vec![solid(4096, 4096, [1, 2, 3, 255]), solid(4096, 64, [9, 9, 9, 255])];
        let (atlas, tiles) = pack(&big).unwrap();
        assert!(atlas.width() <= MAX_ATLAS_SIDE && atlas.height() <= MAX_ATLAS_SIDE, "{}×{}", atlas.width(), atlas.height());
        assert_eq!(at(&atlas, tiles[0].map([0.5, 0.5])), [1, 2, 3, 255]);
        assert_eq!(at(&atlas, tiles[1].map([0.5, 0.5])), [9, 9, 9, 255]);
        assert_eq!(pack(&[]).unwrap().0.dimensions(), (1, 1));
    }
}
