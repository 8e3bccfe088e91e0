//! Finding a wgpu adapter and opening a device on it.

use super::config::{AdapterChoice, ENV_REQUIRE_ADAPTER, RenderConfig};
use super::error::RenderError;
use super::renderer::Renderer;
use crate::camera::Camera;

/// What the renderer runs on, for logs and benchmark reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdapterSummary {
    /// The adapter's name (`llvmpipe (LLVM 19.1.7, 256 bits)` for lavapipe).
    pub name: String,
    /// The graphics API (`Vulkan`, `Metal`, ...).
    pub backend: String,
    /// `Cpu` for software adapters, `DiscreteGpu`, `IntegratedGpu`, ...
    pub device_type: String,
    /// Driver name and version, when the backend reports them.
    pub driver: String,
}

impl AdapterSummary {
    /// Whether this is a software (CPU) adapter such as lavapipe.
    pub fn is_cpu(&self) -> bool {
        self.device_type == "Cpu"
    }
}

impl std::fmt::Display for AdapterSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {}", self.name, self.backend, self.device_type)?;
        if !self.driver.is_empty() {
            write!(f, ", {}", self.driver)?;
        }
        write!(f, ")")
    }
}

/// An open device and its queue.
pub(crate) struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub summary: AdapterSummary,
}

/// Opens a device on the adapter `choice` asks for.
pub(crate) fn open(choice: AdapterChoice) -> Result<Gpu, RenderError> {
    // The instance honours wgpu's own variables too (WGPU_BACKEND, WGPU_ADAPTER_NAME, ...).
    // Vulkan (lavapipe without a GPU), Metal or DX12 unless WGPU_BACKEND asks for GL: probing
    // GL loads libglvnd's EGL, whose per-thread state freed at thread exit raced the process's
    // exit handlers in multi-run commands ("double free or corruption" aborts at exit).
    let mut descriptor = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    descriptor.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
    let backends = descriptor.backends;
    let instance = wgpu::Instance::new(descriptor);
    let force_fallback_adapter = choice == AdapterChoice::CpuFallback;
    // No surface: we render off-screen only, so any adapter that can render will do.
    let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter,
        ..Default::default()
    }))
    .map_err(|e| RenderError::NoAdapter {
        wanted: if force_fallback_adapter {
            "the CPU fallback adapter"
        } else {
            "any adapter"
        },
        backends: format!("{backends:?}"),
        message: e.to_string(),
    })?;
    let info = adapter.get_info();
    let summary = AdapterSummary {
        name: info.name.clone(),
        backend: format!("{:?}", info.backend),
        device_type: format!("{:?}", info.device_type),
        driver: [info.driver.as_str(), info.driver_info.as_str()]
            .iter()
            .filter(|s| !s.is_empty())
            .copied()
            .collect::<Vec<_>>()
            .join(" "),
    };
    // WebGPU's default limits are enough (3 colour targets, 8192 px textures) and hold on
    // every adapter we target; asking for no optional feature keeps lavapipe and GPUs alike.
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("sandservo renderer"),
        required_limits: wgpu::Limits::default().using_resolution(adapter.limits()),
        memory_hints: wgpu::MemoryHints::Performance,
        ..Default::default()
    }))
    .map_err(|e| RenderError::NoDevice {
        adapter: info.name.clone(),
        message: e.to_string(),
    })?;
    Ok(Gpu {
        device,
        queue,
        summary,
    })
}

/// For tests: a renderer, or `None` after printing a clear skip message when no adapter exists.
///
/// # Panics
/// When there is no adapter and `SANDSERVO_REQUIRE_GPU_ADAPTER=1` (CI, where lavapipe must be
/// installed: a test that silently skipped would hide a broken set-up), and on any other
/// renderer error (a bug, not a missing adapter).
pub fn renderer_or_skip(test: &str, camera: &Camera, config: RenderConfig) -> Option<Renderer> {
    match Renderer::new(camera, config) {
        Ok(r) => Some(r),
        Err(e @ RenderError::NoAdapter { .. }) => {
            if std::env::var(ENV_REQUIRE_ADAPTER).is_ok_and(|v| v == "1") {
                panic!("{test}: {e} and {ENV_REQUIRE_ADAPTER}=1");
            }
            eprintln!("{test}: skipped: {e} (set {ENV_REQUIRE_ADAPTER}=1 to fail instead)");
            None
        }
        Err(e) => panic!("{test}: could not create the renderer: {e}"),
    }
}
