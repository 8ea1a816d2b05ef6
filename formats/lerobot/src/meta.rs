//! The `meta/` folder: info.json, the episode table (JSON lines in v2.x, Parquet in v3.0),
//! the task table and the stats files, read into one model whatever the version.
//!
//! info.json is kept whole as JSON (key order preserved) so a rewrite changes only the fields
//! that must change; the typed fields are views of it.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use scizor_episode::DriverError;
use serde_json::{Map, Value};

use crate::stats::FeatureStats;

pub const INFO_FILE: &str = "meta/info.json";
pub const EPISODES_JSONL: &str = "meta/episodes.jsonl";
pub const EPISODES_STATS_JSONL: &str = "meta/episodes_stats.jsonl";
pub const TASKS_JSONL: &str = "meta/tasks.jsonl";
pub const TASKS_PARQUET: &str = "meta/tasks.parquet";
pub const STATS_JSON: &str = "meta/stats.json";
pub const EPISODES_DIR: &str = "meta/episodes";

/// The five columns every LeRobot dataset has, in lerobot's order.
pub const DEFAULT_FEATURES: [&str; 5] = ["timestamp", "frame_index", "episode_index", "index", "task_index"];

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Version {
    V20,
    V21,
    V30,
}

impl Version {
    pub fn parse(text: &str) -> Option<Version> {
        match text {
            "v2.0" => Some(Version::V20),
            "v2.1" => Some(Version::V21),
            "v3.0" => Some(Version::V30),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Version::V20 => "v2.0",
            Version::V21 => "v2.1",
            Version::V30 => "v3.0",
        }
    }

    /// v2.x keeps one data file and one MP4 per episode; v3.0 packs many episodes per file.
    pub fn per_episode_files(self) -> bool {
        self != Version::V30
    }
}

/// One entry of info.json `features`.
#[derive(Clone, Debug, PartialEq)]
pub struct Feature {
    pub name: String,
    /// `float32`, `int64`, `bool`, `string`, `image`, `video`, ...
    pub dtype: String,
    pub shape: Vec<usize>,
    /// The whole JSON entry (names, video info, per-feature fps), written back unchanged.
    pub raw: Value,
}

impl Feature {
    pub fn is_video(&self) -> bool {
        self.dtype == "video"
    }

    pub fn is_image(&self) -> bool {
        self.dtype == "image"
    }

    pub fn is_visual(&self) -> bool {
        self.is_video() || self.is_image()
    }

    pub fn is_default(&self) -> bool {
        DEFAULT_FEATURES.contains(&self.name.as_str())
    }

    /// Height, width and channels of a camera feature: the channel axis is found by name
    /// (`channel`, `channels`, `rgb`), falling back to the last axis (HWC).
    pub fn image_hwc(&self) -> Option<(usize, usize, usize)> {
        if self.shape.len() != 3 {
            return None;
        }
        let names: Vec<String> = self
            .raw
            .get("names")
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(|v| v.as_str().map(str::to_lowercase)).collect())
            .unwrap_or_default();
        let channel_axis = names.iter().position(|n| n.starts_with("channel") || n == "rgb").unwrap_or(2);
        let rest: Vec<usize> = (0..3).filter(|&a| a != channel_axis).map(|a| self.shape[a]).collect();
        Some((rest[0], rest[1], self.shape[channel_axis]))
    }
}

/// info.json.
#[derive(Clone, Debug)]
pub struct Info {
    pub raw: Map<String, Value>,
    pub version: Version,
    pub fps: u32,
    pub features: Vec<Feature>,
    pub data_path: String,
    pub video_path: Option<String>,
    pub chunks_size: usize,
}

impl Info {
    pub fn read(root: &Path) -> Result<Info, DriverError> {
        let path = root.join(INFO_FILE);
        let text = fs::read_to_string(&path).map_err(|e| DriverError::new(&path, format!("cannot read: {e}")))?;
        let value: Value =
            serde_json::from_str(&text).map_err(|e| DriverError::new(&path, format!("not valid JSON: {e}")))?;
        Info::from_json(&path, value)
    }

    pub fn from_json(path: &Path, value: Value) -> Result<Info, DriverError> {
        let Value::Object(raw) = value else {
            return Err(DriverError::new(path, "info.json is not a JSON object"));
        };
        let bad = |key: &str, what: &str| DriverError::new(path, what.to_string()).key(key);
        let version_text =
            raw.get("codebase_version").and_then(Value::as_str).ok_or_else(|| bad("codebase_version", "missing"))?;
        let version = Version::parse(version_text).ok_or_else(|| {
            bad(
                "codebase_version",
                &format!("{version_text:?} is not a LeRobot version this driver reads (v2.0, v2.1, v3.0)"),
            )
        })?;
        // Older v2.0 files store fps as a float; lerobot requires an integral rate > 0.
        let fps_value = raw.get("fps").and_then(Value::as_f64).ok_or_else(|| bad("fps", "missing or not a number"))?;
        if !fps_value.is_finite() || fps_value <= 0.0 || fps_value.fract() != 0.0 || fps_value > u32::MAX as f64 {
            return Err(bad("fps", &format!("{fps_value} is not a positive whole number of frames per second")));
        }
        let features_json = raw.get("features").and_then(Value::as_object).ok_or_else(|| bad("features", "missing"))?;
        let mut features = Vec::with_capacity(features_json.len());
        for (name, entry) in features_json {
            let key = format!("features.{name}");
            let dtype = entry.get("dtype").and_then(Value::as_str).ok_or_else(|| bad(&key, "no dtype"))?.to_string();
            let shape = entry
                .get("shape")
                .and_then(Value::as_array)
                .ok_or_else(|| bad(&key, "no shape"))?
                .iter()
                .map(|d| d.as_u64().map(|d| d as usize))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| bad(&key, "shape is not a list of non-negative integers"))?;
            features.push(Feature { name: name.clone(), dtype, shape, raw: entry.clone() });
        }
        let data_path =
            raw.get("data_path").and_then(Value::as_str).ok_or_else(|| bad("data_path", "missing"))?.to_string();
        let video_path = raw.get("video_path").and_then(Value::as_str).map(str::to_string);
        if features.iter().any(Feature::is_video) && video_path.is_none() {
            return Err(bad("video_path", "missing although the dataset has video features"));
        }
        let chunks_size = raw.get("chunks_size").and_then(Value::as_u64).unwrap_or(1000) as usize;
        if chunks_size == 0 {
            return Err(bad("chunks_size", "must be greater than 0"));
        }
        Ok(Info { raw, version, fps: fps_value as u32, features, data_path, video_path, chunks_size })
    }

    pub fn feature(&self, name: &str) -> Option<&Feature> {
        self.features.iter().find(|f| f.name == name)
    }

    pub fn video_keys(&self) -> Vec<&str> {
        self.features.iter().filter(|f| f.is_video()).map(|f| f.name.as_str()).collect()
    }

    pub fn total(&self, key: &str) -> Option<u64> {
        self.raw.get(key).and_then(Value::as_u64)
    }

    /// The video block of a feature (`info`, or `video_info` in files converted from v1).
    pub fn video_info(feature: &Feature) -> Option<&Map<String, Value>> {
        feature.raw.get("info").or_else(|| feature.raw.get("video_info")).and_then(Value::as_object)
    }
}

/// Fills a Python format template such as `data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet`:
/// `{name}` and `{name:0Nd}` with integer or string values.
pub fn fill_template(template: &str, values: &[(&str, TemplateValue)]) -> Result<String, String> {
    let mut out = String::with_capacity(template.len() + 16);
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close = rest[open..].find('}').ok_or_else(|| format!("unclosed {{ in template {template:?}"))? + open;
        let field = &rest[open + 1..close];
        let (name, spec) = field.split_once(':').unwrap_or((field, ""));
        let value = values
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v)
            .ok_or_else(|| format!("template {template:?} names {name:?}, which has no value"))?;
        match value {
            TemplateValue::Int(v) => {
                let width: usize = spec.trim_start_matches('0').trim_end_matches('d').parse().unwrap_or(0);
                if spec.starts_with('0') {
                    out.push_str(&format!("{v:0width$}"));
                } else {
                    out.push_str(&format!("{v:width$}"));
                }
            }
            TemplateValue::Text(t) => out.push_str(t),
        }
        rest = &rest[close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

#[derive(Clone, Debug)]
pub enum TemplateValue {
    Int(i64),
    Text(String),
}

/// Where one camera's frames of an episode live in v3.0: a file and a time range in it.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoSpan {
    pub chunk_index: i64,
    pub file_index: i64,
    pub from_timestamp: f64,
    pub to_timestamp: f64,
}

/// One row of the episode table.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeMeta {
    pub episode_index: i64,
    pub tasks: Vec<String>,
    pub length: usize,
    /// v3.0: the data file and the global index range; v2.x: derived from the lengths.
    pub data_chunk: i64,
    pub data_file: i64,
    pub from_index: i64,
    pub to_index: i64,
    /// v3.0 only: per video key.
    pub videos: BTreeMap<String, VideoSpan>,
    /// Per-episode stats (v2.1 episodes_stats.jsonl, v3.0 `stats/*` columns).
    pub stats: BTreeMap<String, FeatureStats>,
    /// Other columns of the v3.0 table (provenance written by us, say), kept as JSON.
    pub extra: Map<String, Value>,
}

/// Reads the episode table of any version, in file order.
pub fn read_episodes(root: &Path, info: &Info) -> Result<Vec<EpisodeMeta>, DriverError> {
    let mut episodes = match info.version {
        Version::V30 => read_episodes_v3(root)?,
        _ => read_episodes_v2(root, info)?,
    };
    if info.version == Version::V21 {
        read_episode_stats_v21(root, &mut episodes)?;
    }
    Ok(episodes)
}

fn read_jsonl(path: &Path) -> Result<Vec<(usize, Value)>, DriverError> {
    let text = fs::read_to_string(path).map_err(|e| DriverError::new(path, format!("cannot read: {e}")))?;
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let value: Value = serde_json::from_str(line)
            .map_err(|e| DriverError::new(path, format!("line {}: not valid JSON: {e}", n + 1)))?;
        rows.push((n + 1, value));
    }
    Ok(rows)
}

fn read_episodes_v2(root: &Path, info: &Info) -> Result<Vec<EpisodeMeta>, DriverError> {
    let path = root.join(EPISODES_JSONL);
    let mut episodes = Vec::new();
    let mut next_index = 0i64;
    for (line, row) in read_jsonl(&path)? {
        let bad = |what: &str| DriverError::new(&path, format!("line {line}: {what}"));
        let episode_index = row.get("episode_index").and_then(Value::as_i64).ok_or_else(|| bad("no episode_index"))?;
        let length = row.get("length").and_then(Value::as_u64).ok_or_else(|| bad("no length"))? as usize;
        let tasks = row
            .get("tasks")
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(|t| t.as_str().map(str::to_string)).collect())
            .unwrap_or_default();
        let extra = row
            .as_object()
            .map(|o| {
                o.iter()
                    .filter(|(k, _)| !["episode_index", "tasks", "length"].contains(&k.as_str()))
                    .map(|(k, v)| (k.clone(), v.clone()))
                    .collect()
            })
            .unwrap_or_default();
        episodes.push(EpisodeMeta {
            episode_index,
            tasks,
            length,
            data_chunk: episode_index / info.chunks_size as i64,
            data_file: episode_index,
            from_index: next_index,
            to_index: next_index + length as i64,
            videos: BTreeMap::new(),
            stats: BTreeMap::new(),
            extra,
        });
        next_index += length as i64;
    }
    Ok(episodes)
}

fn read_episode_stats_v21(root: &Path, episodes: &mut [EpisodeMeta]) -> Result<(), DriverError> {
    let path = root.join(EPISODES_STATS_JSONL);
    if !path.is_file() {
        return Ok(());
    }
    let by_index: BTreeMap<i64, usize> = episodes.iter().enumerate().map(|(i, e)| (e.episode_index, i)).collect();
    for (line, row) in read_jsonl(&path)? {
        let bad = |what: String| DriverError::new(&path, format!("line {line}: {what}"));
        let index = row.get("episode_index").and_then(Value::as_i64).ok_or_else(|| bad("no episode_index".into()))?;
        let Some(&position) = by_index.get(&index) else { continue };
        if let Some(stats) = row.get("stats").and_then(Value::as_object) {
            for (feature, value) in stats {
                let parsed = FeatureStats::from_json(value).map_err(|e| bad(format!("stats of {feature}: {e}")))?;
                episodes[position].stats.insert(feature.clone(), parsed);
            }
        }
    }
    Ok(())
}

/// Every Parquet file under `dir`, sorted as lerobot sorts them (by path).
pub fn parquet_files(dir: &Path) -> Result<Vec<PathBuf>, DriverError> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let entries = fs::read_dir(&d).map_err(|e| DriverError::new(&d, format!("cannot list: {e}")))?;
        for entry in entries {
            let entry = entry.map_err(|e| DriverError::new(&d, format!("cannot list: {e}")))?;
            let p = entry.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "parquet") {
                files.push(p);
            }
        }
    }
    files.sort();
    Ok(files)
}

pub fn read_parquet(path: &Path) -> Result<Vec<RecordBatch>, DriverError> {
    let file = fs::File::open(path).map_err(|e| DriverError::new(path, format!("cannot open: {e}")))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.with_batch_size(1 << 16).build())
        .map_err(|e| DriverError::new(path, format!("not a readable Parquet file: {e}")))?;
    reader.collect::<Result<Vec<_>, _>>().map_err(|e| DriverError::new(path, format!("cannot read: {e}")))
}

fn read_episodes_v3(root: &Path) -> Result<Vec<EpisodeMeta>, DriverError> {
    let mut episodes = Vec::new();
    for path in parquet_files(&root.join(EPISODES_DIR))? {
        for batch in read_parquet(&path)? {
            for row in 0..batch.num_rows() {
                episodes.push(episode_row_v3(&path, &batch, row)?);
            }
        }
    }
    Ok(episodes)
}

fn episode_row_v3(path: &Path, batch: &RecordBatch, row: usize) -> Result<EpisodeMeta, DriverError> {
    let schema = batch.schema();
    let int = |name: &str| -> Result<i64, DriverError> {
        let col = batch.column_by_name(name).ok_or_else(|| DriverError::new(path, "missing column").key(name))?;
        scalar_i64(col.as_ref(), row)
            .ok_or_else(|| DriverError::new(path, format!("row {row}: not an integer")).key(name))
    };
    let episode_index = int("episode_index")?;
    let length = int("length")?;
    if length < 0 {
        return Err(DriverError::new(path, format!("row {row}: negative length")).key("length"));
    }
    let tasks = match batch.column_by_name("tasks") {
        Some(col) => json_cell(col.as_ref(), row)
            .as_array()
            .map(|a| a.iter().filter_map(|t| t.as_str().map(str::to_string)).collect())
            .unwrap_or_default(),
        None => Vec::new(),
    };
    let mut videos: BTreeMap<String, VideoSpan> = BTreeMap::new();
    let mut stats_json: BTreeMap<String, Map<String, Value>> = BTreeMap::new();
    let mut extra = Map::new();
    for (i, field) in schema.fields().iter().enumerate() {
        let name = field.name();
        let col = batch.column(i).as_ref();
        if let Some(rest) = name.strip_prefix("videos/") {
            // Keys contain dots and maybe slashes; the statistic is after the last slash.
            let Some((key, what)) = rest.rsplit_once('/') else { continue };
            let span = videos.entry(key.to_string()).or_insert(VideoSpan {
                chunk_index: 0,
                file_index: 0,
                from_timestamp: 0.0,
                to_timestamp: 0.0,
            });
            match what {
                "chunk_index" => span.chunk_index = scalar_i64(col, row).unwrap_or(0),
                "file_index" => span.file_index = scalar_i64(col, row).unwrap_or(0),
                "from_timestamp" => span.from_timestamp = scalar_f64(col, row).unwrap_or(0.0),
                "to_timestamp" => span.to_timestamp = scalar_f64(col, row).unwrap_or(0.0),
                _ => {}
            }
        } else if let Some(rest) = name.strip_prefix("stats/") {
            let Some((feature, stat)) = rest.rsplit_once('/') else { continue };
            stats_json.entry(feature.to_string()).or_default().insert(stat.to_string(), json_cell(col, row));
        } else if ![
            "episode_index",
            "tasks",
            "length",
            "data/chunk_index",
            "data/file_index",
            "dataset_from_index",
            "dataset_to_index",
            "meta/episodes/chunk_index",
            "meta/episodes/file_index",
        ]
        .contains(&name.as_str())
        {
            extra.insert(name.clone(), json_cell(col, row));
        }
    }
    let mut stats = BTreeMap::new();
    for (feature, value) in stats_json {
        let parsed = FeatureStats::from_json(&Value::Object(value))
            .map_err(|e| DriverError::new(path, format!("row {row}: {e}")).key(format!("stats/{feature}")))?;
        stats.insert(feature, parsed);
    }
    Ok(EpisodeMeta {
        episode_index,
        tasks,
        length: length as usize,
        data_chunk: int("data/chunk_index")?,
        data_file: int("data/file_index")?,
        from_index: int("dataset_from_index")?,
        to_index: int("dataset_to_index")?,
        videos,
        stats,
        extra,
    })
}

pub fn scalar_i64(col: &dyn Array, row: usize) -> Option<i64> {
    if col.is_null(row) {
        return None;
    }
    let cast = arrow::compute::cast(&col.slice(row, 1), &DataType::Int64).ok()?;
    Some(cast.as_primitive::<Int64Type>().value(0))
}

pub fn scalar_f64(col: &dyn Array, row: usize) -> Option<f64> {
    if col.is_null(row) {
        return None;
    }
    let cast = arrow::compute::cast(&col.slice(row, 1), &DataType::Float64).ok()?;
    Some(cast.as_primitive::<Float64Type>().value(0))
}

/// One cell as JSON: numbers, strings, bools and (nested) lists of them.
pub fn json_cell(col: &dyn Array, row: usize) -> Value {
    if col.is_null(row) {
        return Value::Null;
    }
    match col.data_type() {
        DataType::Utf8 => Value::from(col.as_string::<i32>().value(row)),
        DataType::LargeUtf8 => Value::from(col.as_string::<i64>().value(row)),
        DataType::Boolean => Value::from(col.as_boolean().value(row)),
        DataType::List(_) => list_json(col.as_list::<i32>().value(row).as_ref()),
        DataType::LargeList(_) => list_json(col.as_list::<i64>().value(row).as_ref()),
        DataType::FixedSizeList(_, _) => list_json(col.as_fixed_size_list().value(row).as_ref()),
        t if t.is_integer() => scalar_i64(col, row).map(Value::from).unwrap_or(Value::Null),
        t if t.is_floating() => scalar_f64(col, row).map(Value::from).unwrap_or(Value::Null),
        _ => Value::Null,
    }
}

fn list_json(values: &dyn Array) -> Value {
    Value::Array((0..values.len()).map(|i| json_cell(values, i)).collect())
}

/// Reads the task table: task strings by task_index.
pub fn read_tasks(root: &Path, info: &Info) -> Result<BTreeMap<i64, String>, DriverError> {
    if info.version == Version::V30 {
        let path = root.join(TASKS_PARQUET);
        let mut tasks = BTreeMap::new();
        for batch in read_parquet(&path)? {
            let index_col = batch
                .column_by_name("task_index")
                .ok_or_else(|| DriverError::new(&path, "missing column").key("task_index"))?;
            // lerobot >= 0.5 names the index column `task`; older writers leave pandas'
            // `__index_level_0__`; failing both, the pandas metadata names it.
            let task_name = ["task", "__index_level_0__"]
                .into_iter()
                .map(str::to_string)
                .chain(pandas_index_column(&batch))
                .find(|n| batch.column_by_name(n).is_some_and(|c| matches!(c.data_type(), DataType::Utf8 | DataType::LargeUtf8)))
                .ok_or_else(|| DriverError::new(&path, "no string column holds the task text (looked for task, __index_level_0__ and the pandas index)"))?;
            let text_col = batch.column_by_name(&task_name).unwrap();
            for row in 0..batch.num_rows() {
                let index = scalar_i64(index_col.as_ref(), row).ok_or_else(|| {
                    DriverError::new(&path, format!("row {row}: task_index is null")).key("task_index")
                })?;
                let text = json_cell(text_col.as_ref(), row).as_str().unwrap_or_default().to_string();
                tasks.insert(index, text);
            }
        }
        Ok(tasks)
    } else {
        let path = root.join(TASKS_JSONL);
        let mut tasks = BTreeMap::new();
        for (line, row) in read_jsonl(&path)? {
            let index = row
                .get("task_index")
                .and_then(Value::as_i64)
                .ok_or_else(|| DriverError::new(&path, format!("line {line}: no task_index")))?;
            let text = row.get("task").and_then(Value::as_str).unwrap_or_default().to_string();
            tasks.insert(index, text);
        }
        Ok(tasks)
    }
}

fn pandas_index_column(batch: &RecordBatch) -> Option<String> {
    let schema = batch.schema();
    let text = schema.metadata().get("pandas")?;
    let value: Value = serde_json::from_str(text).ok()?;
    value.get("index_columns")?.as_array()?.first()?.as_str().map(str::to_string)
}

/// The dataset-level stats file, if present.
pub fn read_global_stats(root: &Path) -> Result<Option<BTreeMap<String, FeatureStats>>, DriverError> {
    let path = root.join(STATS_JSON);
    if !path.is_file() {
        return Ok(None);
    }
    let text = fs::read_to_string(&path).map_err(|e| DriverError::new(&path, format!("cannot read: {e}")))?;
    let value: Value =
        serde_json::from_str(&text).map_err(|e| DriverError::new(&path, format!("not valid JSON: {e}")))?;
    let mut stats = BTreeMap::new();
    for (feature, v) in value.as_object().into_iter().flatten() {
        let parsed = FeatureStats::from_json(v).map_err(|e| DriverError::new(&path, e).key(feature.clone()))?;
        stats.insert(feature.clone(), parsed);
    }
    Ok(Some(stats))
}

/// Writes JSON as lerobot does (`json.dump(indent=4, ensure_ascii=False)`).
pub fn write_json(path: &Path, value: &Value) -> Result<(), DriverError> {
    let mut buf = Vec::new();
    let formatter = serde_json::ser::PrettyFormatter::with_indent(b"    ");
    let mut ser = serde_json::Serializer::with_formatter(&mut buf, formatter);
    serde::Serialize::serialize(value, &mut ser)
        .map_err(|e| DriverError::new(path, format!("cannot encode JSON: {e}")))?;
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(|e| DriverError::new(dir, format!("cannot create: {e}")))?;
    }
    fs::write(path, buf).map_err(|e| DriverError::new(path, format!("cannot write: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn templates_fill_padded_integers_and_names() {
        let t = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
        let filled = fill_template(
            t,
            &[
                ("video_key", TemplateValue::Text("observation.images.top".into())),
                ("chunk_index", TemplateValue::Int(1)),
                ("file_index", TemplateValue::Int(12)),
            ],
        )
        .unwrap();
        assert_eq!(filled, "videos/observation.images.top/chunk-001/file-012.mp4");
        assert!(fill_template("{missing}", &[]).is_err());
        assert!(fill_template("a{b", &[]).is_err());
    }

    #[test]
    fn camera_axes_follow_names() {
        let chw = Feature {
            name: "cam".into(),
            dtype: "video".into(),
            shape: vec![3, 720, 960],
            raw: serde_json::json!({"names": ["channel", "height", "width"]}),
        };
        assert_eq!(chw.image_hwc(), Some((720, 960, 3)));
        let hwc = Feature { raw: serde_json::json!({"names": null}), shape: vec![480, 640, 3], ..chw };
        assert_eq!(hwc.image_hwc(), Some((480, 640, 3)));
    }
}
