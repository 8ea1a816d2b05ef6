//! MP4 writing with lerobot's encoder settings (reference §9).

use std::path::{Path, PathBuf};
use std::str::FromStr;

use ffmpeg::codec::threading;
use ffmpeg::error::EAGAIN;
use ffmpeg::format::Pixel;
use ffmpeg::software::scaling;
use ffmpeg::{codec, encoder, frame, Dictionary, Packet, Rational};
use ffmpeg_next as ffmpeg;

use crate::error::ff;
use crate::{check_path, Scaler, VideoError};

/// Encoder choice and the options lerobot passes to it.
///
/// `codec` is an FFmpeg encoder name (`libsvtav1`, `libx264`, `libaom-av1`, `libx265`) or one of
/// lerobot's aliases: `av1` → `libsvtav1`, `h264` → `libx264`, `hevc` → `libx265`.
/// `gop`, `crf` and `preset` go to the encoder as the options `g`, `crf`, `preset`, exactly as
/// lerobot's PyAV writer passes them; an option the encoder does not know is an error rather than
/// silently ignored (libaom-av1 has no `preset`, for instance).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EncoderSettings {
    pub codec: String,
    pub pix_fmt: String,
    pub gop: u32,
    pub crf: u32,
    pub preset: Option<String>,
}

impl Default for EncoderSettings {
    /// lerobot 0.6.1's `VideoEncoderConfig`: libsvtav1, yuv420p, g=2, crf=30, preset 12.
    /// The preset is SVT-AV1's numeric scale; for another codec use [`EncoderSettings::for_codec`].
    fn default() -> Self {
        EncoderSettings {
            codec: "libsvtav1".to_string(),
            pix_fmt: "yuv420p".to_string(),
            gop: 2,
            crf: 30,
            preset: Some("12".to_string()),
        }
    }
}

impl EncoderSettings {
    /// lerobot's defaults for `codec`: g=2, crf=30, yuv420p, and preset 12 only for SVT-AV1 (a
    /// numeric preset means nothing to x264/x265, and libaom-av1 has none).
    pub fn for_codec(codec: &str) -> Self {
        let preset = (resolve_codec(codec) == "libsvtav1").then(|| "12".to_string());
        EncoderSettings { codec: codec.to_string(), preset, ..Default::default() }
    }
}

/// lerobot's codec aliases → FFmpeg encoder names.
fn resolve_codec(name: &str) -> &str {
    match name {
        "av1" => "libsvtav1",
        "h264" => "libx264",
        "hevc" => "libx265",
        other => other,
    }
}

/// Writes RGB frames into an MP4, frame `i` at pts `i/fps`.
///
/// Call [`Encoder::finish`]; dropping an encoder leaves an unfinished (unplayable) file.
pub struct Encoder {
    path: PathBuf,
    octx: ffmpeg::format::context::Output,
    encoder: Lifecycle<encoder::Video>,
    scaler: Scaler,
    rgb: frame::Video,
    pix: Pixel,
    width: u32,
    height: u32,
    encoder_tb: Rational,
    stream_tb: Rational,
    next_pts: i64,
    packets: u64,
}

impl Encoder {
    pub fn create(
        path: &Path,
        width: u32,
        height: u32,
        fps: u32,
        settings: &EncoderSettings,
    ) -> Result<Encoder, VideoError> {
        crate::init();
        check_path(path)?;
        let name = resolve_codec(&settings.codec);
        let codec = encoder::find_by_name(name).ok_or_else(|| {
            VideoError::invalid(path, format!("encoder {name} is not available in this FFmpeg build"))
        })?;
        let pix = Pixel::from_str(&settings.pix_fmt)
            .map_err(|_| VideoError::invalid(path, format!("unknown pixel format {:?}", settings.pix_fmt)))?;
        let fps_i = i32::try_from(fps).ok().filter(|&f| f > 0);
        let Some(fps_i) = fps_i else {
            return Err(VideoError::invalid(path, format!("invalid frame rate {fps}")));
        };
        if width == 0 || height == 0 || width > 16384 || height > 16384 {
            return Err(VideoError::invalid(path, format!("invalid frame size {width}x{height}")));
        }
        // 4:2:0 (and 4:2:2) chroma is subsampled by 2: an odd size cannot be represented. We do not
        // pad, because the decoded frames would then not be the frames we were given.
        if let Some(d) = pix.descriptor() {
            let (cw, ch) = (1u32 << d.log2_chroma_w(), 1u32 << d.log2_chroma_h());
            if width % cw != 0 || height % ch != 0 {
                return Err(VideoError::invalid(
                    path,
                    format!(
                        "frame size {width}x{height} is not a multiple of {cw}x{ch}, which {} requires",
                        settings.pix_fmt
                    ),
                ));
            }
        }

        // Always MP4, whatever the extension (temporary files often have none).
        let mut octx = ffmpeg::format::output_as(path, "mp4").map_err(ff(path, "cannot create output"))?;
        let global_header = octx.format().flags().contains(ffmpeg::format::Flags::GLOBAL_HEADER);
        let encoder_tb = Rational(1, fps_i);
        let mut ctx = codec::context::Context::new_with_codec(codec);
        ctx.set_threading(threading::Config { count: 0, ..Default::default() });
        let mut enc = ctx.encoder().video().map_err(ff(path, "cannot set up encoder"))?;
        enc.set_width(width);
        enc.set_height(height);
        enc.set_format(pix);
        enc.set_time_base(encoder_tb);
        enc.set_frame_rate(Some(Rational(fps_i, 1)));
        // Closed GOPs: with FFmpeg 5.1's SVT-AV1 wrapper an open GOP makes forward keyframes
        // that the container does not flag, so a g=2 file has one seekable frame per episode and
        // random access (lerobot's loader) decodes from the start. lerobot's own files (PyAV's
        // FFmpeg) have a flagged keyframe every g frames; closed GOPs give the same.
        let mut flags = codec::Flags::CLOSED_GOP;
        if global_header {
            flags |= codec::Flags::GLOBAL_HEADER;
        }
        enc.set_flags(flags);
        let mut opts = Dictionary::new();
        opts.set("g", &settings.gop.to_string());
        opts.set("crf", &settings.crf.to_string());
        if let Some(p) = &settings.preset {
            opts.set("preset", p);
        }
        // SVT-AV1 1.x rejects frames under 64x64 and says so only on its own log.
        let hint = if name == "libsvtav1" && (width < 64 || height < 64) {
            format!(" (SVT-AV1 needs frames of at least 64x64, got {width}x{height})")
        } else {
            String::new()
        };
        let encoder = Lifecycle(Some(open_encoder(enc, codec, opts, path, name, &hint)?));

        let mut ost = octx.add_stream(codec).map_err(ff(path, "cannot add video stream"))?;
        ost.set_parameters(&*encoder);
        ost.set_time_base(encoder_tb);
        ost.set_avg_frame_rate(Rational(fps_i, 1));
        ost.set_rate(Rational(fps_i, 1));
        octx.write_header().map_err(ff(path, "cannot write MP4 header"))?;
        // The muxer picks its own time base (1/15360 for 30 fps); read it back after the header.
        let stream_tb = octx.stream(0).map(|s| s.time_base()).unwrap_or(encoder_tb);

        let scaler = scaling::Context::get(Pixel::RGB24, width, height, pix, width, height, scaling::Flags::BILINEAR)
            .map_err(ff(path, "cannot convert RGB frames"))?;
        Ok(Encoder {
            path: path.to_path_buf(),
            octx,
            encoder,
            scaler: Scaler(scaler),
            rgb: crate::allocated_frame(path, Pixel::RGB24, width, height)?,
            pix,
            width,
            height,
            encoder_tb,
            stream_tb,
            next_pts: 0,
            packets: 0,
        })
    }

    /// Append one frame: RGB24, `width * height * 3` bytes, rows top to bottom, no padding.
    pub fn push_rgb(&mut self, rgb: &[u8]) -> Result<(), VideoError> {
        let row = self.width as usize * 3;
        if rgb.len() != row * self.height as usize {
            return Err(VideoError::invalid(
                &self.path,
                format!(
                    "frame has {} bytes, expected {}x{}x3 = {}",
                    rgb.len(),
                    self.width,
                    self.height,
                    row * self.height as usize
                ),
            ));
        }
        let stride = self.rgb.stride(0);
        let plane = self.rgb.data_mut(0);
        for (y, src) in rgb.chunks_exact(row).enumerate() {
            plane[y * stride..y * stride + row].copy_from_slice(src);
        }
        // A fresh yuv frame each time: the encoder may keep a reference to the one it was sent.
        let mut yuv = crate::allocated_frame(&self.path, self.pix, self.width, self.height)?;
        self.scaler.0.run(&self.rgb, &mut yuv).map_err(ff(&self.path, "cannot convert RGB frame"))?;
        yuv.set_pts(Some(self.next_pts));
        self.next_pts += 1;
        self.encoder.send_frame(&yuv).map_err(ff(&self.path, "cannot encode frame"))?;
        self.drain()
    }

    /// Flush the encoder and finish the file; returns the number of frames (packets) written.
    pub fn finish(mut self) -> Result<u64, VideoError> {
        if self.next_pts == 0 {
            return Err(VideoError::invalid(&self.path, "no frames were pushed; an empty MP4 is not a video"));
        }
        self.encoder.send_eof().map_err(ff(&self.path, "cannot flush encoder"))?;
        self.drain()?;
        self.octx.write_trailer().map_err(ff(&self.path, "cannot finish MP4"))?;
        Ok(self.packets)
    }

    fn drain(&mut self) -> Result<(), VideoError> {
        let mut packet = Packet::empty();
        loop {
            match self.encoder.receive_packet(&mut packet) {
                Ok(()) => {}
                Err(ffmpeg::Error::Other { errno: EAGAIN }) | Err(ffmpeg::Error::Eof) => return Ok(()),
                Err(e) => return Err(ff(&self.path, "cannot encode frame")(e)),
            }
            packet.set_stream(0);
            // One frame per packet. Set in the encoder time base *before* rescaling: with
            // duration 0 the MP4's average frame rate comes out wrong (~30.5 for 30 fps in PyAV).
            packet.set_duration(1);
            packet.rescale_ts(self.encoder_tb, self.stream_tb);
            packet.set_position(-1);
            packet.write_interleaved(&mut self.octx).map_err(ff(&self.path, "cannot write packet"))?;
            self.packets += 1;
        }
    }
}

/// `avcodec_open2` with an options dictionary, failing on options the encoder left unused
/// (`ffmpeg-next`'s `open_with` drops them silently).
/// SVT-AV1 (Debian's 1.4 and later releases up to 2026) keeps process-global state, a CPU
/// topology pointer and shared tables, that one encoder's set-up writes and another's teardown
/// frees without synchronisation; concurrent instances then crash now and then (a memset
/// through a null pointer, seen here once under load; syntalos issue 193, SVT-AV1 merge request
/// 2605). Opening and closing encoders is therefore serialised; encoding itself runs in
/// parallel.
static CODEC_LIFECYCLE: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn lifecycle_lock() -> std::sync::MutexGuard<'static, ()> {
    CODEC_LIFECYCLE.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// An opened codec context whose teardown takes [`CODEC_LIFECYCLE`].
struct Lifecycle<T>(Option<T>);

impl<T> std::ops::Deref for Lifecycle<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.0.as_ref().expect("present until drop")
    }
}

impl<T> std::ops::DerefMut for Lifecycle<T> {
    fn deref_mut(&mut self) -> &mut T {
        self.0.as_mut().expect("present until drop")
    }
}

impl<T> Drop for Lifecycle<T> {
    fn drop(&mut self) {
        let _guard = lifecycle_lock();
        drop(self.0.take());
    }
}

fn open_encoder(
    mut enc: encoder::video::Video,
    codec: ffmpeg::Codec,
    opts: Dictionary,
    path: &Path,
    name: &str,
    hint: &str,
) -> Result<encoder::video::Encoder, VideoError> {
    let guard = lifecycle_lock();
    let described: Vec<String> = opts.iter().map(|(k, v)| format!("{k}={v}")).collect();
    // SAFETY: `enc` owns a valid, unopened AVCodecContext and `codec` is an encoder; the
    // dictionary is handed to FFmpeg and taken back (with what it did not consume) right after.
    let (res, left) = unsafe {
        let mut raw = opts.disown();
        let res = ffmpeg::ffi::avcodec_open2(enc.as_mut_ptr(), codec.as_ptr(), &mut raw);
        (res, Dictionary::own(raw))
    };
    if res < 0 {
        drop(enc);
        drop(guard);
        return Err(ff(path, &format!("cannot open encoder {name} with {}{hint}", described.join(" ")))(
            ffmpeg::Error::from(res),
        ));
    }
    let unused: Vec<String> = left.iter().map(|(k, v)| format!("{k}={v}")).collect();
    if !unused.is_empty() {
        drop(enc);
        drop(guard);
        return Err(VideoError::invalid(
            path,
            format!("encoder {name} does not accept option(s) {}", unused.join(" ")),
        ));
    }
    Ok(encoder::video::Encoder(enc))
}
