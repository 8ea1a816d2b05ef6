//! Writing LeRobot v3.0 (default) or v2.1 from any Source.
//!
//! Each segment of the plan becomes one episode, so a cut inside an episode never leaves a
//! gap in `index`, `frame_index` or `timestamp` (reference §13). From a LeRobot source the
//! stored rows are sliced as they are (types and schema metadata kept) and video is reused:
//! in v3.0 an output episode points into the source MP4 by from/to timestamps, so no frame is
//! re-encoded; in v2.1 a whole episode gets its source MP4 (hard link or copy) and a cut one
//! an exact re-encode of its frames (a v2.x MP4 must hold exactly the episode's frames).
//! From other formats frames are encoded with lerobot's settings, episodes in parallel.

mod features;
mod metadata;
mod rows;
mod video;

pub use features::lerobot_name;
use features::{foreign_features, hf_metadata, native_features};
use video::{run_video_plan, segment_visual_stats};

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
use scizor_episode::write_plan::{plan_feature, PlannedFeature, Role, WritePlan};
use scizor_episode::{
    Column, DType, DriverError, FeatureKind, FrameRole, NumericColumn, Segment, Sink, SinkOptions, SinkReport, Source,
};
use scizor_video::{Encoder, EncoderSettings};
use serde_json::{json, Map, Value};

use crate::data::{column_from_arrow, images_to_arrow, numeric_to_arrow, text_to_arrow};
use crate::meta::{self, fill_template, EpisodeMeta, TemplateValue, Version, DEFAULT_FEATURES};
use crate::options::LeRobotWriteOptions;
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
    /// What another format's episodes become (roles, the task): the shared write plan.
    plan: WritePlan,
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
    /// Reused source MP4s by file identity: their output path and (chunk, file).
    reused: BTreeMap<String, (String, i64, i64)>,
    video_info: BTreeMap<String, Value>,
    staging: PathBuf,
    report: SinkReport,
    episode_stats: Vec<BTreeMap<String, FeatureStats>>,
    /// Under `split`: how many of the written episodes are in the validation split; they
    /// follow the training ones (a LeRobot split is a range of episode indices).
    validation_episodes: usize,
}

fn io_error(path: &Path, what: &str, e: impl std::fmt::Display) -> DriverError {
    DriverError::new(path, format!("{what}: {e}"))
}

impl LeRobotSink {
    pub fn create(path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<LeRobotSink, DriverError> {
        let own: LeRobotWriteOptions = options.format.get();
        let lerobot = source.as_any().downcast_ref::<LeRobotSource>();
        let kept = lerobot.filter(|_| options.keep_source_version).map(|s| s.info.version);
        let version = match own.lerobot_version.as_deref() {
            None if kept.is_some_and(|v| v != Version::V30) => Version::V21,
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
        let plan = WritePlan::new(source.info(), options);
        let features = match lerobot {
            Some(s) => native_features(s, options),
            None => foreign_features(source, &plan, images_as_video)?,
        };
        fs::create_dir_all(path).map_err(|e| io_error(path, "cannot create the output folder", e))?;
        let staging = path.join(".scizor-staging");
        fs::create_dir_all(&staging).map_err(|e| io_error(&staging, "cannot create", e))?;
        Ok(LeRobotSink {
            root: path.to_path_buf(),
            version,
            options: options.clone(),
            plan,
            fps,
            features,
            base_info: lerobot.map(|s| s.info.raw.clone()),
            encoder,
            schema: None,
            queue: Vec::new(),
            queue_limit: (rayon::current_num_threads() * 2).max(2),
            validation_episodes: 0,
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
}

fn next_file(chunk: i64, file: i64) -> (i64, i64) {
    if file + 1 >= CHUNKS_SIZE as i64 {
        (chunk + 1, 0)
    } else {
        (chunk, file + 1)
    }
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

use image::ImageEncoder;

impl Sink for LeRobotSink {
    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        if let Some(validation) = &self.options.validation {
            let is_validation = validation.get(segment.source_index).copied().unwrap_or(false);
            if is_validation {
                self.validation_episodes += 1;
            } else if self.validation_episodes > 0 {
                return Err(DriverError::new(
                    &self.root,
                    "internal: a training episode after a validation one (LeRobot splits are index ranges)",
                )
                .episode(segment.source_key.clone()));
            }
        }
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
