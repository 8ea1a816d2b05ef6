//! The invariants of reference §11, each broken one listed as a violation.
//!
//! Everything is checked from the files (info.json against the tables, the tables against
//! the data, the episode table against the videos); a check that cannot run because an
//! earlier file is unreadable is reported once, not as a cascade.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use scizor_episode::{Column, DriverError, OpenOptions, Violation};

use crate::data::column_from_arrow;
use crate::meta::{Info, Version, DEFAULT_FEATURES};
use crate::source::LeRobotSource;

fn violation(episode: Option<i64>, key: Option<&str>, message: impl Into<String>) -> Violation {
    Violation { episode: episode.map(|e| e.to_string()), key: key.map(str::to_string), message: message.into() }
}

pub fn validate(root: &Path) -> Result<Vec<Violation>, DriverError> {
    let mut out = Vec::new();
    let info = match Info::read(root) {
        Ok(i) => i,
        Err(e) => return Ok(vec![violation(None, Some("meta/info.json"), e.to_string())]),
    };
    for name in DEFAULT_FEATURES {
        if info.feature(name).is_none() {
            out.push(violation(None, Some(name), "default feature missing from info.json features"));
        }
    }
    let source = match LeRobotSource::open(root, &OpenOptions::default()) {
        Ok(s) => s,
        Err(e) => {
            out.push(violation(None, None, e.to_string()));
            return Ok(out);
        }
    };
    let episodes = &source.episodes;
    let n = episodes.len() as u64;
    let frames: u64 = episodes.iter().map(|e| e.length as u64).sum();
    let total = |k: &str| info.total(k);
    if total("total_episodes") != Some(n) {
        out.push(violation(
            None,
            Some("total_episodes"),
            format!("info.json says {}, the episode table has {n} rows", shown(total("total_episodes"))),
        ));
    }
    if total("total_frames") != Some(frames) {
        out.push(violation(
            None,
            Some("total_frames"),
            format!("info.json says {}, the episode lengths sum to {frames}", shown(total("total_frames"))),
        ));
    }
    if total("total_tasks") != Some(source.tasks.len() as u64) {
        out.push(violation(
            None,
            Some("total_tasks"),
            format!("info.json says {}, the task table has {} rows", shown(total("total_tasks")), source.tasks.len()),
        ));
    }
    let train = info.raw.get("splits").and_then(|s| s.get("train")).and_then(|v| v.as_str()).map(str::to_string);
    if train.as_deref() != Some(&format!("0:{n}")) {
        out.push(violation(
            None,
            Some("splits.train"),
            format!(
                "{}, expected \"0:{n}\"",
                train.as_deref().map(|t| format!("\"{t}\"")).unwrap_or_else(|| "missing".into())
            ),
        ));
    }
    if info.version == Version::V21 && total("total_videos") != Some(info.video_keys().len() as u64 * n) {
        out.push(violation(
            None,
            Some("total_videos"),
            format!(
                "info.json says {}, {} cameras x {n} episodes = {}",
                shown(total("total_videos")),
                info.video_keys().len(),
                info.video_keys().len() as u64 * n
            ),
        ));
    }
    // Stats for every non-string feature (§11.9): the global file in v2.0 / v3.0, per episode
    // in v2.1 (its stats.json is optional).
    let numeric: Vec<&str> = info.features.iter().filter(|f| f.dtype != "string").map(|f| f.name.as_str()).collect();
    match (&source.global_stats, info.version) {
        (None, Version::V21) => {}
        (None, _) => out.push(violation(None, Some("meta/stats.json"), "missing")),
        (Some(stats), _) => {
            for name in &numeric {
                if !stats.contains_key(*name) {
                    out.push(violation(None, Some(name), "no entry in meta/stats.json"));
                }
            }
        }
    }
    let task_texts: BTreeSet<&String> = source.tasks.values().collect();
    let mut expected_from = 0i64;
    let mut last_video_end: BTreeMap<(String, i64, i64), f64> = BTreeMap::new();
    let tolerance = 1.0 / info.fps as f64 + 1e-4;
    for (position, meta) in episodes.iter().enumerate() {
        let e = Some(meta.episode_index);
        if meta.episode_index != position as i64 {
            out.push(violation(
                e,
                Some("episode_index"),
                format!("at row {position}: episodes must be numbered 0..N-1 in order"),
            ));
        }
        if meta.from_index != expected_from || meta.to_index - meta.from_index != meta.length as i64 {
            out.push(violation(
                e,
                Some("dataset_from_index"),
                format!(
                    "index range [{}, {}) for length {}; expected to start at {expected_from}",
                    meta.from_index, meta.to_index, meta.length
                ),
            ));
        }
        expected_from = meta.from_index + meta.length as i64;
        for t in &meta.tasks {
            if !task_texts.contains(t) {
                out.push(violation(e, Some("tasks"), format!("task {t:?} is not in the task table")));
            }
        }
        for key in info.video_keys() {
            let file = match source.video_file(meta, key) {
                Ok(f) => f,
                Err(err) => {
                    out.push(violation(e, Some(key), err.message));
                    continue;
                }
            };
            if !file.is_file() {
                out.push(violation(e, Some(key), format!("missing video file {}", file.display())));
                continue;
            }
            if info.version == Version::V30 {
                let span = &meta.videos[key];
                if span.from_timestamp.partial_cmp(&span.to_timestamp) != Some(std::cmp::Ordering::Less) {
                    out.push(violation(
                        e,
                        Some(key),
                        format!(
                            "from_timestamp {} is not before to_timestamp {}",
                            span.from_timestamp, span.to_timestamp
                        ),
                    ));
                }
                let expected = meta.length as f64 / info.fps as f64;
                if ((span.to_timestamp - span.from_timestamp) - expected).abs() > tolerance {
                    out.push(violation(
                        e,
                        Some(key),
                        format!(
                            "video span {:.4} s for {} frames ({expected:.4} s)",
                            span.to_timestamp - span.from_timestamp,
                            meta.length
                        ),
                    ));
                }
                let slot = (key.to_string(), span.chunk_index, span.file_index);
                if let Some(&end) = last_video_end.get(&slot) {
                    if span.from_timestamp + 1e-4 < end {
                        out.push(violation(
                            e,
                            Some(key),
                            format!(
                                "starts at {:.4} s, before the previous episode in the file ends ({end:.4} s)",
                                span.from_timestamp
                            ),
                        ));
                    }
                }
                last_video_end.insert(slot, span.to_timestamp);
                if let Ok(stream) = scizor_video::probe(&file) {
                    let duration = stream.frame_count as f64 / info.fps as f64;
                    if span.to_timestamp > duration + tolerance {
                        out.push(violation(
                            e,
                            Some(key),
                            format!(
                                "to_timestamp {:.4} s is past the video's end ({duration:.4} s)",
                                span.to_timestamp
                            ),
                        ));
                    }
                }
            } else if let Ok(stream) = scizor_video::probe(&file) {
                if (stream.frame_count as usize) < meta.length {
                    out.push(violation(
                        e,
                        Some(key),
                        format!("{} video frames for {} rows", stream.frame_count, meta.length),
                    ));
                }
            }
        }
        match source.episode_rows(position) {
            Err(err) => out.push(violation(e, None, err.to_string())),
            Ok(rows) => {
                let ints = |name: &str| -> Option<Vec<f64>> {
                    match column_from_arrow(rows.column_by_name(name)?.as_ref()) {
                        Ok(Column::Numeric(c)) => Some(c.to_f64()),
                        _ => None,
                    }
                };
                for feature in &info.features {
                    if !feature.is_video() && rows.column_by_name(&feature.name).is_none() {
                        out.push(violation(
                            e,
                            Some(&feature.name),
                            "declared in info.json but missing from the data file",
                        ));
                    }
                    if feature.is_video() && rows.column_by_name(&feature.name).is_some() {
                        out.push(violation(e, Some(&feature.name), "a video feature is stored as a data column"));
                    }
                }
                if let Some(frame_index) = ints("frame_index") {
                    if frame_index.iter().enumerate().any(|(i, &f)| f != i as f64) {
                        out.push(violation(e, Some("frame_index"), "does not run 0..length-1"));
                    }
                }
                if let Some(index) = ints("index") {
                    if index.iter().enumerate().any(|(i, &v)| v != (meta.from_index + i as i64) as f64) {
                        out.push(violation(
                            e,
                            Some("index"),
                            format!("does not run {}..{}", meta.from_index, meta.to_index),
                        ));
                    }
                }
                if let (Some(ts), Some(fi)) = (ints("timestamp"), ints("frame_index")) {
                    let base = ts.first().copied().unwrap_or(0.0);
                    if let Some(i) = ts.iter().zip(&fi).position(|(t, f)| (t - base - f / info.fps as f64).abs() > 1e-4)
                    {
                        out.push(violation(
                            e,
                            Some("timestamp"),
                            format!("frame {i}: {} s is not frame_index / fps", ts[i]),
                        ));
                    }
                }
                if let Some(tasks) = ints("task_index") {
                    if let Some(bad) = tasks.iter().find(|t| !source.tasks.contains_key(&(**t as i64))) {
                        out.push(violation(e, Some("task_index"), format!("{bad} is not in the task table")));
                    }
                }
            }
        }
    }
    Ok(out)
}

fn shown(value: Option<u64>) -> String {
    value.map(|v| v.to_string()).unwrap_or_else(|| "nothing".into())
}
