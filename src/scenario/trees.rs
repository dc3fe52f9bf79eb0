//! Scenario types for trees: species (procedural or mesh), placed trees, light field bakes and
//! how impostors are reconstructed.

use super::check;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A tree species: its model and its size.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SpeciesDesc {
    /// Name that trees refer to; unique within the scenario.
    pub name: String,
    /// The model drawn and baked.
    pub model: ModelDesc,
    /// Mean tree height in metres, in (0, 200].
    #[serde(deserialize_with = "check::tree_height_m")]
    pub height_m: f64,
}

/// Where a species' model comes from.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub enum ModelDesc {
    /// sylva's own tree generator.
    Procedural(ProceduralTree),
    /// A Wavefront OBJ file with its MTL and textures.
    Mesh {
        /// Path relative to the scenario file. Once loaded, the resolved path.
        path: PathBuf,
        /// Which axis of the file points up. Default: Y (the OBJ convention).
        #[serde(default)]
        up_axis: UpAxis,
        /// Colour of faces without a material, linear RGB in [0, 1]. Default: light grey.
        #[serde(default = "default_mesh_color", deserialize_with = "check::color")]
        color: (f64, f64, f64),
    },
}

fn default_mesh_color() -> (f64, f64, f64) {
    (0.6, 0.6, 0.6)
}

/// Up axis of a mesh file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
pub enum UpAxis {
    /// y up (OBJ's usual convention).
    #[default]
    Y,
    /// z up.
    Z,
}

/// Crown shape of a procedural tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
pub enum Crown {
    /// A trunk to the top with whorls of drooping branches shortening upwards: a spruce or fir.
    Conifer,
    /// A trunk that forks into spreading branches with a rounded crown: an oak or maple.
    Broadleaf,
}

/// Parameters of sylva's tree generator. Sizes are fractions of the tree's height.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProceduralTree {
    /// Crown shape.
    pub crown: Crown,
    /// Levels of branches below the trunk, 1 to 4. Default: 3.
    #[serde(default = "default_levels", deserialize_with = "check::branch_levels")]
    pub branch_levels: u32,
    /// Child branches per branch (whorls on a conifer trunk), 2 to 16. Default: 6.
    #[serde(default = "default_branches", deserialize_with = "check::branches")]
    pub branches: u32,
    /// Leaf card size as a fraction of tree height, in [0.005, 0.2]. Default: 0.05.
    #[serde(default = "default_leaf_size", deserialize_with = "check::leaf_size")]
    pub leaf_size: f64,
    /// Leaf cards per terminal branch, 1 to 64. Default: 10.
    #[serde(default = "default_leaves", deserialize_with = "check::leaves")]
    pub leaves_per_branch: u32,
    /// Leaf colour, linear RGB in [0, 1].
    #[serde(default = "default_leaf_color", deserialize_with = "check::color")]
    pub leaf_color: (f64, f64, f64),
    /// Bark colour, linear RGB in [0, 1].
    #[serde(default = "default_bark_color", deserialize_with = "check::color")]
    pub bark_color: (f64, f64, f64),
    /// Random seed: the same parameters and seed give the same tree.
    #[serde(default)]
    pub seed: u64,
}

impl ProceduralTree {
    /// A tree of `crown` shape with every other parameter at its default.
    pub fn new(crown: Crown, seed: u64) -> Self {
        ProceduralTree {
            crown,
            branch_levels: default_levels(),
            branches: default_branches(),
            leaf_size: default_leaf_size(),
            leaves_per_branch: default_leaves(),
            leaf_color: default_leaf_color(),
            bark_color: default_bark_color(),
            seed,
        }
    }
}

fn default_levels() -> u32 {
    3
}
fn default_branches() -> u32 {
    6
}
fn default_leaf_size() -> f64 {
    0.05
}
fn default_leaves() -> u32 {
    10
}
fn default_leaf_color() -> (f64, f64, f64) {
    (0.10, 0.22, 0.05)
}
fn default_bark_color() -> (f64, f64, f64) {
    (0.20, 0.14, 0.09)
}

/// One species scattered over the terrain.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ForestLayer {
    /// Name of the species.
    pub species: String,
    /// Trees per hectare on allowed ground, from 0 to 10,000 (one tree per square metre).
    #[serde(deserialize_with = "check::density_per_ha")]
    pub density_per_ha: f64,
    /// Allowed terrain slope (min, max) in degrees, within [0, 90]. Default: (0, 90).
    #[serde(default = "default_slope_range", deserialize_with = "check::slope_range")]
    pub slope_deg: (f64, f64),
    /// Allowed altitude (min, max) in metres. Default: any.
    #[serde(default = "default_altitude_range", deserialize_with = "check::height_range_m")]
    pub altitude_m: (f64, f64),
    /// Optional greyscale PNG (8 or 16 bit) over the terrain's rectangle, row 0 north, that
    /// scales the density from 0 (black) to 1 (white). Path relative to the scenario.
    #[serde(default)]
    pub mask: Option<PathBuf>,
    /// Heights vary uniformly by ± this fraction of the species height, in [0, 0.9].
    /// Default: 0.2.
    #[serde(default = "default_height_variation", deserialize_with = "check::height_variation")]
    pub height_variation: f64,
    /// Random seed of this layer's placement.
    #[serde(default)]
    pub seed: u64,
}

fn default_slope_range() -> (f64, f64) {
    (0.0, 90.0)
}
fn default_altitude_range() -> (f64, f64) {
    (-20_000.0, 20_000.0)
}
fn default_height_variation() -> f64 {
    0.2
}

/// One placed tree.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TreeDesc {
    /// Name of its species.
    pub species: String,
    /// Position on the ground (x east, y north), metres; it stands on the terrain.
    #[serde(deserialize_with = "check::world_xy_m")]
    pub position: (f64, f64),
    /// Rotation about the vertical axis, degrees clockwise from north. Default: 0.
    #[serde(default, deserialize_with = "check::azimuth_deg")]
    pub yaw_deg: f64,
    /// Height in metres. Default: the species' height.
    #[serde(default, deserialize_with = "check::optional_tree_height_m")]
    pub height_m: Option<f64>,
}

/// How species are baked into light fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LightFieldDesc {
    /// View lattice resolution N: 2N(N+1)+1 views (N = 9: 181, the paper's). 1 to 16.
    #[serde(default = "default_views_n", deserialize_with = "check::views_n")]
    pub views_n: u32,
    /// Pixels per view side, a power of two from 16 to 512. Default: 128.
    #[serde(default = "default_view_resolution", deserialize_with = "check::view_resolution")]
    pub view_resolution: u32,
    /// Bits of depth stored per texel: 8 or 16. Default: 16.
    #[serde(default = "default_depth_bits", deserialize_with = "check::depth_bits")]
    pub depth_bits: u32,
}

fn default_views_n() -> u32 {
    9
}
fn default_view_resolution() -> u32 {
    128
}
fn default_depth_bits() -> u32 {
    16
}

impl Default for LightFieldDesc {
    fn default() -> Self {
        LightFieldDesc { views_n: 9, view_resolution: 128, depth_bits: 16 }
    }
}

/// How trees are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Deserialize, Serialize)]
pub enum TreeMode {
    /// The real meshes: the ground truth.
    Geometry,
    /// The nearest view on a flat card, no depth.
    Billboard,
    /// Todt's iterative reconstruction.
    Iterative,
    /// Todt's ray casting.
    Raycast,
    /// The paper's iterative-raycasting.
    #[default]
    Hybrid,
}

impl TreeMode {
    /// Every mode, in the order reports list them.
    pub const ALL: [TreeMode; 5] = [TreeMode::Geometry, TreeMode::Billboard, TreeMode::Iterative, TreeMode::Raycast, TreeMode::Hybrid];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            TreeMode::Geometry => "geometry",
            TreeMode::Billboard => "billboard",
            TreeMode::Iterative => "iterative",
            TreeMode::Raycast => "raycast",
            TreeMode::Hybrid => "hybrid",
        }
    }

    /// The mode of a command-line name.
    pub fn parse(s: &str) -> Result<Self, String> {
        TreeMode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown tree mode {s:?}: expected geometry, billboard, iterative, raycast or hybrid"))
    }
}

/// Parameters of the reconstruction algorithms, in units of the tree's bounding radius.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ImpostorParams {
    /// Most iterations of the iterative step, 1 to 16. Default: 5 (Todt).
    #[serde(default = "default_iterations", deserialize_with = "check::iterations")]
    pub max_iterations: u32,
    /// The iteration stops when the estimate moves less than this. Default: 0.002.
    #[serde(default = "default_tolerance", deserialize_with = "check::tolerance")]
    pub tolerance: f64,
    /// Steps of ray casting across the bounding sphere, 2 to 256. Default: 32.
    #[serde(default = "default_ray_steps", deserialize_with = "check::ray_steps")]
    pub ray_steps: u32,
    /// The hybrid ray-casts only where the three views disagree by more than this. Default: 0.05.
    #[serde(default = "default_threshold", deserialize_with = "check::tolerance")]
    pub hybrid_threshold: f64,
    /// Trees farther than this (metres) are drawn in `far_mode`; over the last fifth of the
    /// distance the two modes crossfade by dithering, so no tree pops. In [1, 100000].
    /// Default: 300.
    #[serde(default = "default_far_distance_m", deserialize_with = "check::far_distance_m")]
    pub far_distance_m: f64,
    /// Trees whose bounding sphere spans fewer pixels than this across the screen are drawn
    /// in `far_mode` too, however near: the far mode takes over at whichever comes first, this
    /// size or `far_distance_m`, with the same crossfade over its last fifth (in distance). The
    /// switch therefore moves out with the image's resolution and in with a wider field of
    /// view. `report error-vs-time` measures each mode's error by screen size (its "by size on
    /// screen" table) to choose it: at 24 px the billboard's error meets the hybrid's on the
    /// procedural oak (46.9 and 46.8 levels), at 48 px it is 14 % above. In [0, 4096]; 0 turns
    /// it off. Default: 24.
    #[serde(default = "default_far_below_px", deserialize_with = "check::far_below_px")]
    pub far_below_px: f64,
    /// The cheaper impostor mode for distant trees. Geometry, or the main mode itself, turns
    /// the switch off; it never applies when the main mode is Geometry. Default: Billboard.
    #[serde(default = "default_far_mode")]
    pub far_mode: TreeMode,
    /// Trees nearer than the far switch whose bounding sphere spans fewer pixels than this are
    /// drawn in `mid_mode` instead of the main mode, with the same dithered crossfade over the
    /// last fifth of the distance where they reach this size (a band that ends, at the
    /// latest, where the far mode's begins). The report's "by size on screen" table chooses
    /// it: on the procedural oak the iterative reconstruction's error is below the hybrid's
    /// up to 48 px (40.6 against 46.8 levels at 24 px, 39.5 against 41.2 at 48) and above it
    /// from 96 px (41.3 against 38.2), at a third of its time. In [0, 4096]; 0 turns it off.
    /// Default: 64.
    #[serde(default = "default_mid_below_px", deserialize_with = "check::mid_below_px")]
    pub mid_below_px: f64,
    /// The mode for trees between the main and the far mode's screen sizes. Geometry, the main
    /// mode itself, or no far switch (see `far_mode`) turns it off. Default: Iterative.
    #[serde(default = "default_mid_mode")]
    pub mid_mode: TreeMode,
}

fn default_far_distance_m() -> f64 {
    300.0
}
fn default_far_below_px() -> f64 {
    24.0
}
fn default_far_mode() -> TreeMode {
    TreeMode::Billboard
}
fn default_mid_below_px() -> f64 {
    64.0
}
fn default_mid_mode() -> TreeMode {
    TreeMode::Iterative
}

fn default_iterations() -> u32 {
    5
}
fn default_tolerance() -> f64 {
    0.002
}
fn default_ray_steps() -> u32 {
    32
}
fn default_threshold() -> f64 {
    0.05
}

impl Default for ImpostorParams {
    fn default() -> Self {
        ImpostorParams {
            max_iterations: 5,
            tolerance: 0.002,
            ray_steps: 32,
            hybrid_threshold: 0.05,
            far_distance_m: default_far_distance_m(),
            far_below_px: default_far_below_px(),
            far_mode: default_far_mode(),
            mid_below_px: default_mid_below_px(),
            mid_mode: default_mid_mode(),
        }
    }
}
