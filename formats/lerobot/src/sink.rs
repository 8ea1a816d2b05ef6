//! Writing LeRobot v3.0 (default) or v2.1 from any Source.
//!
//! Each segment of the plan becomes one episode, so a cut inside an episode never leaves a
//! gap in `index`, `frame_index` or `timestamp` (reference §13). From a LeRobot source the
//! stored rows are sliced as they are (types and schema metadata kept) and video is reused:
//! in v3.0 an output episode points into the source MP4 by from/to timestamps, so no frame is
//! re-encoded; in v2.1 a whole episode gets its source MP4 (hard link or copy) and a cut one
//! an exact re-encode of its frames (a v2.x MP4 must hold exactly the episode's frames).
//! From other formats frames are encoded with lerobot's settings, episodes in parallel.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BooleanArray, Float32Array, Float64Array, Int64Array, ListArray, RecordBatch, StringArray,
};
use arrow::buffer::OffsetBuffer;
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use rayon::prelude::*;
use scizor_episode::{
    Column, DType, DriverError, Episode, FeatureKind, FrameRole, NumericColumn, Segment, Sink, SinkOptions, SinkReport,
    Source,
};
use scizor_video::{Encoder, EncoderSettings};
use serde_json::{json, Map, Value};

use crate::options::LeRobotWriteOptions;
use crate::data::{column_from_arrow, images_to_arrow, numeric_to_arrow, text_to_arrow};
use crate::meta::{self, fill_template, EpisodeMeta, TemplateValue, Version, DEFAULT_FEATURES};
use crate::source::LeRobotSource;
use crate::stats::{self, FeatureStats};

/// Provenance, per episode in the episode table and per frame as a declared feature.
pub const SOURCE_EPISODE: &str = "scizor_source_episode";
pub const SOURCE_START: &str = "scizor_source_start";
pub const SOURCE_END: &str = "scizor_source_end";
pub const IS_SAMPLE: &str = "scizor_is_sample";
/// lerobot's defaults (0.4.4 `utils.py`): files per chunk folder and file rollover sizes.
pub const CHUNKS_SIZE: usize = 1000;
pub const DATA_FILE_MB: u64 = 100;
pub const VIDEO_FILE_MB: u64 = 200;
const V3_DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
const V3_VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
const V2_DATA_PATH: &str = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet";
const V2_VIDEO_PATH: &str = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4";
const EPISODES_FILE: &str = "meta/episodes/chunk-000/file-000.parquet";

/// How one output feature is written.
#[derive(Clone, Debug)]
enum Storage {
    /// A Parquet column of numbers with this per-step shape (`[]` for a scalar).
    Numeric(DType, Vec<usize>),
    /// HF `Image()` PNG (or passed-through encoded) bytes per frame.
    Image,
    /// Frames in MP4 files.
    Video,
    Text,
}

#[derive(Clone, Debug)]
struct OutFeature {
    /// The LeRobot name (`observation.images.top`).
    name: String,
    /// The source's key (neutral for foreign sources, native for LeRobot sources).
    source_key: String,
    storage: Storage,
    /// The info.json entry.
    entry: Value,
}

/// One camera of one output episode: where its frames come from.
enum VideoPlan {
    /// v3.0 from LeRobot: frames stay in a source MP4, which is copied once.
    Reuse { source_file: PathBuf, relative: String, from: f64, chunk: i64, file: i64 },
    /// A whole per-episode MP4 appended (stream copy) to the current v3.0 file, or placed as
    /// the episode's own MP4 in v2.1; `start` is where the episode's frames begin in it.
    Append { mp4: PathBuf, start: f64, temporary: bool },
    /// Frames to encode from raw pixels.
    Encode { frames: FrameSource },
    /// Frames `[start, end)` of a source MP4 re-encoded from 0.
    Trim { source_file: PathBuf, start_frame: u64, end_frame: u64 },
}

enum FrameSource {
    Raw { data: Vec<u8>, height: usize, width: usize, channels: usize },
    Encoded(Vec<Vec<u8>>),
    Video { file: PathBuf, timestamps: Vec<f64> },
}

/// An output episode waiting for its videos (the part done in parallel).
struct Pending {
    meta: EpisodeMeta,
    batch: RecordBatch,
    videos: Vec<(String, VideoPlan)>,
    stats: BTreeMap<String, FeatureStats>,
    /// Visual stats to compute from the frames once decoded.
    visual_stats_needed: Vec<String>,
    provenance: Option<(String, usize, usize)>,
    frames: usize,
}

/// A finished per-episode video: the MP4 and its stats.
struct Encoded {
    mp4: PathBuf,
    start: f64,
    temporary: bool,
    stats: Option<FeatureStats>,
}

struct DataFile {
    writer: ArrowWriter<File>,
    path: PathBuf,
    chunk: i64,
    file: i64,
}

/// The v3.0 MP4 being assembled for one camera: per-episode inputs concatenated at rollover.
#[derive(Default)]
struct VideoFile {
    chunk: i64,
    file: i64,
    inputs: Vec<PathBuf>,
    temporaries: Vec<PathBuf>,
    duration: f64,
    bytes: u64,
}

pub struct LeRobotSink {
    root: PathBuf,
    version: Version,
    options: SinkOptions,
    fps: u32,
    features: Vec<OutFeature>,
    /// The source's info.json, the base of ours when the source is LeRobot.
    base_info: Option<Map<String, Value>>,
    encoder: EncoderSettings,
    schema: Option<Arc<Schema>>,
    queue: Vec<Pending>,
    queue_limit: usize,
    tasks: Vec<String>,
    episodes: Vec<EpisodeMeta>,
    next_index: i64,
    data: Option<DataFile>,
    data_counter: (i64, i64),
    videos: BTreeMap<String, VideoFile>,
    video_counter: BTreeMap<String, (i64, i64)>,
    reused: BTreeMap<PathBuf, String>,
    video_info: BTreeMap<String, Value>,
    staging: PathBuf,
    report: SinkReport,
    episode_stats: Vec<BTreeMap<String, FeatureStats>>,
}

fn io_error(path: &Path, what: &str, e: impl std::fmt::Display) -> DriverError {
    DriverError::new(path, format!("{what}: {e}"))
}

impl LeRobotSink {
    pub fn create(path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<LeRobotSink, DriverError> {
        let own: LeRobotWriteOptions = options.format.get();
        let version = match own.lerobot_version.as_deref() {
            None | Some("v3.0") | Some("3.0") | Some("v3") => Version::V30,
            Some("v2.1") | Some("2.1") => Version::V21,
            Some(other) => {
                return Err(DriverError::new(
                    path,
                    format!("LeRobot version {other:?} is not written; choose v3.0 or v2.1"),
                ))
            }
        };
        let images_as_video = match own.images.as_deref() {
            None | Some("video") => true,
            Some("image") => false,
            Some(other) => return Err(DriverError::new(path, format!("--images {other:?}: choose video or image"))),
        };
        let encoder = match &own.vcodec {
            Some(codec) => EncoderSettings::for_codec(codec),
            None => EncoderSettings::default(),
        };
        let lerobot = source.as_any().downcast_ref::<LeRobotSource>();
        let fps = match lerobot {
            Some(s) => s.info.fps,
            None => {
                let fps = source.info().fps.ok_or_else(|| {
                    DriverError::new(
                        &source.info().path,
                        "the source has no control frequency; LeRobot needs an integral fps",
                    )
                })?;
                if fps.fract() != 0.0 || fps <= 0.0 {
                    return Err(DriverError::new(
                        &source.info().path,
                        format!("fps {fps} is not a positive whole number, which LeRobot requires"),
                    ));
                }
                fps as u32
            }
        };
        let features = match lerobot {
            Some(s) => native_features(s, options),
            None => foreign_features(source, images_as_video)?,
        };
        fs::create_dir_all(path).map_err(|e| io_error(path, "cannot create the output folder", e))?;
        let staging = path.join(".scizor-staging");
        fs::create_dir_all(&staging).map_err(|e| io_error(&staging, "cannot create", e))?;
        Ok(LeRobotSink {
            root: path.to_path_buf(),
            version,
            options: options.clone(),
            fps,
            features,
            base_info: lerobot.map(|s| s.info.raw.clone()),
            encoder,
            schema: None,
            queue: Vec::new(),
            queue_limit: (rayon::current_num_threads() * 2).max(2),
            tasks: Vec::new(),
            episodes: Vec::new(),
            next_index: 0,
            data: None,
            data_counter: (0, 0),
            videos: BTreeMap::new(),
            video_counter: BTreeMap::new(),
            reused: BTreeMap::new(),
            video_info: BTreeMap::new(),
            staging,
            report: SinkReport::default(),
            episode_stats: Vec::new(),
        })
    }

    fn task_index(&mut self, task: &str) -> i64 {
        match self.tasks.iter().position(|t| t == task) {
            Some(i) => i as i64,
            None => {
                self.tasks.push(task.to_string());
                (self.tasks.len() - 1) as i64
            }
        }
    }

    /// Reads a segment, builds its rows and plans its videos; nothing is encoded yet.
    fn prepare(&mut self, source: &dyn Source, segment: &Segment) -> Result<Pending, DriverError> {
        let episode_index = (self.episodes.len() + self.queue.len()) as i64;
        let (a, b) = (segment.start, segment.end);
        let n = b - a;
        if n == 0 {
            return Err(DriverError::new(&self.root, "an empty segment cannot be a LeRobot episode")
                .episode(segment.source_key.clone()));
        }
        let from_index = self.next_index;
        self.next_index += n as i64;
        let provenance = self.options.record_provenance.then(|| (segment.source_key.clone(), a, b));
        let mut meta = EpisodeMeta {
            episode_index,
            tasks: Vec::new(),
            length: n,
            data_chunk: 0,
            data_file: 0,
            from_index,
            to_index: from_index + n as i64,
            videos: BTreeMap::new(),
            stats: BTreeMap::new(),
            extra: Map::new(),
        };
        let mut columns: Vec<(Field, ArrayRef)> = Vec::new();
        let mut videos = Vec::new();
        let mut stats_map = BTreeMap::new();
        let mut visual_stats_needed = Vec::new();
        let timestamps: Vec<f64>;
        let task_indices: Vec<i64>;
        if let Some(src) = source.as_any().downcast_ref::<LeRobotSource>() {
            let rows = src.episode_rows(segment.source_index)?.slice(a, n);
            let src_meta = src.episode_meta(segment.source_index).clone();
            let ts_src: Vec<f64> =
                match column_from_arrow(rows.column_by_name("timestamp").map(|c| c.as_ref()).ok_or_else(|| {
                    DriverError::new(src.root(), "no timestamp column").episode(segment.source_key.clone())
                })?) {
                    Ok(Column::Numeric(c)) => c.to_f64(),
                    _ => {
                        return Err(DriverError::new(src.root(), "timestamp is not numeric")
                            .episode(segment.source_key.clone()))
                    }
                };
            // Every output episode starts at time 0: its video is either the source MP4 (v3.0
            // spans, v2.1 segments that start at source frame 0) or an exact re-encode.
            timestamps = ts_src.iter().map(|t| t - ts_src[0]).collect();
            let src_tasks: Vec<i64> = match rows.column_by_name("task_index").map(|c| column_from_arrow(c.as_ref())) {
                Some(Ok(Column::Numeric(c))) => c.to_f64().into_iter().map(|v| v as i64).collect(),
                _ => vec![0; n],
            };
            let mut remapped = Vec::with_capacity(n);
            for t in src_tasks {
                let text = src.tasks.get(&t).cloned().ok_or_else(|| {
                    DriverError::new(src.root(), format!("task_index {t} is not in the task table"))
                        .episode(segment.source_key.clone())
                })?;
                remapped.push(self.task_index(&text));
            }
            task_indices = remapped;
            let whole = segment.is_whole_episode();
            for feature in self.features.clone() {
                match &feature.storage {
                    Storage::Video => {
                        let plan = self.plan_native_video(src, &src_meta, &feature.name, &ts_src, a, b)?;
                        videos.push((feature.name.clone(), plan));
                        if !whole {
                            // A cut segment's visual stats are its own: lerobot's frame sample of
                            // the segment, decoded from the source video.
                            let feature_stats = segment_visual_stats(src, &src_meta, &feature.name, &ts_src)?;
                            stats_map.insert(feature.name.clone(), feature_stats);
                        } else if let Some(s) = src_meta.stats.get(&feature.name) {
                            stats_map.insert(feature.name.clone(), s.clone());
                        }
                    }
                    _ => {
                        let Some(col) = rows.column_by_name(&feature.source_key) else {
                            return Err(DriverError::new(src.root(), "column missing from the data file")
                                .episode(segment.source_key.clone())
                                .key(feature.source_key.clone()));
                        };
                        let field = rows.schema().field_with_name(&feature.source_key).unwrap().clone();
                        columns.push((field, col.clone()));
                        if whole {
                            if let Some(s) = src_meta.stats.get(&feature.name) {
                                stats_map.insert(feature.name.clone(), s.clone());
                                continue;
                            }
                        }
                        if let Ok(Column::Numeric(c)) = column_from_arrow(col.as_ref()) {
                            stats_map.insert(feature.name.clone(), column_stats(&c));
                        } else if matches!(feature.storage, Storage::Image) {
                            if let Some(s) = src_meta.stats.get(&feature.name) {
                                stats_map.insert(feature.name.clone(), s.clone());
                            }
                        }
                    }
                }
            }
            if whole {
                self.report.episodes_copied_whole += 1;
            }
        } else {
            let episode = source.read_episode(segment.source_index)?;
            if episode.len < b {
                return Err(DriverError::new(
                    &source.info().path,
                    format!("segment ends at {b} but the episode has {} steps", episode.len),
                )
                .episode(segment.source_key.clone()));
            }
            timestamps = (0..n).map(|t| t as f64 / self.fps as f64).collect();
            let task = language(&episode, a).or(self.options.language_instruction.clone()).unwrap_or_default();
            let t = self.task_index(&task);
            task_indices = vec![t; n];
            for feature in self.features.clone() {
                let Some(column) = episode.steps.get(&feature.source_key) else {
                    return Err(DriverError::new(&source.info().path, "feature missing from this episode")
                        .episode(segment.source_key.clone())
                        .key(feature.source_key.clone()));
                };
                let fail = |m: String| {
                    DriverError::new(&source.info().path, m)
                        .episode(segment.source_key.clone())
                        .key(feature.source_key.clone())
                };
                match (&feature.storage, column) {
                    (Storage::Numeric(dtype, shape), Column::Numeric(c)) => {
                        let mut part = c.slice(a, b);
                        if part.dtype != *dtype || &part.step_shape != shape {
                            return Err(fail(format!(
                                "{} {:?} here, {} {:?} in the first episode",
                                part.dtype.numpy_name(),
                                part.step_shape,
                                dtype.numpy_name(),
                                shape
                            )));
                        }
                        stats_map.insert(feature.name.clone(), column_stats(&part));
                        // LeRobot's shape [1] is a scalar column (HF `Value`), not a list of one.
                        if part.step_shape == [1] {
                            part.step_shape.clear();
                        }
                        let array = numeric_to_arrow(&part);
                        columns.push((Field::new(&feature.name, array.data_type().clone(), true), array));
                    }
                    (Storage::Text, Column::Text(t)) => {
                        let array = text_to_arrow(&t[a..b]);
                        columns.push((Field::new(&feature.name, DataType::Utf8, true), array));
                    }
                    (Storage::Image, Column::EncodedImages { frames, .. }) => {
                        let array = images_to_arrow(&frames[a..b]);
                        columns.push((Field::new(&feature.name, array.data_type().clone(), true), array));
                        stats_map.insert(feature.name.clone(), encoded_image_stats(&frames[a..b]).map_err(fail)?);
                    }
                    (Storage::Image, Column::Numeric(c)) => {
                        let (h, w, ch) = hwc(c).ok_or_else(|| fail("not an H x W x C uint8 image".into()))?;
                        let frames = (a..b)
                            .map(|t| encode_png(c.step(t).unwrap(), w, h, ch))
                            .collect::<Result<Vec<_>, _>>()
                            .map_err(fail)?;
                        let array = images_to_arrow(&frames);
                        columns.push((Field::new(&feature.name, array.data_type().clone(), true), array));
                        let sampled: Vec<&[u8]> =
                            stats::image_sample_indices(n).into_iter().map(|i| c.step(a + i).unwrap()).collect();
                        stats_map.insert(feature.name.clone(), stats::image_stats(&sampled, h, w, ch));
                    }
                    (Storage::Video, Column::Numeric(c)) => {
                        let (h, w, ch) = hwc(c).ok_or_else(|| fail("not an H x W x C uint8 image".into()))?;
                        let data = c.slice(a, b).data;
                        videos.push((
                            feature.name.clone(),
                            VideoPlan::Encode { frames: FrameSource::Raw { data, height: h, width: w, channels: ch } },
                        ));
                        visual_stats_needed.push(feature.name.clone());
                    }
                    (Storage::Video, Column::EncodedImages { frames, .. }) => {
                        videos.push((
                            feature.name.clone(),
                            VideoPlan::Encode { frames: FrameSource::Encoded(frames[a..b].to_vec()) },
                        ));
                        visual_stats_needed.push(feature.name.clone());
                    }
                    (Storage::Video, Column::VideoFrames { file, timestamps }) => {
                        let frames = FrameSource::Video { file: file.clone(), timestamps: timestamps[a..b].to_vec() };
                        videos.push((feature.name.clone(), VideoPlan::Encode { frames }));
                        visual_stats_needed.push(feature.name.clone());
                    }
                    (_, other) => {
                        return Err(fail(format!("a {} column cannot be written as declared", column_kind(other))))
                    }
                }
            }
        }
        // The five default columns, then provenance.
        let ts32: Vec<f32> = timestamps.iter().map(|&t| t as f32).collect();
        let frame_index: Vec<i64> = (0..n as i64).collect();
        let index: Vec<i64> = (from_index..from_index + n as i64).collect();
        let defaults: [(&str, ArrayRef); 5] = [
            ("timestamp", Arc::new(Float32Array::from(ts32.clone()))),
            ("frame_index", Arc::new(Int64Array::from(frame_index.clone()))),
            ("episode_index", Arc::new(Int64Array::from(vec![episode_index; n]))),
            ("index", Arc::new(Int64Array::from(index.clone()))),
            ("task_index", Arc::new(Int64Array::from(task_indices.clone()))),
        ];
        for (name, array) in defaults {
            let values: Vec<f64> = match name {
                "timestamp" => ts32.iter().map(|&v| v as f64).collect(),
                "frame_index" => frame_index.iter().map(|&v| v as f64).collect(),
                "episode_index" => vec![episode_index as f64; n],
                "index" => index.iter().map(|&v| v as f64).collect(),
                _ => task_indices.iter().map(|&v| v as f64).collect(),
            };
            let feature_stats = if name == "timestamp" {
                stats::numeric_stats_f32(&ts32, &[1])
            } else {
                stats::numeric_stats(&values, &[1])
            };
            stats_map.insert(name.to_string(), feature_stats);
            columns.push((Field::new(name, array.data_type().clone(), true), array));
        }
        if provenance.is_some() {
            let mask: Vec<bool> = segment.roles.iter().map(|r| *r == FrameRole::Sample).collect();
            let values: Vec<f64> = mask.iter().map(|&m| m as u8 as f64).collect();
            stats_map.insert(IS_SAMPLE.to_string(), stats::numeric_stats(&values, &[1]));
            columns.push((Field::new(IS_SAMPLE, DataType::Boolean, true), Arc::new(BooleanArray::from(mask))));
        }
        let mut tasks_here: Vec<String> = Vec::new();
        for t in &task_indices {
            let text = &self.tasks[*t as usize];
            if !tasks_here.contains(text) {
                tasks_here.push(text.clone());
            }
        }
        meta.tasks = tasks_here;
        let schema = match &self.schema {
            Some(s) => s.clone(),
            None => {
                let mut metadata: std::collections::HashMap<String, String> = std::collections::HashMap::new();
                if let Some(src) = source.as_any().downcast_ref::<LeRobotSource>() {
                    // The source's schema metadata (huggingface or pandas) describes the same
                    // columns with the same types, so it stays.
                    if let Ok(rows) = src.episode_rows(segment.source_index) {
                        metadata = rows.schema().metadata().iter().map(|(k, v)| (k.clone(), v.clone())).collect();
                    }
                }
                if !metadata.contains_key("huggingface") && !metadata.contains_key("pandas") {
                    metadata.insert("huggingface".to_string(), hf_metadata(&columns, &self.features).to_string());
                }
                let schema = Arc::new(Schema::new_with_metadata(
                    columns.iter().map(|(f, _)| f.clone()).collect::<Vec<_>>(),
                    metadata,
                ));
                self.schema = Some(schema.clone());
                schema
            }
        };
        let batch = RecordBatch::try_new(schema, columns.into_iter().map(|(_, a)| a).collect()).map_err(|e| {
            DriverError::new(&self.root, format!("episode columns differ from the first episode's: {e}"))
                .episode(segment.source_key.clone())
        })?;
        Ok(Pending { meta, batch, videos, stats: stats_map, visual_stats_needed, provenance, frames: n })
    }

    fn plan_native_video(
        &mut self,
        src: &LeRobotSource,
        src_meta: &EpisodeMeta,
        key: &str,
        ts_src: &[f64],
        a: usize,
        b: usize,
    ) -> Result<VideoPlan, DriverError> {
        let file = src.video_file(src_meta, key)?;
        if !file.is_file() {
            return Err(DriverError::new(&file, "missing video file")
                .episode(src_meta.episode_index.to_string())
                .key(key.to_string()));
        }
        let fps = self.fps as f64;
        let src_from = match src.info.version {
            Version::V30 => src_meta.videos.get(key).map(|s| s.from_timestamp).unwrap_or(0.0),
            _ => 0.0,
        };
        // The stored float32 time of the first kept frame; canonical data has it at a / fps,
        // which is used exactly so later edits by lerobot (round(from * fps)) land on frames.
        let stored = ts_src.first().copied().unwrap_or(0.0);
        let exact = a as f64 / fps;
        let first = if (stored - exact).abs() < 1e-4 { exact } else { stored };
        Ok(match (self.version, src.info.version) {
            (Version::V30, Version::V30) => {
                let span = &src_meta.videos[key];
                let relative =
                    file.strip_prefix(src.root()).map(|p| p.to_string_lossy().into_owned()).unwrap_or_default();
                VideoPlan::Reuse {
                    source_file: file,
                    relative,
                    from: src_from + first,
                    chunk: span.chunk_index,
                    file: span.file_index,
                }
            }
            (Version::V30, _) => VideoPlan::Append { mp4: file, start: first, temporary: false },
            (Version::V21, Version::V30) => {
                let start_frame = ((src_from + first) * fps).round() as u64;
                VideoPlan::Trim { source_file: file, start_frame, end_frame: start_frame + ts_src.len() as u64 }
            }
            (Version::V21, _) if a > 0 || src_meta.length != b - a => {
                let start_frame = (first * fps).round() as u64;
                VideoPlan::Trim { source_file: file, start_frame, end_frame: start_frame + ts_src.len() as u64 }
            }
            (Version::V21, _) => VideoPlan::Append { mp4: file, start: 0.0, temporary: false },
            (Version::V20, _) => unreachable!("v2.0 is never written"),
        })
    }

    /// Encodes the queued episodes' videos in parallel, then writes them all in order.
    fn drain(&mut self) -> Result<(), DriverError> {
        if self.queue.is_empty() {
            return Ok(());
        }
        let queue = std::mem::take(&mut self.queue);
        let fps = self.fps;
        let staging = self.staging.clone();
        let settings = self.encoder.clone();
        let jobs: Vec<(usize, usize)> =
            queue.iter().enumerate().flat_map(|(i, p)| (0..p.videos.len()).map(move |v| (i, v))).collect();
        let encoded: Vec<Result<Option<Encoded>, DriverError>> = jobs
            .par_iter()
            .map(|&(i, v)| {
                let pending = &queue[i];
                let (key, plan) = &pending.videos[v];
                let wants_stats = pending.visual_stats_needed.contains(key);
                let out = staging.join(format!("{}-{}.mp4", pending.meta.episode_index, v));
                run_video_plan(plan, &out, fps, &settings, wants_stats)
                    .map_err(|e| e.episode(pending.meta.episode_index.to_string()).key(key.clone()))
            })
            .collect();
        let mut encoded = encoded.into_iter();
        for mut pending in queue {
            let mut results = Vec::new();
            for _ in 0..pending.videos.len() {
                results.push(encoded.next().unwrap()?);
            }
            let plans = std::mem::take(&mut pending.videos);
            for ((key, plan), result) in plans.into_iter().zip(results) {
                self.place_video(&mut pending, &key, plan, result)?;
            }
            self.write_rows(pending)?;
        }
        Ok(())
    }

    fn place_video(
        &mut self,
        pending: &mut Pending,
        key: &str,
        plan: VideoPlan,
        result: Option<Encoded>,
    ) -> Result<(), DriverError> {
        let episode_index = pending.meta.episode_index;
        let n = pending.frames as f64 / self.fps as f64;
        if let Some(enc) = &result {
            if let Some(s) = &enc.stats {
                pending.stats.insert(key.to_string(), s.clone());
            }
        }
        match (self.version, plan, result) {
            (_, VideoPlan::Reuse { source_file, relative, from, chunk, file }, _) => {
                if !self.reused.contains_key(&source_file) {
                    let target = self.root.join(&relative);
                    link_or_copy(&source_file, &target)?;
                    self.reused.insert(source_file.clone(), relative.clone());
                    self.note_video_info(key, &target)?;
                }
                pending.meta.videos.insert(
                    key.to_string(),
                    meta::VideoSpan {
                        chunk_index: chunk,
                        file_index: file,
                        from_timestamp: from,
                        to_timestamp: from + n,
                    },
                );
                // Keep our own new files from colliding with reused ones.
                let counter = self.video_counter.entry(key.to_string()).or_insert((0, 0));
                if (chunk, file) >= *counter {
                    *counter = next_file(chunk, file);
                }
            }
            (Version::V30, VideoPlan::Append { mp4, start, temporary }, None) => {
                self.append_v3(pending, key, &mp4, start, temporary, n)?;
            }
            (Version::V30, _, Some(enc)) => {
                self.append_v3(pending, key, &enc.mp4, enc.start, enc.temporary, n)?;
            }
            (_, VideoPlan::Append { mp4, .. }, None) => {
                let target = self.v2_video_path(episode_index, key)?;
                link_or_copy(&mp4, &target)?;
                self.note_video_info(key, &target)?;
            }
            (_, _, Some(enc)) => {
                let target = self.v2_video_path(episode_index, key)?;
                if let Some(dir) = target.parent() {
                    fs::create_dir_all(dir).map_err(|e| io_error(dir, "cannot create", e))?;
                }
                fs::rename(&enc.mp4, &target).map_err(|e| io_error(&target, "cannot move the encoded video", e))?;
                self.note_video_info(key, &target)?;
            }
            (_, _, None) => unreachable!("every encode plan yields a file"),
        }
        Ok(())
    }

    fn append_v3(
        &mut self,
        pending: &mut Pending,
        key: &str,
        mp4: &Path,
        start: f64,
        temporary: bool,
        duration: f64,
    ) -> Result<(), DriverError> {
        let size = fs::metadata(mp4).map(|m| m.len()).unwrap_or(0);
        let limit = VIDEO_FILE_MB * 1024 * 1024;
        let needs_new = match self.videos.get(key) {
            Some(f) => !f.inputs.is_empty() && f.bytes + size > limit && !f.inputs.iter().any(|p| p == mp4),
            None => true,
        };
        if needs_new {
            if self.videos.contains_key(key) {
                self.close_video(key)?;
            }
            let (chunk, file) = *self.video_counter.entry(key.to_string()).or_insert((0, 0));
            self.video_counter.insert(key.to_string(), next_file(chunk, file));
            self.videos.insert(key.to_string(), VideoFile { chunk, file, ..Default::default() });
        }
        let fps = self.fps as f64;
        let current = self.videos.get_mut(key).unwrap();
        // Several segments of one source episode share its appended MP4.
        let offset = match current.inputs.iter().position(|p| p == mp4) {
            Some(_) if current.inputs.last().is_some_and(|p| p == mp4) => {
                current.duration - last_input_duration(mp4, fps)?
            }
            _ => {
                let d = last_input_duration(mp4, fps)?;
                let offset = current.duration;
                current.inputs.push(mp4.to_path_buf());
                if temporary {
                    current.temporaries.push(mp4.to_path_buf());
                }
                current.duration += d;
                current.bytes += size;
                offset
            }
        };
        let from = offset + start;
        pending.meta.videos.insert(
            key.to_string(),
            meta::VideoSpan {
                chunk_index: current.chunk,
                file_index: current.file,
                from_timestamp: from,
                to_timestamp: from + duration,
            },
        );
        Ok(())
    }

    fn close_video(&mut self, key: &str) -> Result<(), DriverError> {
        let Some(file) = self.videos.remove(key) else { return Ok(()) };
        if file.inputs.is_empty() {
            return Ok(());
        }
        let relative = fill_template(
            V3_VIDEO_PATH,
            &[
                ("video_key", TemplateValue::Text(key.into())),
                ("chunk_index", TemplateValue::Int(file.chunk)),
                ("file_index", TemplateValue::Int(file.file)),
            ],
        )
        .map_err(|e| DriverError::new(&self.root, e))?;
        let target = self.root.join(relative);
        if let Some(dir) = target.parent() {
            fs::create_dir_all(dir).map_err(|e| io_error(dir, "cannot create", e))?;
        }
        if file.inputs.len() == 1 && file.temporaries.len() == 1 {
            fs::rename(&file.inputs[0], &target).map_err(|e| io_error(&target, "cannot move the encoded video", e))?;
        } else {
            let starts = scizor_video::concat_copy(&file.inputs, &target)
                .map_err(|e| DriverError::new(&target, e.to_string()))?;
            let expected = file.duration - last_input_duration(file.inputs.last().unwrap(), self.fps as f64)?;
            if starts.last().is_some_and(|s| (s - expected).abs() > 0.5 / self.fps as f64) {
                return Err(DriverError::new(
                    &target,
                    format!(
                        "concatenation placed the last input at {:.4} s, expected {expected:.4} s",
                        starts.last().unwrap()
                    ),
                ));
            }
            for t in &file.temporaries {
                let _ = fs::remove_file(t);
            }
        }
        self.note_video_info(key, &target)
    }

    fn note_video_info(&mut self, key: &str, file: &Path) -> Result<(), DriverError> {
        if self.video_info.contains_key(key) {
            return Ok(());
        }
        let s = scizor_video::probe(file).map_err(|e| DriverError::new(file, e.to_string()).key(key.to_string()))?;
        let fps = if s.fps_den != 0 { s.fps_num as f64 / s.fps_den as f64 } else { self.fps as f64 };
        let fps_value = if fps.fract() == 0.0 { json!(fps as i64) } else { json!(fps) };
        self.video_info.insert(
            key.to_string(),
            json!({
                "video.height": s.height,
                "video.width": s.width,
                "video.codec": s.codec,
                "video.pix_fmt": s.pix_fmt,
                "video.is_depth_map": false,
                "video.fps": fps_value,
                "video.channels": 3,
                "has_audio": s.has_audio,
            }),
        );
        Ok(())
    }

    fn v2_video_path(&self, episode_index: i64, key: &str) -> Result<PathBuf, DriverError> {
        fill_template(
            V2_VIDEO_PATH,
            &[
                ("episode_chunk", TemplateValue::Int(episode_index / CHUNKS_SIZE as i64)),
                ("video_key", TemplateValue::Text(key.into())),
                ("episode_index", TemplateValue::Int(episode_index)),
            ],
        )
        .map(|p| self.root.join(p))
        .map_err(|e| DriverError::new(&self.root, e))
    }

    fn write_rows(&mut self, mut pending: Pending) -> Result<(), DriverError> {
        let props =
            || WriterProperties::builder().set_compression(Compression::SNAPPY).set_dictionary_enabled(true).build();
        let schema = pending.batch.schema();
        let (path, chunk, file) = match self.version {
            Version::V30 => {
                let limit = DATA_FILE_MB * 1024 * 1024;
                if self
                    .data
                    .as_ref()
                    .is_some_and(|d| d.writer.bytes_written() as u64 + d.writer.in_progress_size() as u64 > limit)
                {
                    self.close_data()?;
                }
                if self.data.is_none() {
                    let (chunk, file) = self.data_counter;
                    self.data_counter = next_file(chunk, file);
                    let relative = fill_template(
                        V3_DATA_PATH,
                        &[("chunk_index", TemplateValue::Int(chunk)), ("file_index", TemplateValue::Int(file))],
                    )
                    .map_err(|e| DriverError::new(&self.root, e))?;
                    let path = self.root.join(relative);
                    let writer = new_writer(&path, schema.clone(), props())?;
                    self.data = Some(DataFile { writer, path, chunk, file });
                }
                let d = self.data.as_ref().unwrap();
                (d.path.clone(), d.chunk, d.file)
            }
            _ => {
                let i = pending.meta.episode_index;
                let relative = fill_template(
                    V2_DATA_PATH,
                    &[
                        ("episode_chunk", TemplateValue::Int(i / CHUNKS_SIZE as i64)),
                        ("episode_index", TemplateValue::Int(i)),
                    ],
                )
                .map_err(|e| DriverError::new(&self.root, e))?;
                let path = self.root.join(relative);
                self.data = Some(DataFile {
                    writer: new_writer(&path, schema.clone(), props())?,
                    path: path.clone(),
                    chunk: i / CHUNKS_SIZE as i64,
                    file: i,
                });
                (path, i / CHUNKS_SIZE as i64, i)
            }
        };
        let d = self.data.as_mut().unwrap();
        d.writer.write(&pending.batch).map_err(|e| io_error(&path, "cannot write rows", e))?;
        // One row group per episode, as lerobot writes, so a reader can skip to an episode.
        d.writer.flush().map_err(|e| io_error(&path, "cannot write rows", e))?;
        if self.version != Version::V30 {
            self.close_data()?;
        }
        pending.meta.data_chunk = chunk;
        pending.meta.data_file = file;
        if let Some((key, start, end)) = &pending.provenance {
            pending.meta.extra.insert(SOURCE_EPISODE.into(), json!(key));
            pending.meta.extra.insert(SOURCE_START.into(), json!(*start as i64));
            pending.meta.extra.insert(SOURCE_END.into(), json!(*end as i64));
        }
        pending.meta.stats = pending.stats.clone();
        self.report.episodes += 1;
        self.report.steps += pending.frames;
        self.episode_stats.push(pending.stats);
        self.episodes.push(pending.meta);
        Ok(())
    }

    fn close_data(&mut self) -> Result<(), DriverError> {
        if let Some(d) = self.data.take() {
            d.writer.close().map_err(|e| io_error(&d.path, "cannot finish the Parquet file", e))?;
        }
        Ok(())
    }

    fn write_meta(&mut self) -> Result<(), DriverError> {
        let total_frames: usize = self.episodes.iter().map(|e| e.length).sum();
        let mut info = self.base_info.clone().unwrap_or_default();
        let mut features = Map::new();
        for f in &self.features {
            let mut entry = f.entry.clone();
            if let Some(v) = self.video_info.get(&f.name) {
                if let Some(o) = entry.as_object_mut() {
                    o.remove("video_info");
                    o.insert("info".into(), v.clone());
                }
            }
            features.insert(f.name.clone(), entry);
        }
        let base_features = self.base_info.as_ref().and_then(|i| i.get("features")).and_then(Value::as_object).cloned();
        for name in DEFAULT_FEATURES {
            let entry = base_features.as_ref().and_then(|b| b.get(name).cloned()).unwrap_or_else(
                || json!({"dtype": if name == "timestamp" { "float32" } else { "int64" }, "shape": [1], "names": null}),
            );
            features.insert(name.to_string(), entry);
        }
        if self.options.record_provenance {
            features.insert(IS_SAMPLE.into(), json!({"dtype": "bool", "shape": [1], "names": null}));
        }
        let has_video = self.features.iter().any(|f| matches!(f.storage, Storage::Video));
        info.insert("codebase_version".into(), json!(self.version.as_str()));
        if !info.contains_key("robot_type") {
            info.insert("robot_type".into(), Value::Null);
        }
        info.insert("total_episodes".into(), json!(self.episodes.len()));
        info.insert("total_frames".into(), json!(total_frames));
        info.insert("total_tasks".into(), json!(self.tasks.len()));
        match self.version {
            Version::V30 => {
                info.remove("total_videos");
                info.remove("total_chunks");
                info.insert("chunks_size".into(), json!(CHUNKS_SIZE));
                info.entry("data_files_size_in_mb").or_insert(json!(DATA_FILE_MB));
                info.entry("video_files_size_in_mb").or_insert(json!(VIDEO_FILE_MB));
                info.insert("data_path".into(), json!(V3_DATA_PATH));
                info.insert("video_path".into(), if has_video { json!(V3_VIDEO_PATH) } else { Value::Null });
            }
            _ => {
                let cameras = self.features.iter().filter(|f| matches!(f.storage, Storage::Video)).count();
                info.remove("data_files_size_in_mb");
                info.remove("video_files_size_in_mb");
                info.insert("total_videos".into(), json!(cameras * self.episodes.len()));
                info.insert("total_chunks".into(), json!(self.episodes.len().div_ceil(CHUNKS_SIZE).max(1)));
                info.insert("chunks_size".into(), json!(CHUNKS_SIZE));
                info.insert("data_path".into(), json!(V2_DATA_PATH));
                info.insert("video_path".into(), if has_video { json!(V2_VIDEO_PATH) } else { Value::Null });
            }
        }
        info.insert("fps".into(), json!(self.fps));
        info.insert("splits".into(), json!({"train": format!("0:{}", self.episodes.len())}));
        info.insert("features".into(), Value::Object(features));
        // Reorder so the file reads like lerobot's: the known keys first, in its order.
        let order = [
            "codebase_version",
            "robot_type",
            "total_episodes",
            "total_frames",
            "total_tasks",
            "total_videos",
            "total_chunks",
            "chunks_size",
            "data_files_size_in_mb",
            "video_files_size_in_mb",
            "fps",
            "splits",
            "data_path",
            "video_path",
            "features",
        ];
        let mut ordered = Map::new();
        for k in order {
            if let Some(v) = info.remove(k) {
                ordered.insert(k.to_string(), v);
            }
        }
        ordered.extend(info);
        meta::write_json(&self.root.join(meta::INFO_FILE), &Value::Object(ordered))?;

        // Global stats: lerobot's aggregation over the episodes.
        let mut names: Vec<String> = Vec::new();
        for s in &self.episode_stats {
            for k in s.keys() {
                if !names.contains(k) {
                    names.push(k.clone());
                }
            }
        }
        let mut global = Map::new();
        for name in &names {
            let parts: Vec<FeatureStats> = self.episode_stats.iter().filter_map(|s| s.get(name).cloned()).collect();
            if !parts.is_empty() {
                global.insert(name.clone(), stats::aggregate(&parts).to_json());
            }
        }
        meta::write_json(&self.root.join(meta::STATS_JSON), &Value::Object(global))?;

        match self.version {
            Version::V30 => {
                self.write_tasks_parquet()?;
                self.write_episodes_parquet()?;
            }
            _ => self.write_jsonl_meta()?,
        }
        Ok(())
    }

    fn write_tasks_parquet(&self) -> Result<(), DriverError> {
        let path = self.root.join(meta::TASKS_PARQUET);
        // pandas' form of `DataFrame({"task_index": ...}, index=tasks)`: the index stored as
        // `__index_level_0__` and named in the pandas metadata, which lerobot 0.4.x,
        // lerobot >= 0.5 and Rerun all read.
        let pandas = json!({
            "index_columns": ["__index_level_0__"],
            "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
            "columns": [
                {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
                {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
            ],
            "creator": {"library": "scizor-convert", "version": env!("CARGO_PKG_VERSION")},
            "pandas_version": "2.2.3"
        });
        let schema = Arc::new(Schema::new_with_metadata(
            vec![
                Field::new("task_index", DataType::Int64, true),
                Field::new("__index_level_0__", DataType::Utf8, true),
            ],
            [("pandas".to_string(), pandas.to_string())]
                .into_iter()
                .collect::<std::collections::HashMap<String, String>>(),
        ));
        let batch = RecordBatch::try_new(
            schema.clone(),
            vec![
                Arc::new(Int64Array::from((0..self.tasks.len() as i64).collect::<Vec<_>>())),
                Arc::new(StringArray::from_iter_values(self.tasks.iter())),
            ],
        )
        .map_err(|e| DriverError::new(&path, e.to_string()))?;
        write_parquet(&path, &batch)
    }

    fn write_episodes_parquet(&self) -> Result<(), DriverError> {
        let path = self.root.join(EPISODES_FILE);
        let rows = &self.episodes;
        let mut fields = Vec::new();
        let mut arrays: Vec<ArrayRef> = Vec::new();
        let mut push = |name: &str, array: ArrayRef| {
            fields.push(Field::new(name, array.data_type().clone(), true));
            arrays.push(array);
        };
        let ints = |f: &dyn Fn(&EpisodeMeta) -> i64| -> ArrayRef {
            Arc::new(Int64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
        };
        push("episode_index", ints(&|e| e.episode_index));
        push("data/chunk_index", ints(&|e| e.data_chunk));
        push("data/file_index", ints(&|e| e.data_file));
        push("dataset_from_index", ints(&|e| e.from_index));
        push("dataset_to_index", ints(&|e| e.to_index));
        for f in self.features.iter().filter(|f| matches!(f.storage, Storage::Video)) {
            let k = &f.name;
            let span = |e: &EpisodeMeta| {
                e.videos.get(k).cloned().unwrap_or(meta::VideoSpan {
                    chunk_index: 0,
                    file_index: 0,
                    from_timestamp: 0.0,
                    to_timestamp: 0.0,
                })
            };
            push(&format!("videos/{k}/chunk_index"), ints(&|e| span(e).chunk_index));
            push(&format!("videos/{k}/file_index"), ints(&|e| span(e).file_index));
            push(
                &format!("videos/{k}/from_timestamp"),
                Arc::new(Float64Array::from(rows.iter().map(|e| span(e).from_timestamp).collect::<Vec<_>>())),
            );
            push(
                &format!("videos/{k}/to_timestamp"),
                Arc::new(Float64Array::from(rows.iter().map(|e| span(e).to_timestamp).collect::<Vec<_>>())),
            );
        }
        let tasks: Vec<Option<Vec<Option<String>>>> =
            rows.iter().map(|e| Some(e.tasks.iter().cloned().map(Some).collect())).collect();
        let mut tasks_builder = arrow::array::ListBuilder::new(arrow::array::StringBuilder::new());
        for t in tasks.into_iter().flatten() {
            for s in t {
                tasks_builder.values().append_option(s);
            }
            tasks_builder.append(true);
        }
        push("tasks", Arc::new(tasks_builder.finish()));
        push("length", ints(&|e| e.length as i64));
        // Stats columns, every feature that has stats, in lerobot's flattened form.
        let mut stat_features: Vec<String> = Vec::new();
        for e in rows {
            for k in e.stats.keys() {
                if !stat_features.contains(k) {
                    stat_features.push(k.clone());
                }
            }
        }
        for feature in &stat_features {
            let Some(template) = rows.iter().find_map(|e| e.stats.get(feature)) else { continue };
            for (stat, _, shape) in template.columns() {
                let values: Vec<Option<Vec<f64>>> = rows
                    .iter()
                    .map(|e| {
                        e.stats.get(feature).and_then(|s| s.columns().into_iter().find(|c| c.0 == stat).map(|c| c.1))
                    })
                    .collect();
                push(&format!("stats/{feature}/{stat}"), nested_list(&values, &shape, stat == "count"));
            }
        }
        push("meta/episodes/chunk_index", ints(&|_| 0));
        push("meta/episodes/file_index", ints(&|_| 0));
        if self.options.record_provenance {
            push(
                SOURCE_EPISODE,
                Arc::new(StringArray::from_iter_values(
                    rows.iter()
                        .map(|e| e.extra.get(SOURCE_EPISODE).and_then(Value::as_str).unwrap_or_default().to_string()),
                )),
            );
            push(SOURCE_START, ints(&|e| e.extra.get(SOURCE_START).and_then(Value::as_i64).unwrap_or(0)));
            push(SOURCE_END, ints(&|e| e.extra.get(SOURCE_END).and_then(Value::as_i64).unwrap_or(0)));
        }
        let schema = Arc::new(Schema::new(fields));
        let batch = RecordBatch::try_new(schema, arrays).map_err(|e| DriverError::new(&path, e.to_string()))?;
        write_parquet(&path, &batch)
    }

    fn write_jsonl_meta(&self) -> Result<(), DriverError> {
        let mut episodes = String::new();
        let mut stats_lines = String::new();
        for e in &self.episodes {
            let mut row = Map::new();
            row.insert("episode_index".into(), json!(e.episode_index));
            row.insert("tasks".into(), json!(e.tasks));
            row.insert("length".into(), json!(e.length));
            for (k, v) in &e.extra {
                row.insert(k.clone(), v.clone());
            }
            episodes.push_str(&Value::Object(row).to_string());
            episodes.push('\n');
            let stats: Map<String, Value> = e.stats.iter().map(|(k, s)| (k.clone(), s.to_json())).collect();
            stats_lines.push_str(&json!({"episode_index": e.episode_index, "stats": stats}).to_string());
            stats_lines.push('\n');
        }
        let tasks: String =
            self.tasks.iter().enumerate().map(|(i, t)| format!("{}\n", json!({"task_index": i, "task": t}))).collect();
        for (file, text) in
            [(meta::EPISODES_JSONL, episodes), (meta::EPISODES_STATS_JSONL, stats_lines), (meta::TASKS_JSONL, tasks)]
        {
            let path = self.root.join(file);
            fs::write(&path, text).map_err(|e| io_error(&path, "cannot write", e))?;
        }
        Ok(())
    }
}

/// Stats of a numeric column as lerobot computes them: float32 columns are reduced in
/// float32 (its files show the rounding of that), others in f64.
fn column_stats(c: &NumericColumn) -> FeatureStats {
    let shape = lerobot_shape(&c.step_shape);
    if c.dtype == DType::F32 {
        let values: Vec<f32> = c.data.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        stats::numeric_stats_f32(&values, &shape)
    } else {
        stats::numeric_stats(&c.to_f64(), &shape)
    }
}

fn next_file(chunk: i64, file: i64) -> (i64, i64) {
    if file + 1 >= CHUNKS_SIZE as i64 {
        (chunk + 1, 0)
    } else {
        (chunk, file + 1)
    }
}

/// Duration of a per-episode MP4 by frame count, the rule concatenation offsets follow.
fn last_input_duration(mp4: &Path, fps: f64) -> Result<f64, DriverError> {
    let s = scizor_video::probe(mp4).map_err(|e| DriverError::new(mp4, e.to_string()))?;
    Ok(s.frame_count as f64 / fps)
}

fn new_writer(path: &Path, schema: Arc<Schema>, props: WriterProperties) -> Result<ArrowWriter<File>, DriverError> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(|e| io_error(dir, "cannot create", e))?;
    }
    let file = File::create(path).map_err(|e| io_error(path, "cannot create", e))?;
    ArrowWriter::try_new(file, schema, Some(props)).map_err(|e| io_error(path, "cannot start the Parquet file", e))
}

fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<(), DriverError> {
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let mut writer = new_writer(path, batch.schema(), props)?;
    writer.write(batch).map_err(|e| io_error(path, "cannot write", e))?;
    writer.close().map_err(|e| io_error(path, "cannot finish", e))?;
    Ok(())
}

/// A column of per-row nested lists of f64 (or i64 for `count`) following `shape`.
fn nested_list(values: &[Option<Vec<f64>>], shape: &[usize], integer: bool) -> ArrayRef {
    let flat: Vec<f64> = values.iter().flat_map(|v| v.clone().unwrap_or_default()).collect();
    let mut array: ArrayRef = if integer {
        Arc::new(Int64Array::from(flat.iter().map(|&v| v as i64).collect::<Vec<_>>()))
    } else {
        Arc::new(Float64Array::from(flat))
    };
    let dims: Vec<usize> = if shape.is_empty() { vec![1] } else { shape.to_vec() };
    // Inner axes first; each level groups the one below into lists of its length.
    let mut count: usize = values.iter().map(|v| v.as_ref().map_or(0, |v| v.len())).sum();
    for (level, &dim) in dims.iter().enumerate().rev() {
        let groups = if level == 0 { values.len() } else { count / dim.max(1) };
        let lengths: Vec<usize> = if level == 0 {
            values
                .iter()
                .map(|v| v.as_ref().map_or(0, |v| v.len() / dims[1..].iter().product::<usize>().max(1)))
                .collect()
        } else {
            vec![dim; groups]
        };
        let field = Arc::new(Field::new("element", array.data_type().clone(), true));
        array = Arc::new(ListArray::new(field, OffsetBuffer::from_lengths(lengths), array, None));
        count = groups;
    }
    array
}

fn link_or_copy(from: &Path, to: &Path) -> Result<(), DriverError> {
    if let Some(dir) = to.parent() {
        fs::create_dir_all(dir).map_err(|e| io_error(dir, "cannot create", e))?;
    }
    if fs::hard_link(from, to).is_ok() {
        return Ok(());
    }
    fs::copy(from, to).map(|_| ()).map_err(|e| io_error(to, &format!("cannot copy {}", from.display()), e))
}

/// lerobot's image stats of one camera over a segment of a LeRobot source episode (rows with
/// timestamps `ts_src`): its sampled frames decoded from the source video at lerobot's times.
fn segment_visual_stats(
    src: &LeRobotSource,
    src_meta: &EpisodeMeta,
    key: &str,
    ts_src: &[f64],
) -> Result<FeatureStats, DriverError> {
    let file = src.video_file(src_meta, key)?;
    let from = match src.info.version {
        Version::V30 => src_meta.videos.get(key).map(|s| s.from_timestamp).unwrap_or(0.0),
        _ => 0.0,
    };
    let times: Vec<f64> = stats::image_sample_indices(ts_src.len()).into_iter().map(|i| from + ts_src[i]).collect();
    let frames = scizor_video::decode_at(&file, &times, 1e-4).map_err(|e| {
        DriverError::new(&file, e.to_string()).episode(src_meta.episode_index.to_string()).key(key.to_string())
    })?;
    let (height, width) = frames.first().map(|f| (f.height as usize, f.width as usize)).unwrap_or((0, 0));
    let refs: Vec<&[u8]> = frames.iter().map(|f| f.data.as_slice()).collect();
    Ok(stats::image_stats(&refs, height, width, 3))
}

/// Encodes or trims one camera of one episode; None when the plan needs no new file.
fn run_video_plan(
    plan: &VideoPlan,
    out: &Path,
    fps: u32,
    settings: &EncoderSettings,
    wants_stats: bool,
) -> Result<Option<Encoded>, DriverError> {
    let fail = |e: scizor_video::VideoError| DriverError::new(out, e.to_string());
    match plan {
        VideoPlan::Reuse { .. } | VideoPlan::Append { .. } => Ok(None),
        VideoPlan::Trim { source_file, start_frame, end_frame } => {
            scizor_video::trim_reencode(source_file, *start_frame, *end_frame, fps, out, settings).map_err(fail)?;
            Ok(Some(Encoded { mp4: out.to_path_buf(), start: 0.0, temporary: true, stats: None }))
        }
        VideoPlan::Encode { frames } => {
            let (n, height, width) = match frames {
                FrameSource::Raw { data, height, width, channels } => {
                    (data.len() / (height * width * channels).max(1), *height, *width)
                }
                FrameSource::Encoded(f) => {
                    let first = image::load_from_memory(f.first().map(|v| v.as_slice()).unwrap_or(&[]))
                        .map_err(|e| DriverError::new(out, format!("frame 0: {e}")))?;
                    (f.len(), first.height() as usize, first.width() as usize)
                }
                FrameSource::Video { file, timestamps } => {
                    let s = scizor_video::probe(file).map_err(fail)?;
                    (timestamps.len(), s.height as usize, s.width as usize)
                }
            };
            let sample = if wants_stats { stats::image_sample_indices(n) } else { Vec::new() };
            let mut sampled: Vec<Vec<u8>> = Vec::new();
            let mut encoder = Encoder::create(out, width as u32, height as u32, fps, settings).map_err(fail)?;
            let mut push = |t: usize, rgb: &[u8], encoder: &mut Encoder| -> Result<(), DriverError> {
                if sample.binary_search(&t).is_ok() {
                    sampled.push(rgb.to_vec());
                }
                encoder.push_rgb(rgb).map_err(fail)
            };
            match frames {
                FrameSource::Raw { data, height, width, channels } => {
                    let step = height * width * channels;
                    for t in 0..n {
                        let frame = &data[t * step..(t + 1) * step];
                        if *channels == 3 {
                            push(t, frame, &mut encoder)?;
                        } else {
                            let rgb = to_rgb(frame, *channels);
                            push(t, &rgb, &mut encoder)?;
                        }
                    }
                }
                FrameSource::Encoded(list) => {
                    for (t, bytes) in list.iter().enumerate() {
                        let img = image::load_from_memory(bytes)
                            .map_err(|e| DriverError::new(out, format!("frame {t}: {e}")))?
                            .to_rgb8();
                        if img.width() as usize != width || img.height() as usize != height {
                            return Err(DriverError::new(
                                out,
                                format!("frame {t} is {}x{}, frame 0 {width}x{height}", img.width(), img.height()),
                            ));
                        }
                        push(t, img.as_raw(), &mut encoder)?;
                    }
                }
                FrameSource::Video { file, timestamps } => {
                    let decoded = scizor_video::decode_at(file, timestamps, 1e-4).map_err(fail)?;
                    for (t, f) in decoded.iter().enumerate() {
                        push(t, &f.data, &mut encoder)?;
                    }
                }
            }
            encoder.finish().map_err(fail)?;
            let stats = wants_stats.then(|| {
                let refs: Vec<&[u8]> = sampled.iter().map(|v| v.as_slice()).collect();
                stats::image_stats(&refs, height, width, 3)
            });
            Ok(Some(Encoded { mp4: out.to_path_buf(), start: 0.0, temporary: true, stats }))
        }
    }
}

fn to_rgb(frame: &[u8], channels: usize) -> Vec<u8> {
    frame
        .chunks_exact(channels)
        .flat_map(|p| if channels == 1 { [p[0], p[0], p[0]] } else { [p[0], p[1], p[2]] })
        .collect()
}

fn hwc(c: &NumericColumn) -> Option<(usize, usize, usize)> {
    match (c.dtype, c.step_shape.as_slice()) {
        (DType::U8, [h, w, ch]) if [1, 3, 4].contains(ch) => Some((*h, *w, *ch)),
        _ => None,
    }
}

fn encode_png(pixels: &[u8], width: usize, height: usize, channels: usize) -> Result<Vec<u8>, String> {
    let color = match channels {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        4 => image::ExtendedColorType::Rgba8,
        c => return Err(format!("{c} channels")),
    };
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(pixels, width as u32, height as u32, color)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

use image::ImageEncoder;

fn encoded_image_stats(frames: &[Vec<u8>]) -> Result<FeatureStats, String> {
    let picks = stats::image_sample_indices(frames.len());
    let mut decoded = Vec::new();
    let (mut h, mut w) = (0, 0);
    for i in picks {
        let img = image::load_from_memory(&frames[i]).map_err(|e| format!("frame {i}: {e}"))?.to_rgb8();
        h = img.height() as usize;
        w = img.width() as usize;
        decoded.push(img.into_raw());
    }
    let refs: Vec<&[u8]> = decoded.iter().map(|v| v.as_slice()).collect();
    Ok(stats::image_stats(&refs, h, w, 3))
}

fn column_kind(c: &Column) -> &'static str {
    match c {
        Column::Numeric(_) => "numeric",
        Column::EncodedImages { .. } => "encoded image",
        Column::VideoFrames { .. } => "video",
        Column::Text(_) => "text",
    }
}

/// The task of an episode from its language column (the text at its first kept step).
fn language(episode: &Episode, at: usize) -> Option<String> {
    episode.steps.iter().find_map(|(k, c)| match c {
        Column::Text(t) if is_language_key(k) => t.get(at).cloned(),
        _ => None,
    })
}

fn is_language_key(key: &str) -> bool {
    let last = key.rsplit('/').next().unwrap_or(key);
    last.contains("lang") || last.contains("instruction") || last == "task"
}

/// A LeRobot shape: a per-step scalar is `[1]`.
fn lerobot_shape(shape: &[usize]) -> Vec<usize> {
    if shape.is_empty() {
        vec![1]
    } else {
        shape.to_vec()
    }
}

/// The LeRobot name of a neutral key: `obs/<x>` and `observation/<x>` become
/// `observation.<x>` (cameras `observation.images.<x>`), `actions` becomes `action`, other
/// levels are joined with dots.
pub fn lerobot_name(key: &str, camera: bool) -> String {
    let rest = key.strip_prefix("obs/").or_else(|| key.strip_prefix("observation/"));
    match (key, rest) {
        ("actions", _) | ("action", _) => "action".into(),
        // lerobot's names for what follows the action (pusht, aloha): `next.reward`, `next.done`.
        ("rewards", _) | ("reward", _) => "next.reward".into(),
        ("dones", _) | ("is_terminal", _) => "next.done".into(),
        (_, Some(rest)) => {
            let rest = rest.strip_prefix("images/").unwrap_or(rest).replace('/', ".");
            if camera {
                format!("observation.images.{rest}")
            } else {
                format!("observation.{rest}")
            }
        }
        _ => key.replace('/', "."),
    }
}

fn native_features(src: &LeRobotSource, options: &SinkOptions) -> Vec<OutFeature> {
    src.info
        .features
        .iter()
        .filter(|f| !f.is_default() && (f.name != IS_SAMPLE || !options.record_provenance))
        .map(|f| OutFeature {
            name: f.name.clone(),
            source_key: f.name.clone(),
            storage: match f.dtype.as_str() {
                "video" => Storage::Video,
                "image" => Storage::Image,
                "string" => Storage::Text,
                other => Storage::Numeric(crate::data::dtype_from_name(other).unwrap_or(DType::F32), f.shape.clone()),
            },
            entry: f.raw.clone(),
        })
        .collect()
}

fn foreign_features(source: &dyn Source, images_as_video: bool) -> Result<Vec<OutFeature>, DriverError> {
    let info = source.info();
    let mut out: Vec<OutFeature> = Vec::new();
    for f in &info.features {
        if is_language_key(&f.key) && f.kind == FeatureKind::Text {
            continue;
        }
        // RLDS bookkeeping flags are derivable from frame_index; next observations are the
        // observations one frame later, which LeRobot does not store twice.
        if ["is_first", "is_last"].contains(&f.key.as_str()) || f.key.starts_with("next_obs/") {
            continue;
        }
        let camera = matches!(f.kind, FeatureKind::RawImage | FeatureKind::EncodedImage | FeatureKind::Video);
        let name = lerobot_name(&f.key, camera);
        if out.iter().any(|o| o.name == name) || DEFAULT_FEATURES.contains(&name.as_str()) {
            return Err(DriverError::new(&info.path, format!("two features map to the LeRobot name {name:?}"))
                .key(f.key.clone()));
        }
        let (storage, entry) = match f.kind {
            FeatureKind::Numeric => {
                let dtype = f.dtype.ok_or_else(|| {
                    DriverError::new(&info.path, "numeric feature without a dtype").key(f.key.clone())
                })?;
                (
                    Storage::Numeric(dtype, f.step_shape.clone()),
                    json!({"dtype": dtype.numpy_name(), "shape": lerobot_shape(&f.step_shape), "names": null}),
                )
            }
            FeatureKind::RawImage | FeatureKind::EncodedImage | FeatureKind::Video => {
                let shape = if f.step_shape.len() == 3 { f.step_shape.clone() } else { Vec::new() };
                let kind = if images_as_video { "video" } else { "image" };
                (
                    if images_as_video { Storage::Video } else { Storage::Image },
                    json!({"dtype": kind, "shape": shape, "names": ["height", "width", "channels"]}),
                )
            }
            FeatureKind::Text => (Storage::Text, json!({"dtype": "string", "shape": [1], "names": null})),
        };
        out.push(OutFeature { name, source_key: f.key.clone(), storage, entry });
    }
    // Shapes of encoded cameras are known only from a frame; fill them from the first episode.
    if out.iter().any(|o| o.entry["shape"].as_array().is_some_and(|s| s.is_empty())) && !source.episodes().is_empty() {
        let keys: Vec<String> = out
            .iter()
            .filter(|o| o.entry["shape"].as_array().is_some_and(|s| s.is_empty()))
            .map(|o| o.source_key.clone())
            .collect();
        let refs: Vec<&str> = keys.iter().map(|s| s.as_str()).collect();
        let episode = source.read_columns(0, &refs)?;
        for o in out.iter_mut() {
            if !keys.contains(&o.source_key) {
                continue;
            }
            let shape = match episode.steps.get(&o.source_key) {
                Some(Column::EncodedImages { frames, .. }) if !frames.is_empty() => {
                    let img = image::load_from_memory(&frames[0])
                        .map_err(|e| DriverError::new(&info.path, format!("frame 0: {e}")).key(o.source_key.clone()))?;
                    vec![img.height() as usize, img.width() as usize, 3]
                }
                Some(Column::VideoFrames { file, .. }) => {
                    let s = scizor_video::probe(file).map_err(|e| DriverError::new(file, e.to_string()))?;
                    vec![s.height as usize, s.width as usize, 3]
                }
                _ => vec![0, 0, 3],
            };
            o.entry["shape"] = json!(shape);
        }
    }
    Ok(out)
}

/// The `huggingface` schema metadata HF datasets rebuilds feature types from.
fn hf_metadata(columns: &[(Field, ArrayRef)], features: &[OutFeature]) -> Value {
    let mut out = Map::new();
    for (field, _) in columns {
        let storage = features.iter().find(|f| &f.name == field.name()).map(|f| &f.storage);
        let value = match (storage, field.data_type()) {
            (Some(Storage::Image), _) => json!({"_type": "Image"}),
            (_, DataType::Utf8) => json!({"dtype": "string", "_type": "Value"}),
            (_, t) => hf_type(t),
        };
        out.insert(field.name().clone(), value);
    }
    json!({"info": {"features": out}})
}

fn hf_type(t: &DataType) -> Value {
    match t {
        DataType::FixedSizeList(inner, n) => {
            json!({"feature": hf_type(inner.data_type()), "length": n, "_type": "List"})
        }
        DataType::List(inner) => json!({"feature": hf_type(inner.data_type()), "_type": "List"}),
        DataType::Boolean => json!({"dtype": "bool", "_type": "Value"}),
        other => {
            let name = match other {
                DataType::Float16 => "float16",
                DataType::Float32 => "float32",
                DataType::Float64 => "float64",
                DataType::Int8 => "int8",
                DataType::Int16 => "int16",
                DataType::Int32 => "int32",
                DataType::Int64 => "int64",
                DataType::UInt8 => "uint8",
                DataType::UInt16 => "uint16",
                DataType::UInt32 => "uint32",
                DataType::UInt64 => "uint64",
                _ => "string",
            };
            json!({"dtype": name, "_type": "Value"})
        }
    }
}

impl Sink for LeRobotSink {
    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        let pending = self.prepare(source, segment)?;
        let key = pending.meta.episode_index.to_string();
        self.queue.push(pending);
        if self.queue.len() >= self.queue_limit {
            self.drain()?;
        }
        Ok(key)
    }

    fn flush(&mut self, _source: &dyn Source) -> Result<(), DriverError> {
        self.drain()
    }

    fn finish(mut self: Box<Self>) -> Result<SinkReport, DriverError> {
        self.drain()?;
        self.close_data()?;
        let keys: Vec<String> = self.videos.keys().cloned().collect();
        for key in keys {
            self.close_video(&key)?;
        }
        self.write_meta()?;
        let _ = fs::remove_dir_all(&self.staging);
        Ok(self.report.clone())
    }
}
