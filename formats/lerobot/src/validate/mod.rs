//! `validate` for LeRobot: the invariants of reference §11 and what lerobot's loader and its
//! users rely on beyond them (statistics that describe the data, timestamps on the fps grid,
//! videos as long as their rows, continuous indexes, referenced tasks), each finding with a
//! code of [`CHECKS`]; and `validate --fix` ([`fix`]).
//!
//! Everything is checked from the files (info.json against the tables, the tables against
//! the data, the episode table against the videos); a check that cannot run because an
//! earlier file is unreadable is reported once, not as a cascade.

mod codes;
mod episodes;
mod fix;
mod stats;

use std::collections::BTreeSet;
use std::path::Path;

use scizor_episode::{DriverError, Finding, OpenOptions};

use crate::meta::{Info, Version, DEFAULT_FEATURES, INFO_FILE, STATS_JSON};
use crate::source::LeRobotSource;
pub use codes::CHECKS;
use codes::*;
pub use fix::fix;

/// What the data say the info.json totals should be.
pub(crate) struct Totals {
    pub episodes: u64,
    pub frames: u64,
    pub tasks: u64,
    pub videos: u64,
}

impl Totals {
    fn of(source: &LeRobotSource) -> Totals {
        let n = source.episodes.len() as u64;
        Totals {
            episodes: n,
            frames: source.episodes.iter().map(|e| e.length as u64).sum(),
            tasks: source.tasks.len() as u64,
            videos: source.info.video_keys().len() as u64 * n,
        }
    }
}

pub fn validate(root: &Path) -> Result<Vec<Finding>, DriverError> {
    let info_file = root.join(INFO_FILE);
    let info = match Info::read(root) {
        Ok(i) => i,
        Err(e) => return Ok(vec![INFO.found(e.message).file(&info_file).maybe_key(e.location.key)]),
    };
    let mut out = Vec::new();
    for name in DEFAULT_FEATURES {
        if info.feature(name).is_none() {
            out.push(
                DEFAULT_FEATURE.found("default feature missing from info.json features").file(&info_file).key(name),
            );
        }
    }
    let source = match LeRobotSource::open(root, &OpenOptions::default()) {
        Ok(s) => s,
        Err(e) => {
            out.push(TABLES.at(e));
            return Ok(out);
        }
    };
    check_totals(&source, &mut out);
    check_stats_entries(&source, &mut out);
    check_tasks_referenced(&source, &mut out);
    let recomputed = episodes::check(&source, &mut out);
    stats::compare(&source, &recomputed, &mut out);
    Ok(out)
}

fn check_totals(source: &LeRobotSource, out: &mut Vec<Finding>) {
    let info = &source.info;
    let file = source.root.join(INFO_FILE);
    let expected = Totals::of(source);
    let mut total = |check: &codes::Check, key: &str, want: u64, what: String| {
        let stored = info.total(key);
        if stored != Some(want) {
            let shown = stored.map_or("nothing".to_string(), |v| v.to_string());
            out.push(check.found(format!("info.json says {shown}, {what}")).file(&file).key(key));
        }
    };
    total(
        &TOTAL_EPISODES,
        "total_episodes",
        expected.episodes,
        format!("the episode table has {} rows", expected.episodes),
    );
    total(&TOTAL_FRAMES, "total_frames", expected.frames, format!("the episode lengths sum to {}", expected.frames));
    total(&TOTAL_TASKS, "total_tasks", expected.tasks, format!("the task table has {} rows", expected.tasks));
    if info.version == Version::V21 {
        let cameras = info.video_keys().len();
        total(
            &TOTAL_VIDEOS,
            "total_videos",
            expected.videos,
            format!("{cameras} cameras x {} episodes = {}", expected.episodes, expected.videos),
        );
    }
    let n = expected.episodes;
    let train = info.raw.get("splits").and_then(|s| s.get("train")).and_then(|v| v.as_str()).map(str::to_string);
    if train.as_deref() != Some(&format!("0:{n}")) {
        let shown = train.as_deref().map(|t| format!("\"{t}\"")).unwrap_or_else(|| "missing".into());
        out.push(SPLITS.found(format!("{shown}, expected \"0:{n}\"")).file(&file).key("splits.train"));
    }
}

/// Stats for every non-string feature (§11.9): the global file in v2.0 / v3.0, per episode
/// in v2.1 (its stats.json is optional).
fn check_stats_entries(source: &LeRobotSource, out: &mut Vec<Finding>) {
    let file = source.root.join(STATS_JSON);
    match (&source.global_stats, source.info.version) {
        (None, Version::V21) => {}
        (None, _) => out.push(STATS_MISSING.found("missing").file(&file)),
        (Some(stats), _) => {
            for feature in source.info.features.iter().filter(|f| f.dtype != "string") {
                if !stats.contains_key(&feature.name) {
                    out.push(STATS_ENTRY.found("no entry in meta/stats.json").file(&file).key(&feature.name));
                }
            }
        }
    }
}

/// Every task of the task table is some episode's task (an unreferenced one is harmless
/// but usually a sign of a dataset edited by hand or trimmed without its tables).
fn check_tasks_referenced(source: &LeRobotSource, out: &mut Vec<Finding>) {
    let used: BTreeSet<&String> = source.episodes.iter().flat_map(|e| &e.tasks).collect();
    for (index, task) in &source.tasks {
        if !used.contains(task) {
            out.push(TASK_UNUSED.found(format!("task {index} ({task:?}) is no episode's task")).key("tasks"));
        }
    }
}
