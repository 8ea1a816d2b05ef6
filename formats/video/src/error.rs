//! The crate's one error type. Every variant carries the file it is about, because a converter
//! touches hundreds of MP4s and "Invalid data found" alone is useless.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// An FFmpeg call failed; `context` says which step (open, decode, write, ...).
    #[error("{}: {context}: {source}", path.display())]
    Ffmpeg {
        path: PathBuf,
        context: String,
        #[source]
        source: ffmpeg_next::Error,
    },
    /// The file or the request is unusable: no video stream, odd size for 4:2:0, mismatched
    /// concatenation inputs, unknown codec, wrong buffer length, ...
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    /// lerobot's `FrameTimestampError`: the nearest decoded frame is not within tolerance.
    #[error(
        "{}: no frame within {tolerance_s} s of timestamp {timestamp_s} s (nearest frame: {})",
        path.display(),
        nearest_s.map_or_else(|| "none decoded".to_string(), |t| format!("{t} s"))
    )]
    Timestamp { path: PathBuf, timestamp_s: f64, nearest_s: Option<f64>, tolerance_s: f64 },
}

impl VideoError {
    pub(crate) fn invalid(path: &Path, message: impl Into<String>) -> Self {
        VideoError::Invalid { path: path.to_path_buf(), message: message.into() }
    }
}

/// `map_err` helper: `.map_err(ff(path, "opening input"))`.
pub(crate) fn ff<'a>(path: &'a Path, context: &'a str) -> impl FnOnce(ffmpeg_next::Error) -> VideoError + 'a {
    move |source| VideoError::Ffmpeg { path: path.to_path_buf(), context: context.to_string(), source }
}
