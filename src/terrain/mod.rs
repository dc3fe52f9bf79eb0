//! The terrain: a heightmap on the CPU (heights, normals, slopes) and its chunking for the GPU.

mod chunks;
mod heightmap;

pub use chunks::{ChunkDraw, ChunkLayout, Frustum, TemplateVertex};
pub use heightmap::{normal_of, slope_deg_of, Heightmap, HeightmapError, MAX_HEIGHTMAP_SIDE};

use crate::scenario::TerrainDesc;
use glam::DVec2;

/// A loaded terrain: its heightmap and how it is cut into chunks.
#[derive(Debug, Clone)]
pub struct Terrain {
    /// Heights over the world rectangle.
    pub heightmap: Heightmap,
    /// Chunks and their height bounds.
    pub chunks: ChunkLayout,
}

impl Terrain {
    /// Loads the heightmap a terrain description names (already resolved by the scenario).
    pub fn load(desc: &TerrainDesc) -> Result<Self, HeightmapError> {
        let mut heightmap = Heightmap::load_png(
            &desc.heightmap,
            desc.height_range_m.0,
            desc.height_range_m.1,
            DVec2::from(desc.origin_m),
            DVec2::from(desc.size_m),
        )?;
        if let Some(sea) = desc.sea_level_m {
            heightmap.flood(sea as f32);
        }
        Ok(Self::from_heightmap(heightmap, desc.chunk_cells))
    }

    /// A terrain from a heightmap already in memory.
    pub fn from_heightmap(heightmap: Heightmap, chunk_cells: u32) -> Self {
        let chunks = ChunkLayout::new(&heightmap, chunk_cells);
        Terrain { heightmap, chunks }
    }
}
