//! The crate's one error type.

/// Everything that can go wrong in the controller. Bad input (images, contours, parameters) is
/// reported here, never by a panic.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControllerError {
    /// An image with no pixels.
    #[error("{what}: empty image (0 x 0 pixels or no data)")]
    EmptyImage {
        /// Which image.
        what: &'static str,
    },
    /// An image too large for OpenCV's `i32` sizes.
    #[error("{what}: image of {width_px} x {height_px} px is too large")]
    ImageTooLarge {
        /// Which image.
        what: &'static str,
        /// Width, px.
        width_px: u32,
        /// Height, px.
        height_px: u32,
    },
    /// Two images that must be aligned have different sizes.
    #[error("{what}: image sizes differ: {current_px:?} vs {desired_px:?} (width x height, px)")]
    SizeMismatch {
        /// Which operation.
        what: &'static str,
        /// Size of the current image `[w, h]`, px.
        current_px: [u32; 2],
        /// Size of the desired image `[w, h]`, px.
        desired_px: [u32; 2],
    },
    /// Two images that must be comparable have different channel counts (e.g. grey vs RGB).
    #[error("{what}: channel counts differ: {current} vs {desired}")]
    ChannelMismatch {
        /// Which operation.
        what: &'static str,
        /// Channels of the current image.
        current: u8,
        /// Channels of the desired image.
        desired: u8,
    },
    /// An image whose pixel format the controller does not take.
    #[error("{what}: unsupported pixel format {format} (want 8-bit grey, grey+alpha, RGB or RGBA)")]
    UnsupportedFormat {
        /// Which image.
        what: &'static str,
        /// The format, as the `image` crate names it.
        format: String,
    },
    /// The sand mask is empty where sand was needed.
    #[error("{what}: no sand found")]
    NoSand {
        /// Where.
        what: &'static str,
    },
    /// There is sand, but none of its boundary with the floor lies in the region.
    #[error("{what}: no sand/floor boundary inside {roi_px:?} (u, v, w, h px)")]
    NoBoundary {
        /// Where.
        what: &'static str,
        /// The region searched `[u, v, w, h]`, px.
        roi_px: [u32; 4],
    },
    /// A ROI that does not lie inside the image.
    #[error(
        "ROI {roi_px:?} (u, v, w, h px) is empty or outside the {width_px} x {height_px} image"
    )]
    RoiOutsideImage {
        /// The ROI `[u, v, w, h]`, px.
        roi_px: [u32; 4],
        /// Image width, px.
        width_px: u32,
        /// Image height, px.
        height_px: u32,
    },
    /// No pixel or tap cell lies in the workspace polygon.
    #[error("{what}: nothing lies inside the workspace polygon")]
    OutsideWorkspace {
        /// Where.
        what: &'static str,
    },
    /// Two contours that must be matched have different numbers of samples.
    #[error("contours have different sample counts: {current} vs {desired}")]
    ContourLengthMismatch {
        /// Samples of the current contour.
        current: usize,
        /// Samples of the desired contour.
        desired: usize,
    },
    /// A contour with no samples, or a non-finite sample.
    #[error("{what}: contour is empty or has a non-finite sample")]
    BadContour {
        /// Which contour.
        what: &'static str,
    },
    /// A parameter outside its usable range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParam {
        /// The field, as in the config (`contour.samples`).
        name: &'static str,
        /// Why.
        reason: String,
    },
    /// An OpenCV call failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// The plant (simulator, arm, camera) failed; the arm is stopped.
    #[error("plant: {0}")]
    Plant(#[from] crate::plant::PlantError),
    /// Visual servoing of an action failed (tool lost, camera stopped, leg timed out); the arm
    /// is stopped.
    #[error("servo: {0}")]
    Servo(#[from] crate::servo::ServoError),
    /// The learned push strategy was chosen but no network is loaded.
    #[error(
        "push strategy `learned` needs a trained network, and none is loaded \
         (choose `max` or `average`, or load a model)"
    )]
    NoPushModel,
    /// The learned push model failed or predicted a non-finite push.
    #[error("push model: {0}")]
    PushModel(String),
    /// Reading the operator's keys or writing the run's output failed.
    #[error("{path}: {message}")]
    Io {
        /// The file or stream.
        path: String,
        /// What failed.
        message: String,
    },
    /// A folder another process is writing (one writer per folder).
    #[error(
        "{path}: in use by {holder}: one writer per folder; wait for it or choose another folder"
    )]
    FolderBusy {
        /// The folder.
        path: String,
        /// Who holds it (process, host, command, since when).
        holder: String,
    },
}

/// The crate's result type.
pub type Result<T, E = ControllerError> = std::result::Result<T, E>;
