//! Writing MCAP from any episode source (robomimic, RLDS, LeRobot), for viewing in Foxglove:
//! one ROS 2 recording (profile `ros2`, CDR messages, `ros2msg` schemas as rosbag2 writes
//! them, zstd chunks, a summary with statistics and indexes).
//!
//! * Output episodes are laid one after another on the time axis, from 0 ns: frame `t` of an
//!   episode is logged (and published) at `start_ns + round(t / fps * 1e9)`; the next episode
//!   starts 1 s after the last frame of the previous one.
//! * Camera features (raw images, encoded images, video frames) go to `/<key>` as
//!   `sensor_msgs/msg/CompressedImage`: encoded images pass through unchanged, raw uint8
//!   `H x W x C` frames and decoded video frames are encoded as JPEG (quality 90).
//! * Numeric features go to `/<key>` as `sensor_msgs/msg/JointState`, one joint per element
//!   (`<key>/0`, `<key>/1`, ...), the values as `position`.
//! * Text features go to `/<key>` as `std_msgs/msg/String`, on the first frame of an episode
//!   and whenever the text changes.
//! * A `scizor_episode` metadata record per output episode (source episode, frame range, time
//!   range) and one `scizor_dataset` record (source name, format, fps).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::WriteOptions;
use rayon::prelude::*;
use scizor_episode::write_plan::WritePlan;
use scizor_episode::{Column, DType, DriverError, NumericColumn, Segment, Sink, SinkOptions, SinkReport, Source};

/// The gap between two output episodes on the time axis.
pub const EPISODE_GAP_NS: u64 = 1_000_000_000;
/// JPEG quality for frames this sink encodes.
pub const JPEG_QUALITY: u8 = 90;
/// Video frames decoded (and images encoded) per block, which bounds memory per camera.
const BLOCK: usize = 64;

const SEPARATOR: &str = "================================================================================";

fn with_header_deps(main: &str) -> String {
    format!(
        "{main}\n{SEPARATOR}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\n{SEPARATOR}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    )
}

pub const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";
pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";
pub const STRING: &str = "std_msgs/msg/String";

/// The full `ros2msg` text of a schema this sink writes, dependent types included.
pub fn schema_text(name: &str) -> String {
    match name {
        COMPRESSED_IMAGE => with_header_deps("std_msgs/Header header\nstring format\nuint8[] data\n"),
        JOINT_STATE => with_header_deps(
            "std_msgs/Header header\n\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        ),
        _ => "string data\n".to_string(),
    }
}

// ---------------------------------------------------------------------------------------------
// CDR encoding (classic CDR / XCDR1 little-endian, as cdr.rs reads it)

/// A little-endian classic CDR message: the `00 01 00 00` encapsulation header, then the
/// fields, each primitive aligned to its size relative to the first byte after the header.
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    pub fn new() -> Self {
        CdrWriter { buf: vec![0, 1, 0, 0] }
    }

    fn align(&mut self, n: usize) {
        while (self.buf.len() - 4) % n != 0 {
            self.buf.push(0);
        }
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Length including the NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    pub fn bytes_seq(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }

    /// The count, then each element aligned to 8 (nothing to align for an empty sequence).
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for x in v {
            self.f64(*x);
        }
    }

    pub fn string_seq(&mut self, v: &[String]) {
        self.u32(v.len() as u32);
        for s in v {
            self.string(s);
        }
    }

    /// `std_msgs/Header` with the stamp from nanoseconds.
    pub fn header(&mut self, stamp_ns: u64, frame_id: &str) -> Result<(), String> {
        let sec = i32::try_from(stamp_ns / 1_000_000_000)
            .map_err(|_| format!("time {stamp_ns} ns does not fit a builtin_interfaces/Time"))?;
        self.i32(sec);
        self.u32((stamp_ns % 1_000_000_000) as u32);
        self.string(frame_id);
        Ok(())
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }
}

pub fn encode_compressed_image(stamp_ns: u64, frame_id: &str, format: &str, data: &[u8]) -> Result<Vec<u8>, String> {
    let mut w = CdrWriter::new();
    w.header(stamp_ns, frame_id)?;
    w.string(format);
    w.bytes_seq(data);
    Ok(w.into_bytes())
}

pub fn encode_joint_state(
    stamp_ns: u64,
    frame_id: &str,
    names: &[String],
    position: &[f64],
) -> Result<Vec<u8>, String> {
    let mut w = CdrWriter::new();
    w.header(stamp_ns, frame_id)?;
    w.string_seq(names);
    w.f64_seq(position);
    w.f64_seq(&[]);
    w.f64_seq(&[]);
    Ok(w.into_bytes())
}

pub fn encode_string(text: &str) -> Vec<u8> {
    let mut w = CdrWriter::new();
    w.string(text);
    w.into_bytes()
}

// ---------------------------------------------------------------------------------------------
// Images

/// Encodes one uint8 `H x W x C` (or `H x W`) frame as JPEG; an alpha channel is dropped.
pub fn encode_jpeg(pixels: &[u8], shape: &[usize]) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let (h, w, c) = match shape {
        [h, w, c] => (*h, *w, *c),
        [h, w] => (*h, *w, 1),
        _ => return Err(format!("an image needs H x W x C, this one is {shape:?}")),
    };
    if pixels.len() != h * w * c {
        return Err(format!("a {h}x{w}x{c} frame needs {} bytes, it has {}", h * w * c, pixels.len()));
    }
    let (pixels, color) = match c {
        1 => (std::borrow::Cow::Borrowed(pixels), image::ExtendedColorType::L8),
        3 => (std::borrow::Cow::Borrowed(pixels), image::ExtendedColorType::Rgb8),
        2 | 4 => {
            let keep = c - 1;
            let stripped: Vec<u8> = pixels.chunks_exact(c).flat_map(|p| p[..keep].iter().copied()).collect();
            (
                std::borrow::Cow::Owned(stripped),
                if keep == 1 { image::ExtendedColorType::L8 } else { image::ExtendedColorType::Rgb8 },
            )
        }
        _ => return Err(format!("{c} channels: only 1 to 4 encode as images")),
    };
    let (w32, h32) = (u32::try_from(w).map_err(|_| "image too wide")?, u32::try_from(h).map_err(|_| "image too tall")?);
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY)
        .write_image(&pixels, w32, h32, color)
        .map_err(|e| format!("cannot encode JPEG: {e}"))?;
    Ok(out)
}

/// The CompressedImage `format` for an encoded image column's format name.
fn image_format(format: &str) -> String {
    match format.to_ascii_lowercase().as_str() {
        "jpg" | "jpeg" | "image/jpeg" => "jpeg".into(),
        "png" | "image/png" => "png".into(),
        other => other.to_string(),
    }
}

// ---------------------------------------------------------------------------------------------
// The sink

/// What a feature becomes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Image,
    Joints,
    Text,
}

struct Channel {
    id: u16,
    kind: Kind,
    sequence: u32,
    /// JointState joint names, fixed by the first episode.
    names: Vec<String>,
}

pub struct ExportSink {
    target: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    /// What the source's features are (the shared write plan): a numeric feature the source
    /// calls a camera is sent as images.
    plan: WritePlan,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, Channel>,
    next_start_ns: u64,
    metadata: Vec<Metadata>,
    dataset: BTreeMap<String, String>,
    report: SinkReport,
}

impl ExportSink {
    pub fn create(path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Self, DriverError> {
        let file = File::create(path).map_err(|e| DriverError::new(path, format!("cannot create: {e}")))?;
        let writer = WriteOptions::new()
            .profile("ros2")
            .library(format!("scizor-convert {}", env!("CARGO_PKG_VERSION")))
            .use_chunks(true)
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(WriteOptions::DEFAULT_CHUNK_SIZE))
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|e| DriverError::new(path, format!("cannot start writing MCAP: {e}")))?;
        let info = source.info();
        let mut dataset = BTreeMap::new();
        dataset.insert("name".to_string(), info.name.clone());
        dataset.insert("format".to_string(), info.format.clone());
        dataset.insert("source".to_string(), info.path.display().to_string());
        if let Some(fps) = info.fps {
            dataset.insert("fps".to_string(), fps.to_string());
        }
        if let Some(settings) = &options.run_settings {
            dataset.insert("run_settings".to_string(), settings.clone());
        }
        Ok(ExportSink {
            target: path.to_path_buf(),
            writer: Some(writer),
            plan: WritePlan::new(info, options),
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            next_start_ns: 0,
            metadata: Vec::new(),
            dataset,
            report: SinkReport::default(),
        })
    }

    fn kind_of(&self, key: &str, column: &Column) -> Kind {
        match column {
            Column::EncodedImages { .. } | Column::VideoFrames { .. } => Kind::Image,
            Column::Text(_) => Kind::Text,
            Column::Numeric(_) => match self.plan.features.iter().find(|f| f.source_key == key) {
                Some(feature) if feature.is_camera() => Kind::Image,
                _ => Kind::Joints,
            },
        }
    }

    /// The channel of `key`, made (with its schema) on first use.
    fn channel(&mut self, key: &str, kind: Kind, width: usize) -> Result<&mut Channel, DriverError> {
        if !self.channels.contains_key(key) {
            let schema = match kind {
                Kind::Image => COMPRESSED_IMAGE,
                Kind::Joints => JOINT_STATE,
                Kind::Text => STRING,
            };
            let target = self.target.clone();
            let writer = self.writer.as_mut().ok_or_else(|| DriverError::new(&target, "the MCAP writer is closed"))?;
            let schema_id = match self.schemas.get(schema) {
                Some(id) => *id,
                None => {
                    let id = writer
                        .add_schema(schema, "ros2msg", schema_text(schema).as_bytes())
                        .map_err(|e| DriverError::new(&target, format!("schema {schema}: {e}")))?;
                    self.schemas.insert(schema, id);
                    id
                }
            };
            let topic = if key.starts_with('/') { key.to_string() } else { format!("/{key}") };
            let id = writer
                .add_channel(schema_id, &topic, "cdr", &BTreeMap::new())
                .map_err(|e| DriverError::new(&target, format!("channel {topic}: {e}")))?;
            let names = (0..width).map(|j| format!("{key}/{j}")).collect();
            self.channels.insert(key.to_string(), Channel { id, kind, sequence: 0, names });
        }
        let channel = self.channels.get_mut(key).expect("inserted above");
        if channel.kind != kind {
            return Err(DriverError::new(
                &self.target,
                format!("feature changes kind between episodes ({:?} then {kind:?})", channel.kind),
            )
            .key(key));
        }
        Ok(channel)
    }

    fn write_message(&mut self, key: &str, log_time: u64, data: &[u8]) -> Result<(), DriverError> {
        let channel = self.channels.get_mut(key).expect("channel made before its messages");
        let header =
            MessageHeader { channel_id: channel.id, sequence: channel.sequence, log_time, publish_time: log_time };
        channel.sequence = channel.sequence.wrapping_add(1);
        let writer = self.writer.as_mut().ok_or_else(|| DriverError::new(&self.target, "the MCAP writer is closed"))?;
        writer
            .write_to_known_channel(&header, data)
            .map_err(|e| DriverError::new(&self.target, format!("message at {log_time} ns: {e}")))
    }
}

/// One column's messages for a block of frames, already CDR-encoded (None: nothing to send).
type Block = Vec<Option<Vec<u8>>>;

impl Sink for ExportSink {
    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        let info = source.info();
        let file = info.path.clone();
        let episode = source.read_episode(segment.source_index)?;
        let at = |m: String| DriverError::new(&file, m).episode(segment.source_key.clone());
        let fps = info.fps.or(episode.fps).ok_or_else(|| {
            at("no fps: neither the dataset nor the episode gives a control frequency, which MCAP log times need"
                .into())
        })?;
        if !(fps.is_finite() && fps > 0.0) {
            return Err(at(format!("fps {fps} cannot place frames on a time axis")));
        }
        self.dataset.entry("fps".to_string()).or_insert_with(|| fps.to_string());
        let (start, end) = (segment.start, segment.end);
        let start_ns = self.next_start_ns;
        let time = |t: usize| -> u64 { start_ns + (t as f64 / fps * 1e9).round() as u64 };
        let index = self.report.episodes;

        // Columns in a fixed order, each checked and given a channel.
        let mut columns: Vec<(&String, &Column, Kind)> = Vec::new();
        for (key, column) in &episode.steps {
            if column.len() < end {
                return Err(
                    at(format!("the column has {} steps, the segment needs {end}", column.len())).key(key.clone())
                );
            }
            let kind = self.kind_of(key, column);
            let width = match column {
                Column::Numeric(c) if kind == Kind::Joints => c.step_shape.iter().product(),
                _ => 0,
            };
            if let (Kind::Image, Column::Numeric(c)) = (kind, column) {
                if c.dtype != DType::U8 {
                    return Err(at(format!("a raw image must be uint8, this one is {:?}", c.dtype)).key(key.clone()));
                }
            }
            let channel = self.channel(key, kind, width).map_err(|e| e.episode(segment.source_key.clone()))?;
            if kind == Kind::Joints && channel.names.len() != width {
                return Err(at(format!("{width} values per step, earlier episodes had {}", channel.names.len()))
                    .key(key.clone()));
            }
            columns.push((key, column, kind));
        }

        let mut last_text: BTreeMap<&str, &str> = BTreeMap::new();
        let mut block_start = start;
        while block_start < end {
            let block_end = (block_start + BLOCK).min(end);
            // Encode every column's messages for the block (images in parallel) ...
            let mut encoded: Vec<Block> = Vec::with_capacity(columns.len());
            for (key, column, kind) in &columns {
                let frames = block_start..block_end;
                let stamp = |t: usize| time(t - start);
                let key_error = |m: String| at(m).key(key.to_string());
                let block: Block = match (column, kind) {
                    (Column::EncodedImages { format, frames: payloads }, _) => {
                        let format = image_format(format);
                        frames
                            .map(|t| encode_compressed_image(stamp(t), key, &format, &payloads[t]).map(Some))
                            .collect::<Result<_, _>>()
                            .map_err(key_error)?
                    }
                    (Column::VideoFrames { file: video, timestamps }, _) => {
                        let (shape, pixels) = scizor_video::decode_rgb(video, &timestamps[block_start..block_end])
                            .map_err(|e| key_error(format!("cannot decode {}: {e}", video.display())))?;
                        let frame_bytes: usize = shape.iter().product();
                        if frame_bytes == 0 || pixels.len() != frame_bytes * (block_end - block_start) {
                            return Err(key_error(format!(
                                "{} gave {} bytes of {shape:?} frames for {} timestamps",
                                video.display(),
                                pixels.len(),
                                block_end - block_start
                            )));
                        }
                        pixels
                            .par_chunks(frame_bytes)
                            .enumerate()
                            .map(|(i, frame)| {
                                let jpeg = encode_jpeg(frame, &shape)?;
                                encode_compressed_image(stamp(block_start + i), key, "jpeg", &jpeg).map(Some)
                            })
                            .collect::<Result<_, String>>()
                            .map_err(|m| key_error(format!("frame: {m}")))?
                    }
                    (Column::Numeric(c), Kind::Image) => frames
                        .into_par_iter()
                        .map(|t| {
                            let pixels = c.step(t).ok_or_else(|| format!("no step {t}"))?;
                            let jpeg = encode_jpeg(pixels, &c.step_shape).map_err(|m| format!("frame {t}: {m}"))?;
                            encode_compressed_image(stamp(t), key, "jpeg", &jpeg).map(Some)
                        })
                        .collect::<Result<_, String>>()
                        .map_err(key_error)?,
                    (Column::Numeric(c), _) => {
                        let names = &self.channels[key.as_str()].names;
                        frames
                            .map(|t| {
                                let values = step_f64(c, t).ok_or_else(|| format!("no step {t}"))?;
                                encode_joint_state(stamp(t), key, names, &values).map(Some)
                            })
                            .collect::<Result<_, String>>()
                            .map_err(key_error)?
                    }
                    (Column::Text(texts), _) => frames
                        .map(|t| {
                            let text = texts[t].as_str();
                            if last_text.get(key.as_str()) == Some(&text) {
                                None
                            } else {
                                last_text.insert(key.as_str(), text);
                                Some(encode_string(text))
                            }
                        })
                        .collect(),
                };
                encoded.push(block);
            }
            // ... then write them frame by frame, in log-time order.
            for i in 0..block_end - block_start {
                let log_time = time(block_start + i - start);
                for ((key, _, _), block) in columns.iter().zip(&encoded) {
                    if let Some(data) = &block[i] {
                        self.write_message(key, log_time, data)
                            .map_err(|e| e.episode(segment.source_key.clone()).key(key.to_string()))?;
                    }
                }
            }
            block_start = block_end;
        }

        let end_ns = if segment.is_empty() { start_ns } else { time(segment.len() - 1) };
        self.next_start_ns = end_ns + EPISODE_GAP_NS;
        let key = format!("episode_{index}");
        let mut record = BTreeMap::new();
        record.insert("index".to_string(), index.to_string());
        record.insert("key".to_string(), key.clone());
        record.insert("source_episode".to_string(), segment.source_key.clone());
        record.insert("source_start".to_string(), start.to_string());
        record.insert("source_end".to_string(), end.to_string());
        record.insert("start_ns".to_string(), start_ns.to_string());
        record.insert("end_ns".to_string(), end_ns.to_string());
        record.insert("frames".to_string(), segment.len().to_string());
        self.metadata.push(Metadata { name: "scizor_episode".into(), metadata: record });
        self.report.episodes += 1;
        self.report.steps += segment.len();
        Ok(key)
    }

    fn finish(mut self: Box<Self>) -> Result<SinkReport, DriverError> {
        let target = self.target.clone();
        let mut writer = self.writer.take().ok_or_else(|| DriverError::new(&target, "the MCAP writer is closed"))?;
        let error = |what: &str, e: mcap::McapError| DriverError::new(&target, format!("{what}: {e}"));
        self.dataset.insert("episodes".to_string(), self.report.episodes.to_string());
        writer
            .write_metadata(&Metadata { name: "scizor_dataset".into(), metadata: std::mem::take(&mut self.dataset) })
            .map_err(|e| error("metadata scizor_dataset", e))?;
        for record in &self.metadata {
            writer.write_metadata(record).map_err(|e| error("metadata scizor_episode", e))?;
        }
        writer.finish().map_err(|e| error("cannot finish", e))?;
        let mut out = writer.into_inner();
        out.flush().map_err(|e| DriverError::new(&target, format!("cannot write: {e}")))?;
        out.into_inner()
            .map_err(|e| DriverError::new(&target, format!("cannot write: {}", e.error())))?
            .sync_all()
            .map_err(|e| DriverError::new(&target, format!("cannot write: {e}")))?;
        Ok(self.report)
    }
}

/// One step of a numeric column widened to f64.
fn step_f64(column: &NumericColumn, t: usize) -> Option<Vec<f64>> {
    let bytes = column.step(t)?;
    Some(NumericColumn::new(column.dtype, column.step_shape.clone(), bytes.to_vec()).to_f64())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cdr::{decode_compressed_image, decode_joint_state, ChannelDecoder, Value};

    fn decoder(name: &str) -> ChannelDecoder {
        ChannelDecoder::new("cdr", name, "ros2msg", schema_text(name).as_bytes()).unwrap()
    }

    #[test]
    fn joint_state_round_trips_through_our_decoder() {
        let names: Vec<String> = vec!["actions/0".into(), "actions/1".into(), "actions/2".into()];
        let bytes = encode_joint_state(3_000_000_123, "actions", &names, &[0.5, -1.25, 3.0]).unwrap();
        let typed = decode_joint_state(&bytes).unwrap();
        assert_eq!(typed.header.stamp.sec, 3);
        assert_eq!(typed.header.stamp.nanosec, 123);
        assert_eq!(typed.header.frame_id, "actions");
        assert_eq!(typed.name, names);
        assert_eq!(typed.position, vec![0.5, -1.25, 3.0]);
        assert!(typed.velocity.is_empty() && typed.effort.is_empty());
        let (value, end) = decoder(JOINT_STATE).decode_with_end(&bytes).unwrap();
        assert_eq!(end, bytes.len());
        assert_eq!(value.path("position").and_then(Value::as_f64_slice), Some(&[0.5, -1.25, 3.0][..]));
        assert_eq!(value.path("header.frame_id").and_then(Value::as_str), Some("actions"));
        assert_eq!(value.path("velocity").and_then(Value::array_len), Some(0));
    }

    #[test]
    fn odd_name_lengths_keep_the_f64_alignment() {
        // a 1-character frame id and a 2-joint name list put position off an 8-byte boundary
        let names: Vec<String> = vec!["x/0".into(), "x/1".into()];
        let bytes = encode_joint_state(0, "x", &names, &[1.0, 2.0]).unwrap();
        assert_eq!(decode_joint_state(&bytes).unwrap().position, vec![1.0, 2.0]);
        let value = decoder(JOINT_STATE).decode(&bytes).unwrap();
        assert_eq!(value.path("position").and_then(Value::as_f64_slice), Some(&[1.0, 2.0][..]));
    }

    #[test]
    fn compressed_image_and_string_round_trip() {
        let pixels: Vec<u8> = (0..8 * 6 * 3).map(|i| (i * 7 % 256) as u8).collect();
        let jpeg = encode_jpeg(&pixels, &[8, 6, 3]).unwrap();
        assert_eq!(&jpeg[..2], &[0xff, 0xd8]);
        let bytes = encode_compressed_image(1_500_000_000, "obs/agentview_image", "jpeg", &jpeg).unwrap();
        let typed = decode_compressed_image(&bytes).unwrap();
        assert_eq!(typed.format, "jpeg");
        assert_eq!(typed.data, &jpeg[..]);
        assert_eq!(typed.header.stamp.sec, 1);
        assert_eq!(typed.header.stamp.nanosec, 500_000_000);
        let value = decoder(COMPRESSED_IMAGE).decode(&bytes).unwrap();
        assert_eq!(value.path("data").and_then(Value::as_bytes), Some(&jpeg[..]));
        let text = encode_string("pick up the can");
        assert_eq!(
            decoder(STRING).decode(&text).unwrap().path("data").and_then(Value::as_str),
            Some("pick up the can")
        );
    }

    #[test]
    fn bad_images_are_errors() {
        assert!(encode_jpeg(&[0; 10], &[2, 2, 3]).is_err());
        assert!(encode_jpeg(&[0; 10], &[10]).is_err());
        assert!(encode_jpeg(&[0; 20], &[2, 2, 5]).is_err());
        assert_eq!(&encode_jpeg(&[9; 16], &[2, 2, 4]).unwrap()[..2], &[0xff, 0xd8]);
    }
}
