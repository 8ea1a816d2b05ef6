//! The checks of each episode: its table row, its videos and its rows. Along the way each
//! readable episode's numeric stats are recomputed, for [`super::stats`] to compare.

use std::collections::{BTreeMap, BTreeSet};

use scizor_episode::{Column, Finding};

use super::codes::*;
use crate::data::column_from_arrow;
use crate::meta::{EpisodeMeta, Version};
use crate::source::LeRobotSource;
use crate::stats::{lerobot_shape, numeric_stats, FeatureStats};

/// Per episode in table order: the numeric features' stats recomputed from its rows, `None`
/// where the rows could not be read.
pub(super) type Recomputed = Vec<Option<BTreeMap<String, FeatureStats>>>;

/// lerobot's `check_timestamps_sync` tolerance.
const TIMESTAMP_TOLERANCE_S: f64 = 1e-4;

pub(super) fn check(source: &LeRobotSource, out: &mut Vec<Finding>) -> Recomputed {
    let info = &source.info;
    let task_texts: BTreeSet<&String> = source.tasks.values().collect();
    let mut expected_from = 0i64;
    let mut last_video_end: BTreeMap<(String, i64, i64), f64> = BTreeMap::new();
    let mut recomputed = Vec::with_capacity(source.episodes.len());
    for (position, meta) in source.episodes.iter().enumerate() {
        let e = meta.episode_index;
        if e != position as i64 {
            out.push(
                EPISODE_INDEX
                    .found(format!("at row {position}: episodes must be numbered 0..N-1 in order"))
                    .episode(e)
                    .key("episode_index"),
            );
        }
        if meta.from_index != expected_from || meta.to_index - meta.from_index != meta.length as i64 {
            out.push(
                INDEX_RANGE
                    .found(format!(
                        "index range [{}, {}) for length {}; expected to start at {expected_from}",
                        meta.from_index, meta.to_index, meta.length
                    ))
                    .episode(e)
                    .key("dataset_from_index"),
            );
        }
        expected_from = meta.from_index + meta.length as i64;
        for t in meta.tasks.iter().filter(|t| !task_texts.contains(t)) {
            out.push(TASK_UNKNOWN.found(format!("task {t:?} is not in the task table")).episode(e).key("tasks"));
        }
        for key in info.video_keys() {
            check_video(source, meta, key, &mut last_video_end, out);
        }
        recomputed.push(check_rows(source, position, meta, out));
    }
    recomputed
}

/// The stats half of [`check`] alone, for `--fix`: every episode's rows read, no video
/// probed, and the row findings (which `validate` reports) dropped.
pub(super) fn recompute(source: &LeRobotSource) -> Recomputed {
    let mut ignored = Vec::new();
    source
        .episodes
        .iter()
        .enumerate()
        .map(|(position, meta)| check_rows(source, position, meta, &mut ignored))
        .collect()
}

fn check_video(
    source: &LeRobotSource,
    meta: &EpisodeMeta,
    key: &str,
    last_end: &mut BTreeMap<(String, i64, i64), f64>,
    out: &mut Vec<Finding>,
) {
    let info = &source.info;
    let e = meta.episode_index;
    let fps = info.fps as f64;
    let tolerance = 1.0 / fps + 1e-4;
    let file = match source.video_file(meta, key) {
        Ok(f) => f,
        Err(err) => {
            out.push(VIDEO_MISSING.found(err.message).episode(e).key(key));
            return;
        }
    };
    if !file.is_file() {
        out.push(VIDEO_MISSING.found("missing video file").file(&file).episode(e).key(key));
        return;
    }
    let stream = scizor_video::probe(&file).ok();
    if let Some(s) = &stream {
        if s.fps_den > 0 && s.fps_num > 0 && (s.fps_num as f64 / s.fps_den as f64 - fps).abs() > 1e-3 {
            out.push(
                VIDEO_FPS
                    .found(format!("encoded at {}/{} fps, info.json says {fps}", s.fps_num, s.fps_den))
                    .file(&file)
                    .episode(e)
                    .key(key),
            );
        }
    }
    if info.version != Version::V30 {
        if let Some(s) = &stream {
            let frames = s.frame_count as usize;
            if frames < meta.length {
                out.push(
                    VIDEO_SHORT
                        .found(format!("{frames} video frames for {} rows", meta.length))
                        .file(&file)
                        .episode(e)
                        .key(key),
                );
            } else if frames > meta.length {
                out.push(
                    VIDEO_LONG
                        .found(format!("{frames} video frames for {} rows", meta.length))
                        .file(&file)
                        .episode(e)
                        .key(key),
                );
            }
        }
        return;
    }
    let Some(span) = meta.videos.get(key) else {
        out.push(VIDEO_SPAN.found("the episode table has no span for this video").episode(e).key(key));
        return;
    };
    if span.from_timestamp.partial_cmp(&span.to_timestamp) != Some(std::cmp::Ordering::Less) {
        out.push(
            VIDEO_SPAN
                .found(format!(
                    "from_timestamp {} is not before to_timestamp {}",
                    span.from_timestamp, span.to_timestamp
                ))
                .file(&file)
                .episode(e)
                .key(key),
        );
    }
    let expected = meta.length as f64 / fps;
    let duration = span.to_timestamp - span.from_timestamp;
    if (duration - expected).abs() > tolerance {
        out.push(
            VIDEO_SPAN_LENGTH
                .found(format!("video span {duration:.4} s for {} frames ({expected:.4} s)", meta.length))
                .file(&file)
                .episode(e)
                .key(key),
        );
    }
    let slot = (key.to_string(), span.chunk_index, span.file_index);
    if let Some(&end) = last_end.get(&slot) {
        if span.from_timestamp + 1e-4 < end {
            out.push(
                VIDEO_OVERLAP
                    .found(format!(
                        "starts at {:.4} s, before the previous episode in the file ends ({end:.4} s)",
                        span.from_timestamp
                    ))
                    .file(&file)
                    .episode(e)
                    .key(key),
            );
        }
    }
    last_end.insert(slot, span.to_timestamp);
    if let Some(s) = &stream {
        let video_end = s.frame_count as f64 / fps;
        if span.to_timestamp > video_end + tolerance {
            out.push(
                VIDEO_SHORT
                    .found(format!(
                        "to_timestamp {:.4} s is past the video's end ({video_end:.4} s, {} frames)",
                        span.to_timestamp, s.frame_count
                    ))
                    .file(&file)
                    .episode(e)
                    .key(key),
            );
        }
    }
}

fn check_rows(
    source: &LeRobotSource,
    position: usize,
    meta: &EpisodeMeta,
    out: &mut Vec<Finding>,
) -> Option<BTreeMap<String, FeatureStats>> {
    let info = &source.info;
    let e = meta.episode_index;
    let rows = match source.episode_rows(position) {
        Ok(rows) => rows,
        Err(err) => {
            out.push(EPISODE_ROWS.found(err.message).file(&err.location.file).episode(e));
            return None;
        }
    };
    let file = source.data_file(meta).ok();
    let place = |f: Finding| match &file {
        Some(path) => f.file(path).episode(e),
        None => f.episode(e),
    };
    let mut stats = BTreeMap::new();
    let mut numbers: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for feature in &info.features {
        let column = rows.column_by_name(&feature.name);
        if feature.is_video() {
            if column.is_some() {
                out.push(place(VIDEO_AS_COLUMN.found("a video feature is stored as a data column")).key(&feature.name));
            }
            continue;
        }
        let Some(column) = column else {
            out.push(
                place(FEATURE_MISSING.found("declared in info.json but missing from the data file")).key(&feature.name),
            );
            continue;
        };
        if feature.dtype == "string" || feature.is_image() {
            continue;
        }
        if let Ok(Column::Numeric(c)) = column_from_arrow(column.as_ref()) {
            if c.len() == meta.length {
                // In f64 whatever the column's dtype: the reference the stored stats are
                // compared with (see super::stats), and what `--fix` writes.
                stats.insert(feature.name.clone(), numeric_stats(&c.to_f64(), &lerobot_shape(&c.step_shape)));
            }
            if ["frame_index", "index", "timestamp", "task_index"].contains(&feature.name.as_str()) {
                numbers.insert(feature.name.as_str(), c.to_f64());
            }
        }
    }
    if let Some(frame_index) = numbers.get("frame_index") {
        if let Some(i) = frame_index.iter().enumerate().position(|(i, &f)| f != i as f64) {
            out.push(
                place(
                    FRAME_INDEX.found(format!("row {i} has frame_index {}; it must run 0..length-1", frame_index[i])),
                )
                .key("frame_index"),
            );
        }
    }
    if let Some(index) = numbers.get("index") {
        if let Some(i) = index.iter().enumerate().position(|(i, &v)| v != (meta.from_index + i as i64) as f64) {
            out.push(
                place(GLOBAL_INDEX.found(format!(
                    "row {i} has index {}; it must run {}..{}",
                    index[i], meta.from_index, meta.to_index
                )))
                .key("index"),
            );
        }
    }
    if let (Some(ts), Some(fi)) = (numbers.get("timestamp"), numbers.get("frame_index")) {
        let fps = info.fps as f64;
        if let Some(i) = ts.iter().zip(fi).position(|(t, f)| (t - f / fps).abs() > TIMESTAMP_TOLERANCE_S) {
            out.push(
                place(TIMESTAMPS.found(format!(
                    "frame {i}: timestamp {} s, the fps grid puts it at {} s",
                    ts[i],
                    fi[i] / fps
                )))
                .key("timestamp"),
            );
        }
    }
    if let Some(tasks) = numbers.get("task_index") {
        if let Some(bad) = tasks.iter().find(|t| !source.tasks.contains_key(&(**t as i64))) {
            out.push(place(TASK_INDEX.found(format!("{bad} is not in the task table"))).key("task_index"));
        }
    }
    Some(stats)
}
