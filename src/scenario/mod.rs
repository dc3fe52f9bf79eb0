//! Scenario format v1: the RON types a scenario author writes, and their loading.
//!
//! A scenario is plain data: nothing here touches the GPU or reads a file other than the
//! scenario itself (referenced files are only checked to exist). Every value is range-checked
//! while it is deserialised (see `check`), so a `Scenario` that exists is valid.

mod check;
pub mod estimate;
mod load;
pub mod track;
mod trees;

pub use check::{check_image_size, parse_utc};
pub use estimate::{FileFacts, WorkEstimate};
pub use load::{load_estimated, load_file, load_str, ScenarioError};
pub use trees::{Crown, ForestLayer, ImpostorParams, LightFieldDesc, ModelDesc, ProceduralTree, SpeciesDesc, TreeDesc, TreeMode, UpAxis};

use serde::Deserialize;
use std::path::PathBuf;
use time::OffsetDateTime;

/// A whole scenario: the terrain, the sun, the camera's flythrough and how to render it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name used in logs, `budget.json` and the default output folder. Defaults to the file
    /// name without its extension.
    #[serde(default)]
    pub name: String,
    /// The ground: a heightmap stretched over a rectangle of the world.
    pub terrain: TerrainDesc,
    /// Where the sun is over the flythrough.
    pub sun: SunDesc,
    /// The camera path and the fixed simulation timestep.
    pub flythrough: FlythroughDesc,
    /// Image size, frame budget and view distances.
    #[serde(default)]
    pub render: RenderDesc,
    /// Tree species that trees may use. Default: none.
    #[serde(default)]
    pub species: Vec<SpeciesDesc>,
    /// Trees placed one by one. Default: none.
    #[serde(default)]
    pub trees: Vec<TreeDesc>,
    /// Species scattered over the terrain by density, slope and altitude. Default: none.
    #[serde(default)]
    pub forest: Vec<ForestLayer>,
    /// How species are baked into light fields.
    #[serde(default)]
    pub lightfield: LightFieldDesc,
}

/// Most species a scenario may declare.
pub const MAX_SPECIES: usize = 64;
/// Most trees a scenario may place one by one.
pub const MAX_TREES: usize = 100_000;
/// Most scattered trees the forest may hold around the camera at once (tiles within 1.5× the
/// forest distance stay in memory): 2 Mi trees are about 128 MiB.
pub const MAX_STREAMED_TREES: f64 = 2_000_000.0;
/// Most texels the light fields of one species may hold (views × resolution², 32 Mi: 256 MiB
/// of colour and depth).
pub const MAX_LIGHTFIELD_TEXELS: u64 = 32 << 20;

/// The terrain: a 16-bit greyscale heightmap (row 0 is north) mapped onto
/// `[origin, origin + size]` in the world's metric frame (x east, y north, z up).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainDesc {
    /// Path of the heightmap PNG, relative to the scenario file. Once loaded, the resolved path.
    pub heightmap: PathBuf,
    /// Extent of the heightmap in metres, (east-west, north-south).
    #[serde(deserialize_with = "check::extent_m")]
    pub size_m: (f64, f64),
    /// Heights in metres of sample value 0 and of sample value 65535, (min, max); min ≤ max.
    #[serde(deserialize_with = "check::height_range_m")]
    pub height_range_m: (f64, f64),
    /// World position of the heightmap's south-west corner, metres.
    #[serde(default, deserialize_with = "check::world_xy_m")]
    pub origin_m: (f64, f64),
    /// Heightmap cells per mesh chunk side: a power of two from 8 to 256.
    #[serde(default = "default_chunk_cells", deserialize_with = "check::chunk_cells")]
    pub chunk_cells: u32,
    /// Where the heightmap's south-west corner lies on the Earth. With it, flight tracks may
    /// be written in latitude and longitude and a geographic sun may follow the camera.
    #[serde(default)]
    pub geo: Option<GeoDesc>,
    /// Water level, metres: terrain at or below it is drawn as water, flat at this height,
    /// lit by the sun and the sky, and holds no tree. Within ±20 km. Default: none.
    #[serde(default, deserialize_with = "check::optional_height_m")]
    pub sea_level_m: Option<f64>,
}

/// A place on the Earth (WGS 84), degrees.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeoDesc {
    /// Latitude in degrees, north positive, in [-90, 90].
    #[serde(deserialize_with = "check::latitude_deg")]
    pub lat_deg: f64,
    /// Longitude in degrees, east positive, in [-180, 180].
    #[serde(deserialize_with = "check::longitude_deg")]
    pub lon_deg: f64,
}

fn default_chunk_cells() -> u32 {
    32
}

/// Where the sun is, as a function of simulation time.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum SunDesc {
    /// Computed from a place and a time with NOAA's solar position algorithm.
    Geographic {
        /// Latitude in degrees, north positive, in [-90, 90]. Left out with `lon_deg`, the
        /// sun is computed where the camera is, through `terrain.geo`.
        #[serde(default, deserialize_with = "check::optional_latitude_deg")]
        lat_deg: Option<f64>,
        /// Longitude in degrees, east positive, in [-180, 180]. Left out with `lat_deg`, the
        /// sun follows the camera.
        #[serde(default, deserialize_with = "check::optional_longitude_deg")]
        lon_deg: Option<f64>,
        /// UTC time at simulation time 0, RFC 3339 (e.g. "2026-06-21T17:00:00Z").
        #[serde(deserialize_with = "check::rfc3339")]
        start_utc: OffsetDateTime,
        /// Seconds of sun time per second of simulation time (60: a minute per second), in
        /// [0, 86400].
        #[serde(default = "one", deserialize_with = "check::time_scale")]
        time_scale: f64,
    },
    /// Explicit azimuth/elevation keyframes, interpolated linearly (azimuth along the shorter
    /// arc). Before the first and after the last keyframe the sun holds still.
    Keyframes(#[serde(deserialize_with = "check::sun_keyframes")] Vec<SunKeyframe>),
}

fn one() -> f64 {
    1.0
}

/// One explicit sun position.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SunKeyframe {
    /// Simulation time in seconds.
    #[serde(deserialize_with = "check::time_s")]
    pub t: f64,
    /// Degrees clockwise from north, in [-360, 360].
    #[serde(deserialize_with = "check::azimuth_deg")]
    pub azimuth_deg: f64,
    /// Degrees above the horizon, in [-90, 90] (negative: below the horizon).
    #[serde(deserialize_with = "check::elevation_deg")]
    pub elevation_deg: f64,
}

/// The camera's flythrough: keyframes at simulation times, or a recorded flight track, and the
/// fixed timestep.
///
/// Written `(keyframes: [...])`, or `Track(path: "flight.csv")` to replay a flight log. RON
/// checks a struct's name only where the text gives one, so naming this struct `Track` lets
/// both spellings parse into one type; exactly one of `keyframes` and `path` must be given.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename = "Track", deny_unknown_fields)]
pub struct FlythroughDesc {
    /// Fixed timestep in seconds: frame k is drawn at simulation time k·dt. In [0.0001, 1].
    #[serde(default = "default_dt_s", deserialize_with = "check::dt_s")]
    pub dt_s: f64,
    /// Length of the flythrough in seconds. Defaults to the last keyframe's time.
    #[serde(default, deserialize_with = "check::optional_duration_s")]
    pub duration_s: Option<f64>,
    /// Camera keyframes, at least one, with strictly increasing times. Between them the camera
    /// follows a Catmull-Rom spline. With a track, its rows once the scenario is loaded.
    #[serde(default, deserialize_with = "check::camera_keyframes")]
    pub keyframes: Vec<CameraKeyframe>,
    /// A recorded flight to replay, a CSV file relative to the scenario (see `track`): its rows
    /// become the keyframes. Once loaded, the resolved path.
    #[serde(default)]
    pub path: Option<PathBuf>,
    /// Longest time between two rows of the track, seconds, in (0, 3600]; a longer gap is an
    /// error rather than a spline guessed across it. Default: 2.
    #[serde(default = "default_max_gap_s", deserialize_with = "check::max_gap_s")]
    pub max_gap_s: f64,
}

fn default_max_gap_s() -> f64 {
    2.0
}

fn default_dt_s() -> f64 {
    1.0 / 60.0
}

/// Allowed image width and height, pixels.
pub const IMAGE_SIDE: std::ops::RangeInclusive<u32> = 16..=8192;

/// Largest number of frames a flythrough may have (a day at 60 fps would be 5.2 million).
pub const MAX_FRAMES: u64 = 1_000_000;

impl FlythroughDesc {
    /// The flythrough's length in seconds.
    pub fn duration(&self) -> f64 {
        self.duration_s.unwrap_or_else(|| self.keyframes.last().map_or(0.0, |k| k.t))
    }

    /// Frames in the flythrough: frames 0..n cover [0, duration] at dt. Always ≥ 1.
    pub fn frame_count(&self) -> u64 {
        let n = (self.duration() / self.dt_s + 1e-9).floor() as u64 + 1;
        n.min(MAX_FRAMES)
    }
}

/// One camera keyframe.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraKeyframe {
    /// Simulation time in seconds.
    #[serde(deserialize_with = "check::time_s")]
    pub t: f64,
    /// Camera position in the world's metric frame, metres (x east, y north, z up).
    #[serde(deserialize_with = "check::world_xyz_m")]
    pub position: (f64, f64, f64),
    /// Where the camera looks.
    pub look: Look,
}

/// A camera orientation.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Look {
    /// Heading clockwise from north, pitch up from the horizon, roll clockwise, in degrees.
    Angles {
        /// Degrees clockwise from north.
        #[serde(deserialize_with = "check::azimuth_deg")]
        heading_deg: f64,
        /// Degrees above the horizon, in [-90, 90].
        #[serde(deserialize_with = "check::elevation_deg")]
        pitch_deg: f64,
        /// Degrees of roll, right wing down positive, in [-360, 360].
        #[serde(default, deserialize_with = "check::azimuth_deg")]
        roll_deg: f64,
    },
    /// Look at a point of the world (roll 0). It must differ from the camera position.
    At(#[serde(deserialize_with = "check::world_xyz_m")] (f64, f64, f64)),
}

impl Look {
    /// Heading, pitch and roll in degrees of this look from `position`: `At` turns the camera
    /// towards its target (which the scenario guarantees differs from `position`), roll 0.
    pub fn angles_from(&self, position: (f64, f64, f64)) -> (f64, f64, f64) {
        match *self {
            Look::Angles { heading_deg, pitch_deg, roll_deg } => (heading_deg, pitch_deg, roll_deg),
            Look::At(target) => {
                let (h, p) = heading_pitch_deg(glam::DVec3::from(target) - glam::DVec3::from(position));
                (h, p, 0.0)
            }
        }
    }
}

/// Heading (clockwise from north, in [0, 360)) and pitch in degrees of a direction, which must
/// not be zero.
pub fn heading_pitch_deg(d: glam::DVec3) -> (f64, f64) {
    let heading = d.x.atan2(d.y).to_degrees().rem_euclid(360.0);
    let pitch = d.z.atan2(d.x.hypot(d.y)).to_degrees();
    (heading, pitch)
}

/// How frames are rendered.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderDesc {
    /// Image size in pixels (width, height), each from 16 to 8192.
    #[serde(default = "default_size", deserialize_with = "check::image_size")]
    pub size: (u32, u32),
    /// Frame-time budget in milliseconds (default 1000/60), in (0, 10000].
    #[serde(default = "default_budget_ms", deserialize_with = "check::budget_ms")]
    pub budget_ms: f64,
    /// Nothing farther than this is drawn, metres, in [100, 1000000].
    #[serde(default = "default_draw_distance_m", deserialize_with = "check::distance_m")]
    pub draw_distance_m: f64,
    /// Terrain chunks nearer than this use full resolution; each doubling of the distance
    /// halves it. Metres, in [100, 1000000].
    #[serde(default = "default_lod_distance_m", deserialize_with = "check::distance_m")]
    pub lod_distance_m: f64,
    /// Vertical field of view in degrees, in [1, 150].
    #[serde(default = "default_fov_y_deg", deserialize_with = "check::fov_deg")]
    pub fov_y_deg: f64,
    /// Meteorological visibility for the haze, metres, in [100, 1000000], at the terrain's
    /// lowest height (`terrain.height_range_m`'s first).
    #[serde(default = "default_visibility_m", deserialize_with = "check::distance_m")]
    pub visibility_m: f64,
    /// The haze's scale height, metres, in [100, 1000000]: it thins by a factor e for each
    /// this much above the terrain's lowest height, as the aerosols of the lower atmosphere do
    /// (1–2 km), so that a view down from altitude crosses less of it than one along the
    /// ground. A large value makes it the same at every height. Default: 1500.
    #[serde(default = "default_haze_height_m", deserialize_with = "check::haze_height_m")]
    pub haze_height_m: f64,
    /// Exposure multiplier before tone mapping, in (0, 100].
    #[serde(default = "one", deserialize_with = "check::exposure")]
    pub exposure: f64,
    /// The scattered forest is drawn within this distance of the camera, metres, in
    /// [0, 100000]; 0 draws none of it. Default: 1500.
    #[serde(default = "default_forest_distance_m", deserialize_with = "check::forest_distance_m")]
    pub forest_distance_m: f64,
    /// The near shadow map reaches this far each side of the ground under the camera, metres,
    /// in [0, 1500]: within it trees and ground take their shadows, the shade between
    /// neighbouring trees included, from that map; beyond it from the far map (hills, placed
    /// trees) and the stand's statistics. A quality/cost knob: 0 draws no near map. It is no
    /// wider than the far map. Default: 300.
    #[serde(default = "default_near_shadow_m", deserialize_with = "check::near_shadow_m")]
    pub near_shadow_m: f64,
    /// How trees are drawn: Geometry, Billboard, Iterative, Raycast or Hybrid. Default: Hybrid.
    #[serde(default)]
    pub trees: TreeMode,
    /// Parameters of the impostor reconstruction.
    #[serde(default)]
    pub impostor: ImpostorParams,
    /// How trees are lit.
    #[serde(default)]
    pub tree_light: TreeLightDesc,
}

/// The trees' Bruneton–Neyret lighting (Fang et al. eq. 10–12).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreeLightDesc {
    /// Extinction of sunlight through the crown per tree height, in [0, 100]. Default: 10
    /// (the paper's τ).
    #[serde(default = "default_tau", deserialize_with = "check::tau")]
    pub tau: f64,
    /// Hot spot strength a1 of f(v, l) = 1 − a1·(1 − exp(−a2·acos(v·l))), in [0, 1].
    /// Default: 0.5.
    #[serde(default = "default_a1", deserialize_with = "check::unit")]
    pub hot_spot_a1: f64,
    /// Hot spot sharpness a2 per radian, in [0, 50]. Default: 4.
    #[serde(default = "default_a2", deserialize_with = "check::hot_spot_a2")]
    pub hot_spot_a2: f64,
}

fn default_tau() -> f64 {
    10.0
}
fn default_a1() -> f64 {
    0.5
}
fn default_a2() -> f64 {
    4.0
}

impl Default for TreeLightDesc {
    fn default() -> Self {
        TreeLightDesc { tau: default_tau(), hot_spot_a1: default_a1(), hot_spot_a2: default_a2() }
    }
}

impl TreeLightDesc {
    /// The lighting parameters.
    pub fn params(&self) -> crate::lighting::TreeLightParams {
        crate::lighting::TreeLightParams { tau: self.tau, hot_spot_a1: self.hot_spot_a1, hot_spot_a2: self.hot_spot_a2 }
    }
}

fn default_size() -> (u32, u32) {
    (1280, 720)
}
fn default_budget_ms() -> f64 {
    1000.0 / 60.0
}
fn default_draw_distance_m() -> f64 {
    25_000.0
}
fn default_lod_distance_m() -> f64 {
    1_500.0
}
fn default_fov_y_deg() -> f64 {
    55.0
}
fn default_forest_distance_m() -> f64 {
    1_500.0
}
fn default_near_shadow_m() -> f64 {
    300.0
}
fn default_visibility_m() -> f64 {
    40_000.0
}
fn default_haze_height_m() -> f64 {
    1_500.0
}

impl Default for RenderDesc {
    fn default() -> Self {
        RenderDesc {
            size: default_size(),
            budget_ms: default_budget_ms(),
            draw_distance_m: default_draw_distance_m(),
            lod_distance_m: default_lod_distance_m(),
            fov_y_deg: default_fov_y_deg(),
            visibility_m: default_visibility_m(),
            haze_height_m: default_haze_height_m(),
            exposure: 1.0,
            forest_distance_m: default_forest_distance_m(),
            near_shadow_m: default_near_shadow_m(),
            trees: TreeMode::default(),
            impostor: ImpostorParams::default(),
            tree_light: TreeLightDesc::default(),
        }
    }
}

impl Scenario {
    /// A short human-readable summary, as `sylva check` prints it.
    pub fn summary(&self) -> String {
        let t = &self.terrain;
        let f = &self.flythrough;
        let sun = match &self.sun {
            SunDesc::Geographic { lat_deg, lon_deg, start_utc, time_scale } => format!(
                "geographic {} from {} (×{time_scale})",
                match (lat_deg, lon_deg) {
                    (Some(lat), Some(lon)) => format!("{lat:.4}°, {lon:.4}°"),
                    _ => "where the camera is".to_owned(),
                },
                start_utc
                    .format(&time::format_description::well_known::Rfc3339)
                    .unwrap_or_default()
            ),
            SunDesc::Keyframes(k) => format!("{} keyframes", k.len()),
        };
        format!(
            "scenario {name}\n  terrain   {hm} over {sx:.0} × {sy:.0} m, heights {h0:.0}..{h1:.0} m, origin ({ox:.0}, {oy:.0}){geo}\n  sun       {sun}\n  flythrough {nk} {source}, {dur:.2} s at dt {dt:.5} s = {nf} frames\n  render    {w}×{h}, budget {b:.2} ms, draw distance {dd:.0} m",
            name = self.name,
            hm = t.heightmap.display(),
            sx = t.size_m.0,
            sy = t.size_m.1,
            h0 = t.height_range_m.0,
            h1 = t.height_range_m.1,
            ox = t.origin_m.0,
            oy = t.origin_m.1,
            nk = f.keyframes.len(),
            source = match &f.path {
                Some(p) => format!("rows of track {}", p.display()),
                None => "keyframes".to_owned(),
            },
            geo = t.geo.map_or_else(String::new, |g| format!(", south-west corner at {:.5}°, {:.5}°", g.lat_deg, g.lon_deg)),
            dur = f.duration(),
            dt = f.dt_s,
            nf = f.frame_count(),
            w = self.render.size.0,
            h = self.render.size.1,
            b = self.render.budget_ms,
            dd = self.render.draw_distance_m,
        ) + &self.trees_summary()
    }

    fn trees_summary(&self) -> String {
        if self.species.is_empty() {
            return "\n  species   none".into();
        }
        let species: Vec<String> = self
            .species
            .iter()
            .map(|s| {
                let model = match &s.model {
                    ModelDesc::Procedural(p) => format!("procedural {:?}", p.crown).to_lowercase(),
                    ModelDesc::Mesh { path, .. } => format!("mesh {}", path.display()),
                };
                format!("{} ({model}, {} m)", s.name, s.height_m)
            })
            .collect();
        let lf = &self.lightfield;
        let forest: Vec<String> = self.forest.iter().map(|l| format!("{} {}/ha", l.species, l.density_per_ha)).collect();
        format!(
            "\n  species   {}\n  forest    {}\n  trees     {} placed, drawn as {}; light fields of {} views (N = {}) at {}², {}-bit depth",
            species.join(", "),
            if forest.is_empty() { "none".to_owned() } else { forest.join(", ") },
            self.trees.len(),
            self.render.trees.name(),
            2 * lf.views_n * (lf.views_n + 1) + 1,
            lf.views_n,
            lf.view_resolution,
            lf.depth_bits
        )
    }
}
