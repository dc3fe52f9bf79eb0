//! A headless GPU context for sylva's own hosts (the command line, tests). Library users bring
//! their own device instead.
//!
//! Vulkan is preferred (lavapipe on machines without a GPU), then whatever else wgpu offers.
//! `--adapter` or `SYLVA_ADAPTER` picks an adapter by a part of its name or by backend.

use crate::budget::AdapterReport;
use std::sync::mpsc;

/// Environment variable that picks an adapter, like `--adapter`.
pub const ADAPTER_ENV: &str = "SYLVA_ADAPTER";

/// Why no GPU context could be made.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// wgpu found no adapter at all.
    #[error(
        "no usable GPU adapter: wgpu found none. Install a Vulkan driver; without a GPU, Mesa's \
         software rasteriser lavapipe works (Debian/Ubuntu: apt-get install mesa-vulkan-drivers)"
    )]
    NoAdapter,
    /// No adapter matched the requested name or backend.
    #[error("no GPU adapter matches {wanted:?}; available: {available}")]
    NoMatch {
        /// What `--adapter` or `SYLVA_ADAPTER` asked for.
        wanted: String,
        /// The adapters found, one description each.
        available: String,
    },
    /// The window system gave no surface to draw into.
    #[error("cannot draw into the window: {message}")]
    Surface {
        /// What wgpu said.
        message: String,
    },
    /// The adapter refused to create a device.
    #[error("the GPU adapter {adapter} could not create a device: {message}")]
    Device {
        /// The adapter's name.
        adapter: String,
        /// What wgpu said.
        message: String,
    },
}

/// A device of sylva's own, with what was chosen.
pub struct GpuContext {
    /// The adapter in use.
    pub adapter: wgpu::Adapter,
    /// Its device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Name, backend and driver, as reports print them.
    pub info: AdapterReport,
}

fn describe(info: &wgpu::AdapterInfo) -> String {
    format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type)
}

/// Preference order when nothing is requested: Vulkan first, then real GPUs before software.
fn rank(info: &wgpu::AdapterInfo) -> (u8, u8) {
    let backend = u8::from(info.backend != wgpu::Backend::Vulkan);
    let device = match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    (backend, device)
}

fn matches(info: &wgpu::AdapterInfo, wanted: &str) -> bool {
    let wanted = wanted.to_lowercase();
    info.name.to_lowercase().contains(&wanted) || format!("{:?}", info.backend).to_lowercase() == wanted
}

/// Creates a headless device. `wanted` (or else `SYLVA_ADAPTER`) names an adapter by part of
/// its name or by backend ("vulkan", "gl").
pub fn create_headless(wanted: Option<&str>) -> Result<GpuContext, GpuError> {
    let env = std::env::var(ADAPTER_ENV).ok().filter(|s| !s.is_empty());
    let wanted = wanted.map(str::to_owned).or(env);
    // One instance per backend: GL's instance probes EGL display platforms as soon as it is
    // created, so it is only made when Vulkan has nothing or another adapter is asked for.
    let adapters_of = |backends: wgpu::Backends| {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends,
            ..wgpu::InstanceDescriptor::new_without_display_handle_from_env()
        });
        pollster::block_on(instance.enumerate_adapters(backends))
    };
    let mut adapters = adapters_of(wgpu::Backends::VULKAN);
    let wants_other = wanted.as_deref().is_some_and(|w| !w.eq_ignore_ascii_case("vulkan"));
    if adapters.is_empty() || wants_other {
        adapters.extend(adapters_of(wgpu::Backends::GL));
    }
    if adapters.is_empty() {
        return Err(GpuError::NoAdapter);
    }
    open(adapters, wanted.as_deref())
}

/// What sylva needs of a device beyond core WebGPU: a 32-bit float depth with a stencil
/// ([`crate::render::DEPTH_FORMAT`]). A host that opens its own device must ask for it.
pub const REQUIRED_FEATURES: wgpu::Features = wgpu::Features::DEPTH32FLOAT_STENCIL8;

/// Picks an adapter of `adapters` (best first, or the one `wanted` names) and opens its device.
fn open(mut adapters: Vec<wgpu::Adapter>, wanted: Option<&str>) -> Result<GpuContext, GpuError> {
    if adapters.is_empty() {
        return Err(GpuError::NoAdapter);
    }
    adapters.sort_by_key(|a| rank(&a.get_info()));
    let adapter = match wanted {
        Some(w) => {
            let found = adapters.iter().position(|a| matches(&a.get_info(), w));
            let Some(i) = found else {
                let available = adapters.iter().map(|a| describe(&a.get_info())).collect::<Vec<_>>().join("; ");
                return Err(GpuError::NoMatch { wanted: w.to_owned(), available });
            };
            adapters.swap_remove(i)
        }
        None => adapters.swap_remove(0),
    };
    let info = adapter.get_info();
    if !adapter.features().contains(REQUIRED_FEATURES) {
        return Err(GpuError::Device { adapter: info.name.clone(), message: format!("it lacks {REQUIRED_FEATURES:?}, which sylva needs") });
    }
    // Timestamps give per-pass GPU times and pipeline statistics the bench's work counters
    // (both optional).
    let features = REQUIRED_FEATURES | (adapter.features() & (wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::PIPELINE_STATISTICS_QUERY));
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("sylva"),
        required_features: features,
        required_limits: adapter.limits(),
        ..Default::default()
    }))
    .map_err(|e| GpuError::Device { adapter: info.name.clone(), message: e.to_string() })?;
    let report = AdapterReport {
        name: info.name.clone(),
        backend: format!("{:?}", info.backend).to_lowercase(),
        driver: format!("{} {}", info.driver, info.driver_info).trim().to_owned(),
    };
    tracing::info!("adapter: {}, driver {}", describe(&info), report.driver);
    Ok(GpuContext { adapter, device, queue, info: report })
}

/// A context whose adapter can present to `window`, and the window's surface. Vulkan is
/// preferred, then GL; `wanted` (or `SYLVA_ADAPTER`) picks as for [`create_headless`].
pub fn create_for_window(window: std::sync::Arc<winit::window::Window>, wanted: Option<&str>) -> Result<(GpuContext, wgpu::Surface<'static>), GpuError> {
    let env = std::env::var(ADAPTER_ENV).ok().filter(|s| !s.is_empty());
    let wanted = wanted.map(str::to_owned).or(env);
    let backends = wgpu::Backends::VULKAN | wgpu::Backends::GL;
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends,
        ..wgpu::InstanceDescriptor::new_with_display_handle_from_env(Box::new(window.clone()))
    });
    let surface = instance.create_surface(window).map_err(|e| GpuError::Surface { message: e.to_string() })?;
    let adapters: Vec<wgpu::Adapter> =
        pollster::block_on(instance.enumerate_adapters(backends)).into_iter().filter(|a| a.is_surface_supported(&surface)).collect();
    Ok((open(adapters, wanted.as_deref())?, surface))
}

/// Maps a read-back buffer of `rows` rows of `padded_row` bytes, waits for the GPU, and
/// returns the first `row` bytes of each row (zeros if mapping failed).
pub fn read_rows(device: &wgpu::Device, buffer: &wgpu::Buffer, padded_row: u32, row: u32, rows: u32) -> Vec<u8> {
    let slice = buffer.slice(..);
    let (tx, rx) = mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    let _ = device.poll(wgpu::PollType::wait_indefinitely());
    let row = row as usize;
    let mut pixels = Vec::with_capacity(row * rows as usize);
    if let (Ok(Ok(())), Ok(view)) = (rx.recv(), slice.get_mapped_range()) {
        for r in view.chunks(padded_row as usize) {
            pixels.extend_from_slice(&r[..row]);
        }
    }
    buffer.unmap();
    pixels.resize(row * rows as usize, 0);
    pixels
}

/// Bytes a texture holds, all mip levels and layers (for the work counters' texture memory).
pub fn texture_bytes(texture: &wgpu::Texture) -> u64 {
    let per_texel = u64::from(texture.format().block_copy_size(None).unwrap_or(4));
    let layers = u64::from(texture.depth_or_array_layers());
    (0..texture.mip_level_count())
        .map(|level| u64::from((texture.width() >> level).max(1)) * u64::from((texture.height() >> level).max(1)))
        .sum::<u64>()
        * layers
        * per_texel
}
