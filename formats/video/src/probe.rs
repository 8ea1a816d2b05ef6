//! Stream facts as lerobot's `info.json` records them.

use std::path::Path;

use ffmpeg::{codec, format::Pixel, Packet};
use ffmpeg_next as ffmpeg;

use crate::error::ff;
use crate::{open_video, seconds, VideoError};

/// The video stream of a file. `codec` is FFmpeg's codec name (`"av1"`, `"h264"`, `"hevc"`), which
/// is what lerobot writes as `video.codec`; `fps_*` is the average frame rate (falling back to the
/// real base rate when the container has none).
#[derive(Debug, Clone, PartialEq)]
pub struct StreamInfo {
    pub codec: String,
    pub width: u32,
    pub height: u32,
    pub pix_fmt: String,
    pub fps_num: i32,
    pub fps_den: i32,
    pub time_base_num: i32,
    pub time_base_den: i32,
    /// From the container's sample table when it has one, else counted from packets.
    pub frame_count: u64,
    pub duration_s: f64,
    pub has_audio: bool,
}

pub fn probe(path: &Path) -> Result<StreamInfo, VideoError> {
    let (mut ictx, index) = open_video(path)?;
    let has_audio = ictx.streams().any(|s| s.parameters().medium() == ffmpeg::media::Type::Audio);
    let stream = ictx.stream(index).ok_or_else(|| VideoError::invalid(path, "video stream vanished"))?;
    let params = stream.parameters();
    let codec_name = params.id().name().to_string();
    // Parameters expose width/format only through a codec context; this does not open a decoder.
    let ctx = codec::context::Context::from_parameters(params).map_err(ff(path, "cannot read codec parameters"))?;
    // SAFETY: `ctx` owns a valid AVCodecContext; these are plain field reads.
    let (width, height, pix) = unsafe {
        let p = ctx.as_ptr();
        ((*p).width, (*p).height, Pixel::from((*p).pix_fmt))
    };
    let (width, height) = match (u32::try_from(width), u32::try_from(height)) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => (w, h),
        _ => return Err(VideoError::invalid(path, format!("invalid frame size {width}x{height}"))),
    };
    let pix_fmt = pix.descriptor().map_or_else(|| "unknown".to_string(), |d| d.name().to_string());
    let tb = stream.time_base();
    let fps = [stream.avg_frame_rate(), stream.rate()]
        .into_iter()
        .find(|r| r.numerator() > 0 && r.denominator() > 0)
        .ok_or_else(|| VideoError::invalid(path, "video stream has no frame rate"))?;
    let declared_frames = stream.frames();
    let stream_duration = stream.duration();

    let frame_count = if declared_frames > 0 { declared_frames as u64 } else { count_packets(&mut ictx, index, path)? };
    let duration_s = if stream_duration > 0 && tb.denominator() > 0 {
        seconds(stream_duration, tb)
    } else if ictx.duration() > 0 {
        ictx.duration() as f64 / f64::from(ffmpeg::ffi::AV_TIME_BASE)
    } else {
        frame_count as f64 * fps.denominator() as f64 / fps.numerator() as f64
    };
    Ok(StreamInfo {
        codec: codec_name,
        width,
        height,
        pix_fmt,
        fps_num: fps.numerator(),
        fps_den: fps.denominator(),
        time_base_num: tb.numerator(),
        time_base_den: tb.denominator(),
        frame_count,
        duration_s,
        has_audio,
    })
}

fn count_packets(ictx: &mut ffmpeg::format::context::Input, index: usize, path: &Path) -> Result<u64, VideoError> {
    let mut n = 0;
    let mut packet = Packet::empty();
    loop {
        match packet.read(ictx) {
            Ok(()) => n += u64::from(packet.stream() == index),
            Err(ffmpeg::Error::Eof) => return Ok(n),
            Err(e) => return Err(ff(path, "cannot read packets")(e)),
        }
    }
}
