//! Frame lookup by timestamp, following lerobot's PyAV rule (reference §10): seek to the keyframe
//! at or before the first query, decode forward, pick the frame with the nearest pts, and fail if
//! it is `tolerance_s` or more away.

use std::path::Path;

use ffmpeg::codec::threading;
use ffmpeg::error::EAGAIN;
use ffmpeg::format::Pixel;
use ffmpeg::software::scaling;
use ffmpeg::{frame, Packet, Rational};
use ffmpeg_next as ffmpeg;

use crate::error::ff;
use crate::{open_video, seconds, Scaler, VideoError};

/// One decoded frame as RGB24, rows top to bottom, `width * 3` bytes a row, no padding.
/// `pts_s` is the frame's presentation time (pts × time base), as PyAV's `frame.time`.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbFrame {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
    pub pts_s: f64,
}

/// When the next query lies this far past the last decoded frame, seeking is cheaper than
/// decoding the gap (lerobot's `g=2` files have a keyframe every 2 frames).
const SEEK_AHEAD_S: f64 = 2.0;

/// Decode the frames of `path` nearest to `timestamps` (seconds), one per query, in query order.
///
/// Queries may be unsorted or repeated; they are sorted internally so the file is decoded once,
/// forward, re-seeking only when a query is more than [`SEEK_AHEAD_S`] past the decode position.
/// A query whose nearest frame is `tolerance_s` or more away is an error naming file and
/// timestamp (lerobot's `FrameTimestampError`; lerobot's default tolerance is `1e-4`).
pub fn decode_at(path: &Path, timestamps: &[f64], tolerance_s: f64) -> Result<Vec<RgbFrame>, VideoError> {
    let mut found: Vec<Option<RgbFrame>> = vec![None; timestamps.len()];
    decode_each(path, timestamps, tolerance_s, |i, f| {
        found[i] = Some(f.clone());
        Ok(())
    })?;
    found
        .into_iter()
        .map(|f| f.ok_or_else(|| VideoError::invalid(path, "internal error: query left unanswered")))
        .collect()
}

/// [`decode_at`] as a stream: `each(i, frame)` is called once for every query `i` (in the file's
/// order, not the queries'), with the frame borrowed, so a caller that shrinks or encodes frames
/// holds one decoded frame at a time instead of a whole episode at full size.
pub fn decode_each(
    path: &Path,
    timestamps: &[f64],
    tolerance_s: f64,
    mut each: impl FnMut(usize, &RgbFrame) -> Result<(), VideoError>,
) -> Result<(), VideoError> {
    crate::init();
    if let Some(t) = timestamps.iter().find(|t| !t.is_finite()) {
        return Err(VideoError::invalid(path, format!("timestamp {t} is not finite")));
    }
    if tolerance_s.is_nan() || tolerance_s <= 0.0 {
        return Err(VideoError::invalid(path, format!("tolerance {tolerance_s} s must be positive")));
    }
    if timestamps.is_empty() {
        return Ok(());
    }
    let mut order: Vec<usize> = (0..timestamps.len()).collect();
    order.sort_by(|&a, &b| timestamps[a].total_cmp(&timestamps[b]));
    // Distinct sorted queries, and for each the original queries it answers.
    let mut unique: Vec<f64> = Vec::new();
    let mut owners: Vec<Vec<usize>> = Vec::new();
    for &i in &order {
        if unique.last() != Some(&timestamps[i]) {
            unique.push(timestamps[i]);
            owners.push(Vec::new());
        }
        owners.last_mut().expect("pushed above").push(i);
    }
    decode_sorted(path, &unique, tolerance_s, |u, f| owners[u].iter().try_for_each(|&i| each(i, f)))
}

/// The engine behind [`decode_at`] and `trim_reencode`: `queries` must be sorted, distinct and
/// finite; `sink(i, frame)` is called once per query, in order, so callers can stream frames
/// instead of holding them all.
pub(crate) fn decode_sorted(
    path: &Path,
    queries: &[f64],
    tolerance_s: f64,
    mut sink: impl FnMut(usize, &RgbFrame) -> Result<(), VideoError>,
) -> Result<(), VideoError> {
    if queries.is_empty() {
        return Ok(());
    }
    let mut reader = Reader::open(path)?;
    let mut out = Emitter { path, tolerance_s, rgb: ToRgb::default(), last: None };
    let mut qi = 0;
    // The last decoded frame before the current one: the nearest frame is either it or the first
    // frame at or after the query.
    let mut prev: Option<(f64, frame::Video)> = None;
    let mut seeked_for = 0;
    reader.seek_before(queries[0])?;
    while qi < queries.len() {
        if let Some((p, _)) = &prev {
            // Once per query, so a long GOP that lands us back behind `prev` cannot loop.
            if queries[qi] - p > SEEK_AHEAD_S && seeked_for != qi {
                reader.seek_before(queries[qi])?;
                prev = None;
                seeked_for = qi;
            }
        }
        let Some(frame) = reader.next_frame()? else {
            break;
        };
        let t = reader.pts_s(&frame)?;
        while qi < queries.len() && t >= queries[qi] {
            let q = queries[qi];
            // Ties go to the earlier frame, like numpy's argmin over the loaded frames.
            match &prev {
                Some((p, f)) if q - p <= t - q => out.emit(qi, q, *p, f, &mut sink)?,
                _ => out.emit(qi, q, t, &frame, &mut sink)?,
            }
            qi += 1;
        }
        prev = Some((t, frame));
    }
    // Queries past the last frame: the last frame is the nearest.
    for (i, &q) in queries.iter().enumerate().skip(qi) {
        match &prev {
            Some((p, f)) => out.emit(i, q, *p, f, &mut sink)?,
            None => {
                return Err(VideoError::Timestamp {
                    path: path.to_path_buf(),
                    timestamp_s: q,
                    nearest_s: None,
                    tolerance_s,
                })
            }
        }
    }
    Ok(())
}

/// Tolerance check, RGB conversion, and reuse of the last conversion when consecutive queries
/// pick the same frame.
struct Emitter<'a> {
    path: &'a Path,
    tolerance_s: f64,
    rgb: ToRgb,
    last: Option<RgbFrame>,
}

impl Emitter<'_> {
    fn emit(
        &mut self,
        i: usize,
        query: f64,
        pts_s: f64,
        frame: &frame::Video,
        sink: &mut impl FnMut(usize, &RgbFrame) -> Result<(), VideoError>,
    ) -> Result<(), VideoError> {
        if (query - pts_s).abs() >= self.tolerance_s {
            return Err(VideoError::Timestamp {
                path: self.path.to_path_buf(),
                timestamp_s: query,
                nearest_s: Some(pts_s),
                tolerance_s: self.tolerance_s,
            });
        }
        if self.last.as_ref().map(|l| l.pts_s) != Some(pts_s) {
            self.last = Some(self.rgb.convert(self.path, frame, pts_s)?);
        }
        match &self.last {
            Some(rgb) => sink(i, rgb),
            None => Err(VideoError::invalid(self.path, "internal error: no converted frame")),
        }
    }
}

/// yuv → RGB24 through swscale (what PyAV's `to_ndarray(format="rgb24")` does), rebuilt if the
/// stream changes format or size mid-file.
#[derive(Default)]
pub(crate) struct ToRgb {
    state: Option<(Pixel, u32, u32, Scaler, frame::Video)>,
}

impl ToRgb {
    pub(crate) fn convert(&mut self, path: &Path, src: &frame::Video, pts_s: f64) -> Result<RgbFrame, VideoError> {
        let (fmt, w, h) = (src.format(), src.width(), src.height());
        if w == 0 || h == 0 {
            return Err(VideoError::invalid(path, "decoded an empty frame"));
        }
        if !matches!(&self.state, Some((f, sw, sh, _, _)) if (*f, *sw, *sh) == (fmt, w, h)) {
            let ctx = scaling::Context::get(fmt, w, h, Pixel::RGB24, w, h, scaling::Flags::BILINEAR)
                .map_err(ff(path, "cannot convert frames to RGB"))?;
            self.state = Some((fmt, w, h, Scaler(ctx), crate::allocated_frame(path, Pixel::RGB24, w, h)?));
        }
        let Some((_, _, _, scaler, out)) = &mut self.state else {
            return Err(VideoError::invalid(path, "internal error: no scaler"));
        };
        scaler.0.run(src, out).map_err(ff(path, "cannot convert frame to RGB"))?;
        let (row, stride) = (w as usize * 3, out.stride(0));
        let plane = out.data(0);
        let mut data = Vec::with_capacity(row * h as usize);
        for y in 0..h as usize {
            data.extend_from_slice(&plane[y * stride..y * stride + row]);
        }
        Ok(RgbFrame { width: w, height: h, data, pts_s })
    }
}

/// A demuxer plus decoder over one video stream, yielding frames in presentation order.
struct Reader<'p> {
    path: &'p Path,
    ictx: ffmpeg::format::context::Input,
    index: usize,
    tb: Rational,
    decoder: ffmpeg::decoder::Video,
    demux_done: bool,
    /// A frame decoded while checking where a seek landed, handed out next.
    pending: Option<frame::Video>,
}

impl<'p> Reader<'p> {
    fn open(path: &'p Path) -> Result<Self, VideoError> {
        let (ictx, index) = open_video(path)?;
        let stream = ictx.stream(index).ok_or_else(|| VideoError::invalid(path, "video stream vanished"))?;
        let tb = stream.time_base();
        if tb.numerator() <= 0 || tb.denominator() <= 0 {
            return Err(VideoError::invalid(path, "video stream has no time base"));
        }
        let mut ctx = ffmpeg::codec::context::Context::from_parameters(stream.parameters())
            .map_err(ff(path, "cannot read codec parameters"))?;
        // Count 0 lets FFmpeg pick the number of threads.
        ctx.set_threading(threading::Config { kind: threading::Type::Frame, count: 0, ..Default::default() });
        let decoder = ctx.decoder().video().map_err(ff(path, "cannot open video decoder"))?;
        Ok(Reader { path, ictx, index, tb, decoder, demux_done: false, pending: None })
    }

    fn pts_s(&self, frame: &frame::Video) -> Result<f64, VideoError> {
        frame
            .pts()
            .or(frame.timestamp())
            .map(|pts| seconds(pts, self.tb))
            .ok_or_else(|| VideoError::invalid(self.path, "decoded frame has no timestamp"))
    }

    /// Position the decoder so the next frame has pts <= `t` (or is the file's first frame).
    ///
    /// The container seeks by its index, which for B-frame streams can land on a keyframe whose
    /// pts is after `t`; then the frame nearest `t` may be in the GOP before, so step back
    /// (1 s, 2 s, 4 s, ...) until the first frame is at or before `t`.
    fn seek_before(&mut self, t: f64) -> Result<(), VideoError> {
        let mut back = 0.0;
        loop {
            let at_start = self.seek_to(t - back)?;
            if let Some(frame) = self.next_frame()? {
                let p = self.pts_s(&frame)?;
                self.pending = Some(frame);
                if p <= t {
                    return Ok(());
                }
            }
            if at_start {
                return Ok(());
            }
            back = if back == 0.0 { 1.0 } else { back * 2.0 };
        }
    }

    /// Seek to the keyframe at or before `t`; returns true when it went to the start instead
    /// (t <= 0, or no keyframe at or before t).
    fn seek_to(&mut self, t: f64) -> Result<bool, VideoError> {
        self.pending = None;
        // AV_TIME_BASE (µs) units, rounded down so a keyframe at t is still "at or before".
        let ts = (t * 1e6).floor() as i64;
        let landed = t > 0.0 && self.ictx.seek(ts, ..ts).is_ok();
        if !landed {
            self.ictx.seek(0, ..).map_err(ff(self.path, "cannot seek to start"))?;
        }
        self.decoder.flush();
        self.demux_done = false;
        Ok(!landed)
    }

    fn next_frame(&mut self) -> Result<Option<frame::Video>, VideoError> {
        if let Some(f) = self.pending.take() {
            return Ok(Some(f));
        }
        loop {
            let mut f = frame::Video::empty();
            match self.decoder.receive_frame(&mut f) {
                Ok(()) => return Ok(Some(f)),
                Err(ffmpeg::Error::Eof) => return Ok(None),
                Err(ffmpeg::Error::Other { errno: EAGAIN }) if !self.demux_done => {}
                Err(ffmpeg::Error::Other { errno: EAGAIN }) => return Ok(None),
                Err(e) => return Err(ff(self.path, "cannot decode video")(e)),
            }
            let mut packet = Packet::empty();
            match packet.read(&mut self.ictx) {
                Ok(()) if packet.stream() == self.index => {
                    self.decoder.send_packet(&packet).map_err(ff(self.path, "cannot decode video packet"))?
                }
                Ok(()) => {}
                Err(ffmpeg::Error::Eof) => {
                    self.demux_done = true;
                    self.decoder.send_eof().map_err(ff(self.path, "cannot flush video decoder"))?;
                }
                Err(e) => return Err(ff(self.path, "cannot read video packets")(e)),
            }
        }
    }
}
