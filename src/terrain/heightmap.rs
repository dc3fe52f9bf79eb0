//! Heightmaps on the CPU: heights, normals and slopes of a regular grid.
//!
//! Samples are stored south row first, so grid index (i, j) lies at world
//! `origin + (i·spacing.x, j·spacing.y)`: i grows east, j grows north. The PNG's row 0 is north
//! and is flipped on loading.

use glam::{DVec2, Vec3};
use std::path::{Path, PathBuf};

/// Heightmaps larger than this on either side are refused before decoding.
pub const MAX_HEIGHTMAP_SIDE: u32 = 8192;

/// Why a heightmap could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum HeightmapError {
    /// The file could not be read or is not a PNG.
    #[error("{path}: cannot read the heightmap: {message}", path = .path.display())]
    Unreadable {
        /// The heightmap file.
        path: PathBuf,
        /// What the decoder said.
        message: String,
    },
    /// The PNG is not greyscale with 16 bits per sample.
    #[error("{path}: the heightmap must be a 16-bit greyscale PNG, this one is {found}", path = .path.display())]
    WrongFormat {
        /// The heightmap file.
        path: PathBuf,
        /// The colour type found.
        found: String,
    },
    /// The PNG is larger than sylva accepts.
    #[error("{path}: the heightmap is {width}×{height}, larger than {MAX_HEIGHTMAP_SIDE} on a side", path = .path.display())]
    TooLarge {
        /// The heightmap file.
        path: PathBuf,
        /// Width in samples.
        width: u32,
        /// Height in samples.
        height: u32,
    },
}

/// A grid of heights over a rectangle of the world.
#[derive(Debug, Clone)]
pub struct Heightmap {
    /// Samples east-west (≥ 2).
    pub width: usize,
    /// Samples north-south (≥ 2).
    pub height: usize,
    /// Heights in metres, row-major, south row first.
    pub heights: Vec<f32>,
    /// World position of sample (0, 0), the south-west corner, metres.
    pub origin: DVec2,
    /// Distance between neighbouring samples, metres (x east-west, y north-south).
    pub spacing: DVec2,
    /// The water level, metres, once [`Heightmap::flood`] has raised every sample below it to it.
    pub sea_level: Option<f32>,
}

impl Heightmap {
    /// A heightmap from samples given north row first (as in an image), covering `size`
    /// metres from `origin`. A grid one sample wide or tall is widened to two identical
    /// samples, so that every heightmap has at least one cell.
    pub fn from_rows_north_first(
        width: usize,
        height: usize,
        rows: &[f32],
        origin: DVec2,
        size: DVec2,
    ) -> Self {
        assert!(width >= 1 && height >= 1 && rows.len() == width * height);
        let (w, h) = (width.max(2), height.max(2));
        let mut heights = Vec::with_capacity(w * h);
        for j in 0..h {
            let src_row = (height - 1) - j.min(height - 1);
            for i in 0..w {
                heights.push(rows[src_row * width + i.min(width - 1)]);
            }
        }
        let spacing = DVec2::new(size.x / (w - 1) as f64, size.y / (h - 1) as f64);
        Heightmap { width: w, height: h, heights, origin, spacing, sea_level: None }
    }

    /// Loads a 16-bit greyscale PNG: sample 0 is `min_m`, 65535 is `max_m`.
    pub fn load_png(
        path: &Path,
        min_m: f64,
        max_m: f64,
        origin: DVec2,
        size: DVec2,
    ) -> Result<Self, HeightmapError> {
        let unreadable = |e: &dyn std::fmt::Display| HeightmapError::Unreadable {
            path: path.to_owned(),
            message: e.to_string(),
        };
        let reader = image::ImageReader::open(path).map_err(|e| unreadable(&e))?;
        let reader = reader.with_guessed_format().map_err(|e| unreadable(&e))?;
        let (width, height) = reader.into_dimensions().map_err(|e| unreadable(&e))?;
        if width > MAX_HEIGHTMAP_SIDE || height > MAX_HEIGHTMAP_SIDE {
            return Err(HeightmapError::TooLarge { path: path.to_owned(), width, height });
        }
        let img = image::ImageReader::open(path)
            .and_then(|r| r.with_guessed_format())
            .map_err(|e| unreadable(&e))?
            .decode()
            .map_err(|e| unreadable(&e))?;
        let image::DynamicImage::ImageLuma16(luma) = img else {
            return Err(HeightmapError::WrongFormat {
                path: path.to_owned(),
                found: format!("{:?}", img.color()),
            });
        };
        let scale = (max_m - min_m) / 65535.0;
        let rows: Vec<f32> = luma.as_raw().iter().map(|&v| (min_m + f64::from(v) * scale) as f32).collect();
        Ok(Self::from_rows_north_first(width as usize, height as usize, &rows, origin, size))
    }

    /// Fills the terrain with water up to `sea_level` metres: every sample below it is raised
    /// to it, so the sea is flat, and it is remembered as water.
    pub fn flood(&mut self, sea_level: f32) {
        for h in &mut self.heights {
            *h = h.max(sea_level);
        }
        self.sea_level = Some(sea_level);
    }

    /// Whether sample `k` (row-major, south row first) is water: at or below the water level.
    pub fn is_water_sample(&self, k: usize) -> bool {
        self.sea_level.is_some_and(|s| self.heights[k] <= s)
    }

    /// Whether any sample is water.
    pub fn has_water(&self) -> bool {
        (0..self.heights.len()).any(|k| self.is_water_sample(k))
    }

    /// Whether a world position is water: the samples' water flags interpolated bilinearly
    /// reach one half there. The shader draws the shore at the same line.
    pub fn water_at(&self, world: DVec2) -> bool {
        if self.sea_level.is_none() {
            return false;
        }
        let (i, j, fx, fy) = self.cell(world);
        let w = |di: usize, dj: usize| if self.is_water_sample((j + dj) * self.width + i + di) { 1.0 } else { 0.0 };
        let south = w(0, 0) * (1.0 - fx) + w(1, 0) * fx;
        let north = w(0, 1) * (1.0 - fx) + w(1, 1) * fx;
        south * (1.0 - fy) + north * fy >= 0.5
    }

    /// Height of sample (i, j), indices clamped to the grid.
    pub fn sample(&self, i: isize, j: isize) -> f32 {
        let i = i.clamp(0, self.width as isize - 1) as usize;
        let j = j.clamp(0, self.height as isize - 1) as usize;
        self.heights[j * self.width + i]
    }

    /// World extent of the grid, metres.
    pub fn size(&self) -> DVec2 {
        DVec2::new(self.spacing.x * (self.width - 1) as f64, self.spacing.y * (self.height - 1) as f64)
    }

    /// Lowest and highest sample, metres.
    pub fn height_bounds(&self) -> (f32, f32) {
        self.heights.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &h| (lo.min(h), hi.max(h)))
    }

    /// Lowest and highest sample of the cells the world rectangle `lo`..`hi` touches (clamped to the grid),
    /// reading at most 128 × 128 samples: a larger rectangle is read with a stride, so a peak
    /// between the samples read may be missed; callers leave a margin.
    pub fn height_bounds_in(&self, lo: DVec2, hi: DVec2) -> (f32, f32) {
        let index = |w: DVec2| ((w - self.origin) / self.spacing).floor();
        let (a, b) = (index(lo.min(hi)), index(lo.max(hi)) + 1.0);
        let clamp_x = |v: f64| v.clamp(0.0, (self.width - 1) as f64) as usize;
        let clamp_y = |v: f64| v.clamp(0.0, (self.height - 1) as f64) as usize;
        let (i0, i1, j0, j1) = (clamp_x(a.x), clamp_x(b.x), clamp_y(a.y), clamp_y(b.y));
        let stride = |n: usize| n.div_ceil(128).max(1);
        let (si, sj) = (stride(i1 - i0 + 1), stride(j1 - j0 + 1));
        let mut bounds = (f32::MAX, f32::MIN);
        for j in (j0..=j1).step_by(sj) {
            for i in (i0..=i1).step_by(si) {
                let h = self.heights[j * self.width + i];
                bounds = (bounds.0.min(h), bounds.1.max(h));
            }
        }
        bounds
    }

    /// Height gradient (∂z/∂x, ∂z/∂y) at sample (i, j) by central differences, one-sided at
    /// the edges of the grid.
    pub fn gradient(&self, i: usize, j: usize) -> DVec2 {
        let diff = |lo: usize, hi: usize, at: &dyn Fn(usize) -> f32, step: f64| {
            f64::from(at(hi) - at(lo)) / ((hi - lo) as f64 * step)
        };
        let (il, ih) = (i.saturating_sub(1), (i + 1).min(self.width - 1));
        let (jl, jh) = (j.saturating_sub(1), (j + 1).min(self.height - 1));
        let row = |x: usize| self.heights[j * self.width + x];
        let col = |y: usize| self.heights[y * self.width + i];
        DVec2::new(diff(il, ih, &row, self.spacing.x), diff(jl, jh, &col, self.spacing.y))
    }

    /// Unit surface normal at sample (i, j).
    pub fn normal(&self, i: usize, j: usize) -> Vec3 {
        normal_of(self.gradient(i, j)).as_vec3()
    }

    /// Slope at sample (i, j) in degrees from horizontal.
    pub fn slope_deg(&self, i: usize, j: usize) -> f64 {
        slope_deg_of(self.gradient(i, j))
    }

    /// Normals of every sample, row-major like `heights`.
    pub fn normals(&self) -> Vec<Vec3> {
        (0..self.height).flat_map(|j| (0..self.width).map(move |i| (i, j))).map(|(i, j)| self.normal(i, j)).collect()
    }

    /// Whether a world position lies on the heightmap's rectangle.
    pub fn contains(&self, world: DVec2) -> bool {
        let g = world - self.origin;
        let size = self.size();
        g.x >= 0.0 && g.y >= 0.0 && g.x <= size.x && g.y <= size.y
    }

    /// Height gradient at a world position: the samples' central-difference gradients
    /// interpolated bilinearly (clamped to the grid).
    pub fn gradient_at(&self, world: DVec2) -> DVec2 {
        let (i, j, fx, fy) = self.cell(world);
        let g = |di: usize, dj: usize| self.gradient(i + di, j + dj);
        let south = g(0, 0) * (1.0 - fx) + g(1, 0) * fx;
        let north = g(0, 1) * (1.0 - fx) + g(1, 1) * fx;
        south * (1.0 - fy) + north * fy
    }

    /// Slope in degrees at a world position, from `gradient_at`.
    pub fn slope_deg_at(&self, world: DVec2) -> f64 {
        slope_deg_of(self.gradient_at(world))
    }

    /// Unit surface normal at a world position, from `gradient_at`.
    pub fn normal_at(&self, world: DVec2) -> glam::DVec3 {
        normal_of(self.gradient_at(world))
    }

    /// The cell holding a world position and the position's fractions within it.
    fn cell(&self, world: DVec2) -> (usize, usize, f64, f64) {
        let g = (world - self.origin) / self.spacing;
        let gx = g.x.clamp(0.0, (self.width - 1) as f64);
        let gy = g.y.clamp(0.0, (self.height - 1) as f64);
        let (i, j) = ((gx.floor() as usize).min(self.width - 2), (gy.floor() as usize).min(self.height - 2));
        (i, j, gx - i as f64, gy - j as f64)
    }

    /// Bilinearly interpolated height at a world position (clamped to the grid).
    pub fn height_at(&self, world: DVec2) -> f64 {
        let (i, j, fx, fy) = self.cell(world);
        let h = |di: usize, dj: usize| f64::from(self.heights[(j + dj) * self.width + i + di]);
        let south = h(0, 0) * (1.0 - fx) + h(1, 0) * fx;
        let north = h(0, 1) * (1.0 - fx) + h(1, 1) * fx;
        south * (1.0 - fy) + north * fy
    }
}

/// The slope in degrees from horizontal of ground with height gradient `g`.
pub fn slope_deg_of(g: DVec2) -> f64 {
    g.length().atan().to_degrees()
}

/// The unit normal of ground with height gradient `g`.
pub fn normal_of(g: DVec2) -> glam::DVec3 {
    glam::DVec3::new(-g.x, -g.y, 1.0).normalize()
}

#[cfg(test)]
mod tests {
    #[test]
    fn height_bounds_in_a_rectangle_read_only_its_samples() {
        // 3 × 3 samples 10 m apart, north row first: the peak (9) in the north-east corner.
        let hm = super::Heightmap::from_rows_north_first(3, 3, &[1.0, 2.0, 9.0, 1.0, 5.0, 3.0, 0.0, 1.0, 2.0], glam::DVec2::ZERO, glam::DVec2::splat(20.0));
        assert_eq!(hm.height_bounds_in(glam::DVec2::ZERO, glam::DVec2::splat(9.0)), (0.0, 5.0));
        assert_eq!(hm.height_bounds_in(glam::DVec2::splat(-50.0), glam::DVec2::splat(50.0)), (0.0, 9.0));
        assert_eq!(hm.height_bounds_in(glam::DVec2::new(19.0, 19.0), glam::DVec2::new(100.0, 100.0)), (2.0, 9.0), "the cells the rectangle touches");
    }

    use super::*;

    /// Builds a heightmap from z = f(x, y) sampled on a grid (north row first, as an image).
    fn analytic(w: usize, h: usize, size: f64, f: impl Fn(f64, f64) -> f64) -> Heightmap {
        let s = size / (w - 1) as f64;
        let t = size / (h - 1) as f64;
        let rows: Vec<f32> = (0..h)
            .flat_map(|r| (0..w).map(move |c| (c, r)))
            .map(|(c, r)| f(c as f64 * s, (h - 1 - r) as f64 * t) as f32)
            .collect();
        Heightmap::from_rows_north_first(w, h, &rows, DVec2::ZERO, DVec2::splat(size))
    }

    #[test]
    fn plane_has_its_exact_normal_everywhere_including_edges() {
        // z = 0.3x − 0.2y: normal ∝ (−0.3, 0.2, 1), slope atan(√0.13).
        let hm = analytic(17, 9, 160.0, |x, y| 0.3 * x - 0.2 * y + 50.0);
        let want = Vec3::new(-0.3, 0.2, 1.0).normalize();
        let want_slope = 0.13f64.sqrt().atan().to_degrees();
        for j in 0..hm.height {
            for i in 0..hm.width {
                assert!((hm.normal(i, j) - want).length() < 1e-5, "({i},{j})");
                assert!((hm.slope_deg(i, j) - want_slope).abs() < 1e-3);
            }
        }
        // Between the samples too, where the trees stand.
        for xy in [DVec2::new(3.3, 4.4), DVec2::new(81.0, 77.7), DVec2::new(159.0, 1.0)] {
            assert!((hm.normal_at(xy).as_vec3() - want).length() < 1e-5, "{xy}");
            assert!((hm.slope_deg_at(xy) - want_slope).abs() < 1e-3, "{xy}");
        }
    }

    #[test]
    fn cone_slope_is_its_half_angle_complement_away_from_the_apex() {
        // z = 500 − 0.5·r around (500, 500): slope atan(0.5) = 26.565°, normal points outwards.
        let hm = analytic(101, 101, 1000.0, |x, y| 500.0 - 0.5 * ((x - 500.0).hypot(y - 500.0)));
        let want = 0.5f64.atan().to_degrees();
        for (i, j) in [(80, 50), (20, 50), (50, 90), (70, 70), (30, 15)] {
            assert!((hm.slope_deg(i, j) - want).abs() < 0.05, "({i},{j}): {}", hm.slope_deg(i, j));
            let n = hm.normal(i, j);
            let outward = Vec3::new(i as f32 - 50.0, j as f32 - 50.0, 0.0).normalize();
            assert!(n.dot(outward) > 0.4, "normal {n} should lean away from the apex");
        }
    }

    #[test]
    fn image_row_zero_is_north() {
        // Two rows: north row 10 m, south row 0 m.
        let hm = Heightmap::from_rows_north_first(2, 2, &[10.0, 10.0, 0.0, 0.0], DVec2::ZERO, DVec2::splat(100.0));
        assert_eq!(hm.sample(0, 0), 0.0);
        assert_eq!(hm.sample(0, 1), 10.0);
        assert!((hm.height_at(DVec2::new(50.0, 75.0)) - 7.5).abs() < 1e-9);
    }

    #[test]
    fn one_pixel_heightmap_is_a_flat_cell() {
        let hm = Heightmap::from_rows_north_first(1, 1, &[42.0], DVec2::new(5.0, 5.0), DVec2::splat(10.0));
        assert_eq!((hm.width, hm.height), (2, 2));
        assert_eq!(hm.normal(0, 0), Vec3::Z);
        assert_eq!(hm.height_at(DVec2::new(1e9, -1e9)), 42.0);
        assert!(hm.spacing.is_finite());
    }

    #[test]
    fn near_vertical_cliff_gives_finite_normals() {
        let hm = analytic(4, 4, 3.0, |x, _| if x > 1.5 { 1.0e4 } else { 0.0 });
        for n in hm.normals() {
            assert!(n.is_finite() && (n.length() - 1.0).abs() < 1e-5);
        }
        assert!(hm.slope_deg(1, 1) > 89.0);
    }

    #[test]
    fn flooding_flattens_the_sea_and_draws_the_shore_halfway_between_samples() {
        // Three samples west to east, 100 m apart: −20 m, 5 m, 30 m; water level 10 m.
        let mut hm = Heightmap::from_rows_north_first(3, 1, &[-20.0, 5.0, 30.0], DVec2::ZERO, DVec2::new(200.0, 100.0));
        assert!(!hm.water_at(DVec2::new(0.0, 50.0)), "no water without a level");
        hm.flood(10.0);
        assert_eq!((hm.sample(0, 0), hm.sample(1, 0), hm.sample(2, 0)), (10.0, 10.0, 30.0));
        assert!(hm.is_water_sample(0) && hm.is_water_sample(1) && !hm.is_water_sample(2));
        assert!(hm.water_at(DVec2::new(149.0, 50.0)) && !hm.water_at(DVec2::new(151.0, 50.0)));
        assert_eq!(hm.height_at(DVec2::new(60.0, 50.0)), 10.0, "the sea is flat");
    }
}
