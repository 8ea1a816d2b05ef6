//! Episode-level editing: stream-copy concatenation (lerobot v3's append step) and frame-exact
//! trimming.

use std::path::{Path, PathBuf};

use ffmpeg::{codec, encoder, Dictionary, Packet, Rational};
use ffmpeg_next as ffmpeg;

use crate::decode::decode_sorted;
use crate::error::ff;
use crate::{check_path, open_video, probe, Encoder, EncoderSettings, StreamInfo, VideoError};

/// Concatenate `inputs` into one MP4 without re-encoding (like lerobot's `concatenate_video_files`:
/// concat demuxer, stream copy, `movflags=faststart`).
///
/// Input `k` starts where input `k-1` ended: its start plus its `frame_count / fps`, so frame `j`
/// of input `k` lands at `start[k] + j/fps`, which is what v3 `from_timestamp` points at.
/// Inputs must share codec, size, pix_fmt and fps (packets are copied, so the decoder
/// configuration must fit all of them); the first input that differs is named in the error.
/// Only the video stream is copied. Returns each input's start time in seconds.
pub fn concat_copy(inputs: &[PathBuf], output: &Path) -> Result<Vec<f64>, VideoError> {
    crate::init();
    check_path(output)?;
    let Some(first_path) = inputs.first() else {
        return Err(VideoError::invalid(output, "no inputs to concatenate"));
    };
    if inputs.iter().any(|p| p == output) {
        return Err(VideoError::invalid(output, "output is also one of the inputs"));
    }
    let infos = inputs.iter().map(|p| probe(p)).collect::<Result<Vec<_>, _>>()?;
    let first = &infos[0];
    for (path, info) in inputs.iter().zip(&infos).skip(1) {
        let diff = differences(first, info);
        if !diff.is_empty() {
            return Err(VideoError::invalid(
                path,
                format!("cannot be concatenated with {}: {}", first_path.display(), diff.join(", ")),
            ));
        }
    }
    let fps = Rational(first.fps_num, first.fps_den);

    let mut octx = ffmpeg::format::output_as(output, "mp4").map_err(ff(output, "cannot create output"))?;
    {
        let (ictx, index) = open_video(first_path)?;
        let ist = ictx.stream(index).ok_or_else(|| VideoError::invalid(first_path, "video stream vanished"))?;
        let mut ost = octx.add_stream(encoder::find(codec::Id::None)).map_err(ff(output, "cannot add video stream"))?;
        ost.set_parameters(ist.parameters());
        // The input's codec tag belongs to its container; let the muxer choose its own.
        // SAFETY: plain field write on the stream's own AVCodecParameters.
        unsafe { (*ost.parameters().as_mut_ptr()).codec_tag = 0 };
        ost.set_time_base(ist.time_base());
        ost.set_avg_frame_rate(fps);
        ost.set_rate(fps);
    }
    let mut opts = Dictionary::new();
    opts.set("movflags", "faststart");
    octx.write_header_with(opts).map_err(ff(output, "cannot write MP4 header"))?;
    let out_tb =
        octx.stream(0).map(|s| s.time_base()).ok_or_else(|| VideoError::invalid(output, "output stream vanished"))?;
    let frame_ticks = frames_to_ticks(1, fps, out_tb).max(1);

    let mut starts = Vec::with_capacity(inputs.len());
    let mut frames_before: u64 = 0;
    for (path, info) in inputs.iter().zip(&infos) {
        starts.push(frames_before as f64 * f64::from(fps.denominator()) / f64::from(fps.numerator()));
        let offset = frames_to_ticks(frames_before, fps, out_tb);
        let (mut ictx, index) = open_video(path)?;
        let (in_tb, in_start) = {
            let s = ictx.stream(index).ok_or_else(|| VideoError::invalid(path, "video stream vanished"))?;
            (s.time_base(), s.start_time())
        };
        // Like the concat demuxer: shift each file so its own start time maps to its offset.
        let in_start = if in_start == ffmpeg::ffi::AV_NOPTS_VALUE { 0 } else { in_start };
        let mut packets = 0u64;
        let mut packet = Packet::empty();
        loop {
            match packet.read(&mut ictx) {
                Ok(()) => {}
                Err(ffmpeg::Error::Eof) => break,
                Err(e) => return Err(ff(path, "cannot read video packets")(e)),
            }
            if packet.stream() != index {
                continue;
            }
            packet.set_pts(packet.pts().map(|t| t - in_start));
            packet.set_dts(packet.dts().map(|t| t - in_start));
            packet.rescale_ts(in_tb, out_tb);
            packet.set_pts(packet.pts().map(|t| t + offset));
            packet.set_dts(packet.dts().map(|t| t + offset));
            if packet.duration() <= 0 {
                // Keeps the output's average frame rate exact (see the encoder).
                packet.set_duration(frame_ticks);
            }
            packet.set_stream(0);
            packet.set_position(-1);
            packet
                .write_interleaved(&mut octx)
                .map_err(ff(path, &format!("cannot copy packet into {}", output.display())))?;
            packets += 1;
        }
        if packets != info.frame_count {
            return Err(VideoError::invalid(
                path,
                format!(
                    "has {packets} video packets but {} frames; timestamps of later inputs would be wrong",
                    info.frame_count
                ),
            ));
        }
        frames_before += info.frame_count;
    }
    octx.write_trailer().map_err(ff(output, "cannot finish MP4"))?;
    Ok(starts)
}

/// What keeps two streams from being concatenated by stream copy.
fn differences(a: &StreamInfo, b: &StreamInfo) -> Vec<String> {
    let mut d = Vec::new();
    if a.codec != b.codec {
        d.push(format!("codec {} vs {}", b.codec, a.codec));
    }
    if (a.width, a.height) != (b.width, b.height) {
        d.push(format!("size {}x{} vs {}x{}", b.width, b.height, a.width, a.height));
    }
    if a.pix_fmt != b.pix_fmt {
        d.push(format!("pix_fmt {} vs {}", b.pix_fmt, a.pix_fmt));
    }
    if i64::from(a.fps_num) * i64::from(b.fps_den) != i64::from(b.fps_num) * i64::from(a.fps_den) {
        d.push(format!("fps {}/{} vs {}/{}", b.fps_num, b.fps_den, a.fps_num, a.fps_den));
    }
    d
}

/// `frames / fps` seconds in ticks of `tb`, rounded to nearest (exact for 1/15360 and 30 fps).
fn frames_to_ticks(frames: u64, fps: Rational, tb: Rational) -> i64 {
    let num = i128::from(frames) * i128::from(fps.denominator()) * i128::from(tb.denominator());
    let den = i128::from(fps.numerator()) * i128::from(tb.numerator());
    if den <= 0 {
        return 0;
    }
    i64::try_from((num + den / 2) / den).unwrap_or(i64::MAX)
}

/// Frames `[start_frame, end_frame)` of `input` (frame `i` at `i/fps`), decoded and re-encoded
/// into `output` starting at pts 0. Re-encoding, because a cut need not start on a keyframe.
///
/// Each frame must be found within half a frame of `i/fps`, so a missing frame is an error
/// rather than a silently repeated neighbour, while time-base rounding is tolerated.
/// Returns the number of frames written.
pub fn trim_reencode(
    input: &Path,
    start_frame: u64,
    end_frame: u64,
    fps: u32,
    output: &Path,
    settings: &EncoderSettings,
) -> Result<u64, VideoError> {
    crate::init();
    if end_frame <= start_frame {
        return Err(VideoError::invalid(input, format!("empty frame range [{start_frame}, {end_frame})")));
    }
    if fps == 0 {
        return Err(VideoError::invalid(input, "frame rate 0"));
    }
    if input == output {
        return Err(VideoError::invalid(output, "output is the input"));
    }
    let queries: Vec<f64> = (start_frame..end_frame).map(|i| i as f64 / f64::from(fps)).collect();
    let mut enc: Option<Encoder> = None;
    decode_sorted(input, &queries, 0.5 / f64::from(fps), |_, frame| {
        let e = match &mut enc {
            Some(e) => e,
            None => enc.insert(Encoder::create(output, frame.width, frame.height, fps, settings)?),
        };
        e.push_rgb(&frame.data)
    })?;
    enc.ok_or_else(|| VideoError::invalid(input, "no frames decoded"))?.finish()
}
