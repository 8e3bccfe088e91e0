//! The renderer's error type.

use crate::camera::CameraError;

/// Everything the renderer can refuse or fail at.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No wgpu adapter matched the request (no GPU, and no software Vulkan such as Mesa's
    /// lavapipe).
    #[error(
        "no wgpu adapter found ({wanted}; backends {backends}): {message}. Install a GPU \
         driver or Mesa's lavapipe (Debian: mesa-vulkan-drivers libvulkan1)"
    )]
    NoAdapter {
        /// What was asked for (`any adapter` or `the CPU fallback adapter`).
        wanted: &'static str,
        /// The backends searched.
        backends: String,
        /// wgpu's reason.
        message: String,
    },
    /// The adapter refused to create a device.
    #[error("wgpu adapter `{adapter}` refused a device: {message}")]
    NoDevice {
        /// The adapter's name.
        adapter: String,
        /// wgpu's reason.
        message: String,
    },
    /// The camera specification is invalid.
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// A scene view is not renderable (e.g. mismatched lengths, non-finite numbers).
    #[error("cannot render this scene view: `{field}`: {reason}")]
    InvalidView {
        /// The field of the view, e.g. `grains.albedo`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A render configuration value is outside its domain.
    #[error("invalid render configuration: `{field}`: {reason}")]
    InvalidConfig {
        /// The field, e.g. `effects.noise_std_dn`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The GPU reported an error (validation, out of memory, lost device, failed readback).
    #[error("GPU error while {during}: {message}")]
    Gpu {
        /// What the renderer was doing.
        during: &'static str,
        /// wgpu's message.
        message: String,
    },
}

pub(crate) fn invalid_view(field: &str, reason: impl Into<String>) -> RenderError {
    RenderError::InvalidView {
        field: field.to_string(),
        reason: reason.into(),
    }
}

pub(crate) fn invalid_config(field: &str, reason: impl Into<String>) -> RenderError {
    RenderError::InvalidConfig {
        field: field.to_string(),
        reason: reason.into(),
    }
}

pub(crate) fn gpu(during: &'static str, message: impl std::fmt::Display) -> RenderError {
    RenderError::Gpu {
        during,
        message: message.to_string(),
    }
}
