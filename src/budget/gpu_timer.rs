//! GPU time per pass from timestamp queries, and, where asked for, each pass's pipeline
//! statistics.

use super::probe::{PassProbe, PipelineCounts, STATISTICS, STATISTICS_PER_QUERY};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{mpsc, Arc};

/// Most passes one frame can time.
const MAX_PASSES: u32 = 16;

/// Times render passes on the GPU: each pass gets a begin and an end timestamp.
pub struct GpuTimer {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    names: Vec<&'static str>,
    period_ns: f64,
    /// Frames whose timestamps are on their way back (see [`GpuTimer::read_later`]).
    in_flight: VecDeque<Pending>,
    /// Read-back buffers free for the next frame.
    spare: Vec<wgpu::Buffer>,
    /// One pipeline statistics query per pass, when asked for (see [`GpuTimer::with_statistics`]).
    statistics: Option<Statistics>,
}

/// A pipeline statistics query per pass, its resolve and read-back buffers.
struct Statistics {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
}

/// Bytes of one pass's resolved statistics.
const STATISTICS_BYTES: u64 = 8 * STATISTICS_PER_QUERY;

/// Frames whose timestamps may be on their way back at once; later frames go untimed.
const MAX_IN_FLIGHT: usize = 3;

/// One frame's timestamps being read back.
struct Pending {
    buffer: wgpu::Buffer,
    names: Vec<&'static str>,
    /// 0 while mapping, 1 mapped, 2 failed (set by the mapping callback).
    state: Arc<AtomicU8>,
}

impl GpuTimer {
    /// A timer, or `None` when the device was created without `TIMESTAMP_QUERY`.
    pub fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Self> {
        if !device.features().contains(wgpu::Features::TIMESTAMP_QUERY) {
            return None;
        }
        let count = 2 * MAX_PASSES;
        let bytes = u64::from(count) * 8;
        let queries = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("pass timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count,
        });
        let buffer = |label, usage| {
            device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: bytes, usage, mapped_at_creation: false })
        };
        Some(GpuTimer {
            queries,
            resolve: buffer("timestamp resolve", wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC),
            readback: buffer("timestamp readback", wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST),
            names: Vec::new(),
            period_ns: f64::from(queue.get_timestamp_period()),
            in_flight: VecDeque::new(),
            spare: Vec::new(),
            statistics: None,
        })
    }

    /// A timer that also records each pass's pipeline statistics (vertex and fragment shader
    /// invocations, primitives), read with [`GpuTimer::read_statistics`]. Without
    /// `PIPELINE_STATISTICS_QUERY` on the device it times only; `None` without timestamps.
    pub fn with_statistics(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<Self> {
        let mut timer = Self::new(device, queue)?;
        if device.features().contains(wgpu::Features::PIPELINE_STATISTICS_QUERY) {
            let bytes = u64::from(MAX_PASSES) * STATISTICS_BYTES;
            let buffer = |label, usage| device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: bytes, usage, mapped_at_creation: false });
            timer.statistics = Some(Statistics {
                queries: device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("pass statistics"),
                    ty: wgpu::QueryType::PipelineStatistics(STATISTICS),
                    count: MAX_PASSES,
                }),
                resolve: buffer("statistics resolve", wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC),
                readback: buffer("statistics readback", wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST),
            });
        }
        Some(timer)
    }

    /// Forgets the previous frame's passes.
    pub fn begin_frame(&mut self) {
        self.names.clear();
    }

    /// The probe of the next pass (its timestamp writes and statistics query), which will be
    /// reported as `name`. Begin the pass with [`super::ProbedPass::begin`].
    ///
    /// # Panics
    /// If more than 16 passes are timed in one frame (a programming error).
    pub fn pass(&mut self, name: &'static str) -> PassProbe<'_> {
        let [probe] = self.passes([name]);
        probe
    }

    /// The probes of the next `N` passes, in order, for passes that one step records together.
    ///
    /// # Panics
    /// As [`GpuTimer::pass`].
    pub fn passes<const N: usize>(&mut self, names: [&'static str; N]) -> [PassProbe<'_>; N] {
        let first = self.names.len() as u32;
        assert!(first + N as u32 <= MAX_PASSES, "more than {MAX_PASSES} timed passes in one frame");
        self.names.extend(names);
        std::array::from_fn(|k| {
            let index = first + k as u32;
            PassProbe {
                timestamp_writes: wgpu::RenderPassTimestampWrites {
                    query_set: &self.queries,
                    beginning_of_pass_write_index: Some(2 * index),
                    end_of_pass_write_index: Some(2 * index + 1),
                },
                statistics: self.statistics.as_ref().map(|s| (&s.queries, index)),
            }
        })
    }

    /// Records the resolve of this frame's timestamps and statistics (read them with
    /// [`GpuTimer::read`], [`GpuTimer::read_statistics`] or [`GpuTimer::read_later`] after
    /// the submit).
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        let n = self.names.len() as u32;
        if n == 0 {
            return;
        }
        encoder.resolve_query_set(&self.queries, 0..2 * n, &self.resolve, 0);
        if let Some(s) = &self.statistics {
            encoder.resolve_query_set(&s.queries, 0..n, &s.resolve, 0);
        }
    }

    /// Per-pass pipeline statistics of the last submitted frame, in pass order; empty without
    /// statistics. Waits for the GPU.
    pub fn read_statistics(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Vec<(&'static str, PipelineCounts)> {
        let Some(s) = &self.statistics else {
            return Vec::new();
        };
        let bytes = self.names.len() as u64 * STATISTICS_BYTES;
        if bytes == 0 {
            return Vec::new();
        }
        let values = map_u64(device, queue, &s.resolve, &s.readback, bytes);
        self.names
            .iter()
            .enumerate()
            .map(|(i, &name)| {
                let at = i * STATISTICS_PER_QUERY as usize;
                (name, PipelineCounts::from_values(values.get(at..at + STATISTICS_PER_QUERY as usize).unwrap_or(&[])))
            })
            .collect()
    }

    /// Per-pass milliseconds of the last submitted frame, in pass order. Waits for the GPU.
    pub fn read(&self, device: &wgpu::Device, queue: &wgpu::Queue) -> Vec<(&'static str, f64)> {
        let n = 2 * self.names.len() as u64;
        if n == 0 {
            return Vec::new();
        }
        let ticks = map_u64(device, queue, &self.resolve, &self.readback, n * 8);
        if ticks.is_empty() {
            return self.names.iter().map(|&n| (n, 0.0)).collect();
        }
        self.milliseconds(&self.names, &ticks)
    }

    fn milliseconds(&self, names: &[&'static str], ticks: &[u64]) -> Vec<(&'static str, f64)> {
        names
            .iter()
            .enumerate()
            .map(|(i, &name)| {
                let (begin, end) = (ticks.get(2 * i).copied().unwrap_or(0), ticks.get(2 * i + 1).copied().unwrap_or(0));
                (name, end.saturating_sub(begin) as f64 * self.period_ns * 1e-6)
            })
            .collect()
    }

    /// Starts reading the frame just submitted back without waiting for the GPU, for hosts
    /// that keep drawing meanwhile (the viewer); [`GpuTimer::poll`] hands the times over when
    /// they arrive. Call after the frame's submit.
    pub fn read_later(&mut self, device: &wgpu::Device, queue: &wgpu::Queue) {
        let bytes = 16 * self.names.len() as u64;
        if bytes == 0 || self.in_flight.len() >= MAX_IN_FLIGHT {
            return;
        }
        let buffer = self.spare.pop().unwrap_or_else(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp readback in flight"),
                size: 16 * u64::from(MAX_PASSES),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        });
        copy_out(device, queue, &self.resolve, &buffer, bytes);
        let state = Arc::new(AtomicU8::new(0));
        let flag = state.clone();
        buffer.slice(..bytes).map_async(wgpu::MapMode::Read, move |r| flag.store(if r.is_ok() { 1 } else { 2 }, Ordering::Release));
        self.in_flight.push_back(Pending { buffer, names: self.names.clone(), state });
    }

    /// The per-pass milliseconds of the newest frame whose timestamps have arrived since the
    /// last call (see [`GpuTimer::read_later`]); `None` if none has. Never waits.
    pub fn poll(&mut self, device: &wgpu::Device) -> Option<Vec<(&'static str, f64)>> {
        let _ = device.poll(wgpu::PollType::Poll);
        let mut newest = None;
        while let Some(state) = self.in_flight.front().map(|p| p.state.load(Ordering::Acquire)) {
            if state == 0 {
                break;
            }
            let p = self.in_flight.pop_front().expect("a frame in flight");
            if state == 1 {
                let bytes = 16 * p.names.len() as u64;
                let ticks: Vec<u64> = p.buffer.slice(..bytes).get_mapped_range().map(|v| bytemuck::cast_slice(&v).to_vec()).unwrap_or_default();
                p.buffer.unmap();
                newest = Some(self.milliseconds(&p.names, &ticks));
                self.spare.push(p.buffer);
            }
        }
        newest
    }
}

/// Submits the copy of `bytes` of resolved queries from `src` into `dst`. Queue order puts it
/// after the frame's resolve and before the next frame's.
fn copy_out(device: &wgpu::Device, queue: &wgpu::Queue, src: &wgpu::Buffer, dst: &wgpu::Buffer, bytes: u64) {
    let mut encoder = device.create_command_encoder(&Default::default());
    encoder.copy_buffer_to_buffer(src, 0, dst, 0, bytes);
    queue.submit([encoder.finish()]);
}

/// Copies `bytes` of resolved queries from `src` through `readback`, waits, and returns them
/// as u64 values (empty if mapping failed).
fn map_u64(device: &wgpu::Device, queue: &wgpu::Queue, src: &wgpu::Buffer, readback: &wgpu::Buffer, bytes: u64) -> Vec<u64> {
    copy_out(device, queue, src, readback, bytes);
    let slice = readback.slice(..bytes);
    let (tx, rx) = mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    let mapped = device.poll(wgpu::PollType::wait_indefinitely()).is_ok() && matches!(rx.recv(), Ok(Ok(())));
    if !mapped {
        return Vec::new();
    }
    let values = slice.get_mapped_range().map(|v| bytemuck::cast_slice(&v).to_vec()).unwrap_or_default();
    readback.unmap();
    values
}
