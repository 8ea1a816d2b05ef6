//! Video on the system FFmpeg (through `ffmpeg-next`), for the LeRobot driver and other sinks.
//!
//! What this crate guarantees is what lerobot (PyAV backend) checks when it reads our files
//! (reference `format-lerobot.md` §9–§10):
//!
//! * [`probe`] reports the stream the way lerobot's `info.json` describes it (codec `"av1"`, …).
//! * [`decode_at`] follows lerobot's PyAV rule: seek to the keyframe at or before the first query,
//!   decode forward, take the frame with the nearest pts, fail if it is `tolerance_s` or more away.
//! * [`Encoder`] writes frame `i` at exactly `i/fps` with an average frame rate of exactly `fps`
//!   (packet duration 1 in the encoder time base *before* rescaling; without it PyAV reports
//!   ~30.5 fps for a 30 fps file).
//! * [`concat_copy`] appends episodes without re-encoding, like lerobot v3's concat demuxer step.
//! * [`trim_reencode`] cuts a frame range frame-exactly (re-encoding, since cuts need not fall on
//!   keyframes).
//!
//! Nothing here panics on file contents; every error names the file it is about.

mod decode;
mod edit;
mod encode;
mod error;
mod probe;

pub use decode::{decode_at, decode_each, RgbFrame};
pub use edit::{concat_copy, trim_reencode};
pub use encode::{Encoder, EncoderSettings};
pub use error::VideoError;
pub use probe::{probe, StreamInfo};

use std::path::Path;
use std::sync::Once;

use ffmpeg_next as ffmpeg;

/// Initialise FFmpeg once and keep its log to errors only (FFmpeg otherwise prints codec banners
/// and warnings for every file to stderr). Idempotent; every entry point calls it, so callers need
/// not, but may.
pub fn init() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // `ffmpeg::init` only registers devices on FFmpeg >= 4; it cannot meaningfully fail here,
        // and a failure would surface on the first open anyway.
        let _ = ffmpeg::init();
        ffmpeg::log::set_level(ffmpeg::log::Level::Error);
    });
}

/// `ffmpeg-next` turns paths into C strings with `unwrap()`; reject what would make it panic.
pub(crate) fn check_path(path: &Path) -> Result<(), VideoError> {
    match path.to_str() {
        Some(s) if !s.contains('\0') => Ok(()),
        _ => Err(VideoError::invalid(path, "path is not valid UTF-8 or contains a NUL byte")),
    }
}

/// Open a container and pick its best video stream.
pub(crate) fn open_video(path: &Path) -> Result<(ffmpeg::format::context::Input, usize), VideoError> {
    init();
    check_path(path)?;
    let ictx = ffmpeg::format::input(path).map_err(error::ff(path, "cannot open video"))?;
    let index = ictx
        .streams()
        .best(ffmpeg::media::Type::Video)
        .map(|s| s.index())
        .ok_or_else(|| VideoError::invalid(path, "no video stream"))?;
    Ok((ictx, index))
}

/// Seconds of `ticks` in `tb`.
/// A frame with its pixel buffer allocated. `ffmpeg-next`'s `Video::new` ignores the result of
/// `av_frame_get_buffer`, so a failed allocation would leave null planes that a later copy
/// writes through; this makes it an error instead.
pub(crate) fn allocated_frame(
    path: &Path,
    format: ffmpeg::format::Pixel,
    width: u32,
    height: u32,
) -> Result<ffmpeg::frame::Video, VideoError> {
    let frame = ffmpeg::frame::Video::new(format, width, height);
    // SAFETY: the pointer is the frame's own AVFrame, alive for this borrow.
    let planes_ok = unsafe { !(*frame.as_ptr()).data[0].is_null() };
    if planes_ok {
        Ok(frame)
    } else {
        Err(VideoError::invalid(path, format!("cannot allocate a {width}x{height} frame (out of memory?)")))
    }
}

pub(crate) fn seconds(ticks: i64, tb: ffmpeg::Rational) -> f64 {
    ticks as f64 * tb.numerator() as f64 / tb.denominator() as f64
}

/// `SwsContext` has no thread affinity, but `ffmpeg-next` does not mark its wrapper `Send`; an
/// [`Encoder`] must be movable to a worker thread, and its scaler is never shared.
pub(crate) struct Scaler(pub(crate) ffmpeg::software::scaling::Context);
// SAFETY: the context is owned by exactly one `Scaler` and only used through `&mut`.
unsafe impl Send for Scaler {}

/// The frames of a video feature as one uint8 `[frames, height, width, 3]` buffer, for
/// sinks whose format stores pixels (robomimic, RLDS): lerobot's timestamp rule with its
/// default tolerance of 1e-4 s.
pub fn decode_rgb(path: &Path, timestamps: &[f64]) -> Result<(Vec<usize>, Vec<u8>), VideoError> {
    // Each frame is written straight into its slot: one full-size copy of the episode, not two.
    let (mut h, mut w, mut data) = (0usize, 0usize, Vec::new());
    decode_each(path, timestamps, DEFAULT_TOLERANCE_S, |i, f| {
        let (fh, fw) = (f.height as usize, f.width as usize);
        if data.is_empty() {
            (h, w) = (fh, fw);
            data = vec![0u8; timestamps.len() * h * w * 3];
        }
        if (fh, fw) != (h, w) || f.data.len() != h * w * 3 {
            return Err(VideoError::invalid(
                path,
                format!("frame at {} s is {fw}x{fh}, the first was {w}x{h}", f.pts_s),
            ));
        }
        data[i * h * w * 3..(i + 1) * h * w * 3].copy_from_slice(&f.data);
        Ok(())
    })?;
    Ok((vec![h, w, 3], data))
}

/// lerobot's `tolerance_s` default.
pub const DEFAULT_TOLERANCE_S: f64 = 1e-4;
