//! What each render pass is measured with: its timestamps, its pipeline statistics where the
//! adapter has them, and the draws and instances it records, counted as they are recorded.
//!
//! The counts are the gate's deterministic leg (see `sylva bench`): they come from the draw
//! calls themselves, so they cannot drift from what the passes really submit.

use serde::{Deserialize, Serialize};
use std::ops::{Deref, DerefMut, Range};

/// Draw calls and instances one pass recorded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PassWork {
    /// Draw calls (`draw` and `draw_indexed`).
    pub draws: u64,
    /// Instances over all draw calls.
    pub instances: u64,
}

/// The adapter's own counts for one pass, from a pipeline statistics query.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PipelineCounts {
    /// Vertex shader invocations.
    pub vertex_invocations: u64,
    /// Primitives that entered the clipper.
    pub clipper_invocations: u64,
    /// Primitives the clipper passed on to rasterisation.
    pub primitives: u64,
    /// Fragment shader invocations.
    pub fragment_invocations: u64,
}

/// The statistics a [`PipelineCounts`] holds, in the order wgpu resolves them (flag order).
pub(super) const STATISTICS: wgpu::PipelineStatisticsTypes = wgpu::PipelineStatisticsTypes::VERTEX_SHADER_INVOCATIONS
    .union(wgpu::PipelineStatisticsTypes::CLIPPER_INVOCATIONS)
    .union(wgpu::PipelineStatisticsTypes::CLIPPER_PRIMITIVES_OUT)
    .union(wgpu::PipelineStatisticsTypes::FRAGMENT_SHADER_INVOCATIONS);

/// Values one query resolves to.
pub(super) const STATISTICS_PER_QUERY: u64 = 4;

impl PipelineCounts {
    /// From one query's resolved values, in flag order.
    pub(super) fn from_values(v: &[u64]) -> Self {
        let at = |i: usize| v.get(i).copied().unwrap_or(0);
        PipelineCounts { vertex_invocations: at(0), clipper_invocations: at(1), primitives: at(2), fragment_invocations: at(3) }
    }
}

/// How one pass is measured; made by [`super::GpuTimer::pass`].
pub struct PassProbe<'a> {
    pub(super) timestamp_writes: wgpu::RenderPassTimestampWrites<'a>,
    /// The statistics query set and this pass's query, when statistics are on.
    pub(super) statistics: Option<(&'a wgpu::QuerySet, u32)>,
}

/// A render pass that counts its draws and instances and, with a probe that has statistics,
/// records a pipeline statistics query around everything drawn in it. End it with
/// [`ProbedPass::finish`], which closes the query (wgpu refuses a pass whose query is open).
#[must_use = "finish() closes the pass's statistics query and returns what it drew"]
pub struct ProbedPass<'e> {
    pass: wgpu::RenderPass<'e>,
    statistics: bool,
    work: PassWork,
}

impl<'e> ProbedPass<'e> {
    /// Begins `desc` (whose `timestamp_writes` the probe's replace) on `encoder`.
    pub fn begin<'d>(encoder: &'e mut wgpu::CommandEncoder, mut desc: wgpu::RenderPassDescriptor<'d>, probe: Option<PassProbe<'d>>) -> Self {
        let statistics = probe.as_ref().and_then(|p| p.statistics);
        desc.timestamp_writes = probe.map(|p| p.timestamp_writes);
        let mut pass = encoder.begin_render_pass(&desc);
        if let Some((set, index)) = statistics {
            pass.begin_pipeline_statistics_query(set, index);
        }
        ProbedPass { pass, statistics: statistics.is_some(), work: PassWork::default() }
    }

    /// `RenderPass::draw`, counted.
    pub fn draw(&mut self, vertices: Range<u32>, instances: Range<u32>) {
        self.count(&instances);
        self.pass.draw(vertices, instances);
    }

    /// `RenderPass::draw_indexed`, counted.
    pub fn draw_indexed(&mut self, indices: Range<u32>, base_vertex: i32, instances: Range<u32>) {
        self.count(&instances);
        self.pass.draw_indexed(indices, base_vertex, instances);
    }

    fn count(&mut self, instances: &Range<u32>) {
        self.work.draws += 1;
        self.work.instances += u64::from(instances.end.saturating_sub(instances.start));
    }

    /// Ends the pass; returns its draws and instances.
    pub fn finish(mut self) -> PassWork {
        if self.statistics {
            self.pass.end_pipeline_statistics_query();
        }
        self.work
    }
}

impl<'e> Deref for ProbedPass<'e> {
    type Target = wgpu::RenderPass<'e>;
    fn deref(&self) -> &Self::Target {
        &self.pass
    }
}

impl DerefMut for ProbedPass<'_> {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.pass
    }
}
