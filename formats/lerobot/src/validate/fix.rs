//! `validate --fix` for LeRobot: a copy of the dataset with what the data determine rewritten
//! (info.json's totals and train split, meta/stats.json's numeric entries). Parquet files,
//! videos and every other file are copied byte for byte; camera stats are kept as stored
//! (recomputing them means decoding frames, which is a conversion's job).

use std::path::Path;

use scizor_episode::{DriverError, FixReport, OpenOptions};
use serde_json::{Map, Value};

use super::codes::*;
use super::{episodes, stats, Totals};
use crate::meta::{self, Version, INFO_FILE, STATS_JSON};
use crate::source::LeRobotSource;

pub fn fix(root: &Path, output: &Path) -> Result<FixReport, DriverError> {
    let source = LeRobotSource::open(root, &OpenOptions::default())?;
    let recomputed = episodes::recompute(&source);
    copy_tree(root, output)?;
    let mut report = FixReport::default();
    fix_totals(&source, output, &mut report)?;
    if let Some(computed) = stats::global(&recomputed) {
        fix_stats(&source, &computed, output, &mut report)?;
    }
    Ok(report)
}

fn fix_totals(source: &LeRobotSource, output: &Path, report: &mut FixReport) -> Result<(), DriverError> {
    let totals = Totals::of(source);
    let mut info = source.info.raw.clone();
    let mut set = |check: &Check, key: &str, value: u64| {
        if source.info.total(key) != Some(value) {
            report
                .add(check, format!("{key} {} -> {value}", info.get(key).map_or("missing".into(), |v| v.to_string())));
            info.insert(key.to_string(), Value::from(value));
        }
    };
    set(&TOTAL_EPISODES, "total_episodes", totals.episodes);
    set(&TOTAL_FRAMES, "total_frames", totals.frames);
    set(&TOTAL_TASKS, "total_tasks", totals.tasks);
    if source.info.version == Version::V21 {
        set(&TOTAL_VIDEOS, "total_videos", totals.videos);
    }
    let train = format!("0:{}", totals.episodes);
    let splits = info.entry("splits").or_insert_with(|| Value::Object(Map::new()));
    if let Value::Object(splits) = splits {
        if splits.get("train").and_then(Value::as_str) != Some(train.as_str()) {
            let before = splits.get("train").map_or("missing".into(), |v| v.to_string());
            splits.insert("train".into(), Value::from(train.clone()));
            report.add(&SPLITS, format!("splits.train {before} -> \"{train}\""));
        }
    }
    if !report.fixed.is_empty() {
        meta::write_json(&output.join(INFO_FILE), &Value::Object(info))?;
    }
    Ok(())
}

/// Rewrites the numeric features' entries of stats.json that are missing or differ from the
/// recomputed ones (v2.1 datasets, whose stats.json is optional, get one only if they had one).
fn fix_stats(
    source: &LeRobotSource,
    computed: &std::collections::BTreeMap<String, crate::stats::FeatureStats>,
    output: &Path,
    report: &mut FixReport,
) -> Result<(), DriverError> {
    let path = source.root.join(STATS_JSON);
    let mut stored: Map<String, Value> = match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text).map_err(|e| DriverError::new(&path, format!("not valid JSON: {e}")))?,
        Err(_) if source.info.version == Version::V21 => return Ok(()),
        Err(_) => {
            report.add(&STATS_MISSING, "meta/stats.json written from the data");
            Map::new()
        }
    };
    let mut changed = stored.is_empty();
    for (name, stats) in computed {
        let current = source.global_stats.as_ref().and_then(|g| g.get(name));
        match current {
            None => report.add(&STATS_ENTRY, format!("{name}: entry written")),
            Some(s) => match stats::difference(s, stats) {
                Some(what) => report.add(&GLOBAL_STATS, format!("{name}: recomputed ({what})")),
                None => continue,
            },
        }
        stored.insert(name.clone(), stats.to_json());
        changed = true;
    }
    if changed {
        meta::write_json(&output.join(STATS_JSON), &Value::Object(stored))?;
    }
    Ok(())
}

fn copy_tree(from: &Path, to: &Path) -> Result<(), DriverError> {
    std::fs::create_dir_all(to).map_err(|e| DriverError::new(to, format!("cannot create: {e}")))?;
    let entries = std::fs::read_dir(from).map_err(|e| DriverError::new(from, format!("cannot list: {e}")))?;
    for entry in entries {
        let entry = entry.map_err(|e| DriverError::new(from, format!("cannot list: {e}")))?;
        let (source, target) = (entry.path(), to.join(entry.file_name()));
        if source.is_dir() {
            copy_tree(&source, &target)?;
        } else {
            std::fs::copy(&source, &target)
                .map_err(|e| DriverError::new(&target, format!("cannot copy {}: {e}", source.display())))?;
        }
    }
    Ok(())
}
