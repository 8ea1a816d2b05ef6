//! Reading a LeRobot dataset root (v2.0, v2.1, v3.0) into neutral episodes.
//!
//! Nothing is decoded at open: the episode table gives every episode's length and files.
//! Video features become [`Column::VideoFrames`] (the file and each frame's presentation
//! time by lerobot's rule), so pixels are decoded only by a consumer that needs them.

use std::any::Any;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow::array::RecordBatch;
use scizor_episode::{
    ActionConvention, ActionInfo, AttrValue, Column, DatasetInfo, DriverError, Episode, EpisodeEntry, EpisodeScores,
    FeatureInfo, FeatureKind, FeatureRoles, OpenOptions, Provenance, SkippedEpisode, Source,
};

use crate::data::{column_from_arrow, dtype_from_name, read_episode_rows};
use crate::meta::{
    fill_template, read_episodes, read_global_stats, read_tasks, EpisodeMeta, Info, TemplateValue, Version,
};
use crate::stats::FeatureStats;

/// The neutral column holding each frame's task text (the language instruction VLA
/// policies condition on); LeRobot stores it as `task_index` into the task table.
pub const LANGUAGE_COLUMN: &str = "language_instruction";

/// Neutral keys use `/` between levels as the other drivers do; LeRobot uses `.`. Cameras
/// (`observation.images.<x>`) become `observation/<x>` and lerobot's `next.reward` /
/// `next.done` the neutral `reward` / `is_terminal`, so robomimic and RLDS outputs get their
/// usual names; [`crate::lerobot_name`] maps them back.
pub fn neutral_key(native: &str) -> String {
    match native {
        "next.reward" => "reward".into(),
        "next.done" => "is_terminal".into(),
        _ => match native.strip_prefix("observation.images.") {
            Some(camera) => format!("observation/{}", camera.replace('.', "/")),
            None => native.replace('.', "/"),
        },
    }
}

pub struct LeRobotSource {
    pub(crate) root: PathBuf,
    pub(crate) info: Info,
    /// The listed episodes' metadata rows, in table order.
    pub(crate) episodes: Vec<EpisodeMeta>,
    pub(crate) tasks: BTreeMap<i64, String>,
    pub(crate) global_stats: Option<BTreeMap<String, FeatureStats>>,
    entries: Vec<EpisodeEntry>,
    dataset: DatasetInfo,
    skipped: Vec<SkippedEpisode>,
}

impl LeRobotSource {
    pub fn open(root: &Path, options: &OpenOptions) -> Result<LeRobotSource, DriverError> {
        let info = Info::read(root)?;
        let all = read_episodes(root, &info)?;
        let tasks = read_tasks(root, &info)?;
        let global_stats = read_global_stats(root)?;
        let mut episodes = Vec::with_capacity(all.len());
        let mut skipped = Vec::new();
        for meta in all {
            // Episodes without their data file are left out with skip_corrupt; videos below.
            if options.skip_corrupt {
                if let Ok(p) = data_file(root, &info, &meta) {
                    if !p.is_file() {
                        skipped.push(SkippedEpisode {
                            key: meta.episode_index.to_string(),
                            reason: format!("missing episode file {}", p.display()),
                        });
                        continue;
                    }
                }
            }
            episodes.push(meta);
        }
        let mut info = info;
        if options.skip_corrupt {
            // A camera whose video is absent for every episode (datasets shared without their
            // MP4s) is left out as a feature, so the data columns can still be read.
            let absent: Vec<String> = info
                .video_keys()
                .into_iter()
                .filter(|key| {
                    !episodes.is_empty()
                        && episodes.iter().all(|m| video_file(root, &info, m, key).map_or(true, |p| !p.is_file()))
                })
                .map(str::to_string)
                .collect();
            for key in &absent {
                skipped.push(SkippedEpisode {
                    key: format!("feature {key}"),
                    reason: "its video file is missing for every episode; left out".into(),
                });
            }
            info.features.retain(|f| !absent.contains(&f.name));
            episodes.retain(|m| {
                let reason = missing_files(root, &info, m);
                if let Some(reason) = &reason {
                    skipped.push(SkippedEpisode { key: m.episode_index.to_string(), reason: reason.clone() });
                }
                reason.is_none()
            });
        }
        let entries =
            episodes.iter().map(|e| EpisodeEntry { key: e.episode_index.to_string(), len: e.length }).collect();
        let dataset = dataset_info(root, &info, &episodes);
        Ok(LeRobotSource { root: root.to_path_buf(), info, episodes, tasks, global_stats, entries, dataset, skipped })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn lerobot_info(&self) -> &Info {
        &self.info
    }

    pub fn episode_meta(&self, index: usize) -> &EpisodeMeta {
        &self.episodes[index]
    }

    pub fn data_file(&self, meta: &EpisodeMeta) -> Result<PathBuf, DriverError> {
        data_file(&self.root, &self.info, meta)
    }

    pub fn video_file(&self, meta: &EpisodeMeta, key: &str) -> Result<PathBuf, DriverError> {
        video_file(&self.root, &self.info, meta, key)
    }

    /// Where frame t of a camera is decoded: the file and, per frame, the time inside it
    /// (v3.0: `from_timestamp + timestamp[t]` in the shared file; v2.x: `timestamp[t]`).
    pub fn video_times(
        &self,
        meta: &EpisodeMeta,
        key: &str,
        timestamps: &[f64],
    ) -> Result<(PathBuf, Vec<f64>), DriverError> {
        let file = self.video_file(meta, key)?;
        let offset = match self.info.version {
            Version::V30 => {
                meta.videos
                    .get(key)
                    .ok_or_else(|| {
                        DriverError::new(self.root.join(crate::meta::EPISODES_DIR), "no from_timestamp for this camera")
                            .episode(meta.episode_index.to_string())
                            .key(format!("videos/{key}/from_timestamp"))
                    })?
                    .from_timestamp
            }
            _ => 0.0,
        };
        Ok((file, timestamps.iter().map(|t| offset + t).collect()))
    }

    /// The stored rows of one listed episode, checked against the episode table.
    pub fn episode_rows(&self, index: usize) -> Result<RecordBatch, DriverError> {
        let meta = &self.episodes[index];
        let path = self.data_file(meta)?;
        if !path.is_file() {
            return Err(DriverError::new(&path, "missing episode file").episode(meta.episode_index.to_string()));
        }
        let rows = read_episode_rows(&path, meta.episode_index)?.ok_or_else(|| {
            DriverError::new(&path, "the data file holds no rows of this episode")
                .episode(meta.episode_index.to_string())
        })?;
        if rows.num_rows() != meta.length {
            return Err(DriverError::new(
                &path,
                format!("{} rows, but the episode table says length {}", rows.num_rows(), meta.length),
            )
            .episode(meta.episode_index.to_string()));
        }
        Ok(rows)
    }

    fn read(&self, index: usize, keys: Option<&[&str]>) -> Result<Episode, DriverError> {
        let meta = &self.episodes[index];
        let episode_key = meta.episode_index.to_string();
        let rows = self.episode_rows(index)?;
        let path = self.data_file(meta)?;
        let fail = |key: &str, message: String| {
            DriverError::new(&path, message).episode(episode_key.clone()).key(key.to_string())
        };
        let timestamps: Vec<f64> = match rows.column_by_name("timestamp") {
            Some(col) => match column_from_arrow(col.as_ref()).map_err(|e| fail("timestamp", e))? {
                Column::Numeric(c) => c.to_f64(),
                _ => return Err(fail("timestamp", "not numeric".into())),
            },
            None => return Err(fail("timestamp", "missing column".into())),
        };
        let wanted = |neutral: &str| keys.is_none_or(|k| k.contains(&neutral));
        let mut episode = Episode {
            key: episode_key.clone(),
            len: meta.length,
            fps: Some(self.info.fps as f64),
            timestamps: Some(timestamps.clone()),
            provenance: Provenance {
                source_file: self.root.clone(),
                source_key: episode_key.clone(),
                source_start: 0,
                source_end: meta.length,
            },
            ..Default::default()
        };
        for feature in &self.info.features {
            if feature.is_default() {
                continue;
            }
            let neutral = neutral_key(&feature.name);
            if !wanted(&neutral) {
                continue;
            }
            if feature.is_video() {
                let (file, times) = self.video_times(meta, &feature.name, &timestamps)?;
                if !file.is_file() {
                    return Err(DriverError::new(&file, "missing video file")
                        .episode(episode_key.clone())
                        .key(feature.name.clone()));
                }
                episode.steps.insert(neutral, Column::VideoFrames { file, timestamps: times });
                continue;
            }
            let col = rows
                .column_by_name(&feature.name)
                .ok_or_else(|| fail(&feature.name, "declared in info.json but not in the data file".into()))?;
            let column = column_from_arrow(col.as_ref()).map_err(|e| fail(&feature.name, e))?;
            if let Column::Numeric(c) = &column {
                let declared = dtype_from_name(&feature.dtype);
                if declared.is_some_and(|d| d != c.dtype) {
                    return Err(fail(
                        &feature.name,
                        format!("stored as {}, declared {}", c.dtype.numpy_name(), feature.dtype),
                    ));
                }
            }
            episode.steps.insert(neutral, column);
        }
        if wanted(LANGUAGE_COLUMN) {
            if let Some(col) = rows.column_by_name("task_index") {
                let Column::Numeric(indices) = column_from_arrow(col.as_ref()).map_err(|e| fail("task_index", e))?
                else {
                    return Err(fail("task_index", "not numeric".into()));
                };
                let texts = indices
                    .to_f64()
                    .into_iter()
                    .map(|i| {
                        self.tasks
                            .get(&(i as i64))
                            .cloned()
                            .ok_or_else(|| fail("task_index", format!("{i} is not in the task table")))
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                episode.steps.insert(LANGUAGE_COLUMN.to_string(), Column::Text(texts));
            }
        }
        Ok(episode)
    }
}

pub(crate) fn data_file(root: &Path, info: &Info, meta: &EpisodeMeta) -> Result<PathBuf, DriverError> {
    let values = match info.version {
        Version::V30 => vec![
            ("chunk_index", TemplateValue::Int(meta.data_chunk)),
            ("file_index", TemplateValue::Int(meta.data_file)),
        ],
        _ => vec![
            ("episode_chunk", TemplateValue::Int(meta.episode_index / info.chunks_size as i64)),
            ("episode_index", TemplateValue::Int(meta.episode_index)),
        ],
    };
    fill_template(&info.data_path, &values)
        .map(|p| root.join(p))
        .map_err(|e| DriverError::new(root.join(crate::meta::INFO_FILE), e).key("data_path"))
}

pub(crate) fn video_file(root: &Path, info: &Info, meta: &EpisodeMeta, key: &str) -> Result<PathBuf, DriverError> {
    let template = info
        .video_path
        .as_deref()
        .ok_or_else(|| DriverError::new(root.join(crate::meta::INFO_FILE), "no video_path").key("video_path"))?;
    let mut values = vec![("video_key", TemplateValue::Text(key.to_string()))];
    match info.version {
        Version::V30 => {
            let span = meta.videos.get(key).ok_or_else(|| {
                DriverError::new(root.join(crate::meta::EPISODES_DIR), "the episode table has no file for this camera")
                    .episode(meta.episode_index.to_string())
                    .key(format!("videos/{key}/file_index"))
            })?;
            values.push(("chunk_index", TemplateValue::Int(span.chunk_index)));
            values.push(("file_index", TemplateValue::Int(span.file_index)));
        }
        _ => {
            values.push(("episode_chunk", TemplateValue::Int(meta.episode_index / info.chunks_size as i64)));
            values.push(("episode_index", TemplateValue::Int(meta.episode_index)));
        }
    }
    fill_template(template, &values)
        .map(|p| root.join(p))
        .map_err(|e| DriverError::new(root.join(crate::meta::INFO_FILE), e).key("video_path"))
}

/// Why an episode cannot be read, when one of its files is absent.
fn missing_files(root: &Path, info: &Info, meta: &EpisodeMeta) -> Option<String> {
    match data_file(root, info, meta) {
        Ok(p) if !p.is_file() => return Some(format!("missing episode file {}", p.display())),
        Err(e) => return Some(e.to_string()),
        _ => {}
    }
    for key in info.video_keys() {
        match video_file(root, info, meta, key) {
            Ok(p) if !p.is_file() => return Some(format!("missing video file {}", p.display())),
            Err(e) => return Some(e.to_string()),
            _ => {}
        }
    }
    None
}

fn dataset_info(root: &Path, info: &Info, episodes: &[EpisodeMeta]) -> DatasetInfo {
    let features: Vec<FeatureInfo> = info
        .features
        .iter()
        .filter(|f| !f.is_default())
        .map(|f| {
            let kind = match f.dtype.as_str() {
                "video" => FeatureKind::Video,
                "image" => FeatureKind::EncodedImage,
                "string" => FeatureKind::Text,
                _ => FeatureKind::Numeric,
            };
            let storage = Info::video_info(f).map(|v| {
                let get = |k: &str| {
                    v.get(k).map(|x| x.to_string().trim_matches('"').to_string()).unwrap_or_else(|| "?".into())
                };
                format!(
                    "{} {} {}x{}",
                    get("video.codec"),
                    get("video.pix_fmt"),
                    get("video.width"),
                    get("video.height")
                )
            });
            FeatureInfo {
                key: neutral_key(&f.name),
                kind,
                dtype: dtype_from_name(&f.dtype),
                step_shape: match f.image_hwc() {
                    Some((h, w, c)) if f.is_visual() => vec![h, w, c],
                    _ if f.shape == [1] => Vec::new(),
                    _ => f.shape.clone(),
                },
                storage,
            }
        })
        .collect();
    let mut attributes = vec![("codebase_version".to_string(), AttrValue::Text(info.version.as_str().to_string()))];
    if let Some(robot) = info.raw.get("robot_type").and_then(|v| v.as_str()) {
        attributes.push(("robot_type".into(), AttrValue::Text(robot.into())));
    }
    for key in ["total_episodes", "total_frames", "total_tasks", "total_videos", "chunks_size"] {
        if let Some(v) = info.total(key) {
            attributes.push((key.into(), AttrValue::Int(v as i64)));
        }
    }
    let subsets = info
        .raw
        .get("splits")
        .and_then(|v| v.as_object())
        .map(|splits| {
            splits
                .iter()
                .filter_map(|(name, range)| {
                    let (a, b) = range.as_str()?.split_once(':')?;
                    Some((name.clone(), b.parse::<usize>().ok()?.saturating_sub(a.parse::<usize>().ok()?)))
                })
                .collect()
        })
        .unwrap_or_default();
    attributes.push(("episodes_listed".into(), AttrValue::Int(episodes.len() as i64)));
    // lerobot's `action`, whatever it means on this robot (info.json does not say).
    let action = features
        .iter()
        .find(|f| f.key == "action" && f.kind == FeatureKind::Numeric)
        .map(|f| ActionInfo { key: f.key.clone(), convention: ActionConvention::Raw });
    // LeRobot's state is `observation.state` (its neutral key); its cameras have no preferred
    // one. Without it, a dataset converted from robomimic keeps robomimic's parts.
    let state = FeatureRoles::numeric(&features, &neutral_key("observation.state"));
    let roles = match state {
        Some(state) => FeatureRoles { camera: None, state: vec![state], gripper: None },
        None => FeatureRoles::robosuite(&features, "observation/").unwrap_or_default(),
    };
    DatasetInfo {
        format: "lerobot".into(),
        path: root.to_path_buf(),
        name: root.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        fps: Some(info.fps as f64),
        fps_source: "meta/info.json fps".into(),
        features,
        attributes,
        subsets,
        size_bytes: dir_size(root),
        action,
        topics: Vec::new(),
        roles,
    }
}

fn dir_size(dir: &Path) -> u64 {
    let mut total = 0;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for entry in entries.flatten() {
            match entry.metadata() {
                Ok(m) if m.is_dir() => stack.push(entry.path()),
                Ok(m) => total += m.len(),
                Err(_) => {}
            }
        }
    }
    total
}

impl Source for LeRobotSource {
    fn info(&self) -> &DatasetInfo {
        &self.dataset
    }

    fn episodes(&self) -> &[EpisodeEntry] {
        &self.entries
    }

    fn read_episode(&self, index: usize) -> Result<Episode, DriverError> {
        self.read(index, None)
    }

    fn read_columns(&self, index: usize, keys: &[&str]) -> Result<Episode, DriverError> {
        self.read(index, Some(keys))
    }

    fn native_scores(&self, _index: usize) -> Result<Option<EpisodeScores>, DriverError> {
        Ok(None)
    }

    /// A split of info.json (`"train": "0:50"`): the episodes whose episode_index is in it.
    fn subset(&self, name: &str) -> Result<Option<Vec<usize>>, DriverError> {
        let Some(range) = self.info.raw.get("splits").and_then(|s| s.get(name)) else { return Ok(None) };
        let bounds =
            range.as_str().and_then(|r| r.split_once(':')).and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)));
        let (start, end): (i64, i64) = bounds.ok_or_else(|| {
            DriverError::new(self.root.join("meta/info.json"), format!("split {name} is {range}, not \"start:end\""))
                .key(format!("splits.{name}"))
        })?;
        Ok(Some((0..self.episodes.len()).filter(|i| (start..end).contains(&self.episodes[*i].episode_index)).collect()))
    }

    /// The episode's tasks from the episode table (no data file is read).
    fn episode_tasks(&self, index: usize) -> Result<Vec<String>, DriverError> {
        Ok(self.episodes[index].tasks.clone())
    }

    fn as_any(&self) -> &dyn Any {
        self
    }

    fn skipped(&self) -> &[SkippedEpisode] {
        &self.skipped
    }
}
