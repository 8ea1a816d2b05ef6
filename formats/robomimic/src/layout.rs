//! The robomimic file layout: which groups are demos, in which order, and which datasets of
//! a demo are per-step (sliced on a cut), per-chunk (SCIZOR dedup rows) or per-episode.

use std::path::Path;

use hdf5::{Dataset, Group};
use scizor_episode::DriverError;

/// Per-chunk SCIZOR arrays and per-episode arrays whose first dimension can coincide with
/// the demo length (format-robomimic-hdf5.md §7); everything else whose first dimension is
/// `num_samples` is per-step.
pub const PER_CHUNK_NAMES: &[&str] = &["max_sim", "max_sim_idx", "density", "density_idx"];
pub const PER_EPISODE_NAMES: &[&str] = &["src_demo_inds"];

/// The per-step dataset marking samples (1) and context (0) in pruned outputs.
pub const SAMPLE_MASK: &str = "scizor_sample_mask";
/// Per-step removal reasons written by `--mode mask`.
pub const REMOVAL_REASON: &str = "scizor_removal_reason";
/// Datasets robomimic always reads per step; a row count other than `num_samples` there is
/// an inconsistent file, not a per-episode array.
pub fn must_be_per_step(path: &str) -> bool {
    ["actions", "rewards", "dones", "states", SAMPLE_MASK, REMOVAL_REASON, "subop_score"].contains(&path)
        || ["obs/", "next_obs/", "action_dict/"].iter().any(|p| path.starts_with(p))
}

pub const PROVENANCE_ATTRS: &[&str] = &["scizor_source_demo", "scizor_source_start", "scizor_source_end"];

/// One `data/demo_<i>` group.
#[derive(Clone, Debug, PartialEq)]
pub struct Demo {
    pub name: String,
    pub number: u64,
    pub num_samples: usize,
}

/// The integer suffix robomimic sorts demos by; None when the name is not `demo_<int>`.
pub fn demo_number(name: &str) -> Option<u64> {
    let digits = name.strip_prefix("demo_")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

pub fn h5_error(file: &Path, what: &str, err: impl std::fmt::Display) -> DriverError {
    DriverError::new(file, format!("{what}: {err}"))
}

/// Lists the demos under `data`, sorted by integer suffix as robomimic's SequenceDataset
/// does. Members of `data` that are not groups are returned separately (copied verbatim).
pub fn list_demos(file: &Path, data: &Group) -> Result<(Vec<Demo>, Vec<String>), DriverError> {
    let names = data.member_names().map_err(|e| h5_error(file, "listing /data", e))?;
    let mut demos = Vec::new();
    let mut others = Vec::new();
    for name in names {
        let Ok(group) = data.group(&name) else {
            others.push(name);
            continue;
        };
        let number = demo_number(&name).ok_or_else(|| {
            DriverError::new(file, "group under /data is not named demo_<int>, which robomimic requires")
                .episode(name.clone())
        })?;
        let num_samples = read_num_samples(file, &name, &group)?;
        demos.push(Demo { name, number, num_samples });
    }
    demos.sort_by_key(|d| d.number);
    Ok((demos, others))
}

pub fn read_num_samples(file: &Path, demo: &str, group: &Group) -> Result<usize, DriverError> {
    let attr = group.attr("num_samples").map_err(|_| {
        DriverError::new(file, "missing attribute num_samples (robomimic reads the demo length from it)")
            .episode(demo)
            .key("num_samples")
    })?;
    let value: i64 = attr.read_scalar().map_err(|e| {
        DriverError::new(file, format!("num_samples is not an integer scalar: {e}")).episode(demo).key("num_samples")
    })?;
    usize::try_from(value).map_err(|_| {
        DriverError::new(file, format!("num_samples is negative ({value})")).episode(demo).key("num_samples")
    })
}

/// How a dataset of a demo behaves when the demo is cut.
#[allow(clippy::enum_variant_names)] // "per step / chunk / episode" is how the format docs say it
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    PerStep,
    PerChunk,
    PerEpisode,
}

/// A dataset inside a demo, with its path relative to the demo group.
#[derive(Clone, Debug)]
pub struct Member {
    pub path: String,
    pub dataset: Dataset,
    pub shape: Vec<usize>,
    pub role: Role,
}

/// Every dataset of a demo, recursing into groups (obs, next_obs, action_dict, datagen_info,
/// `states` when it is a group), classified for cutting. Group paths come back separately so
/// a writer can recreate them with their attributes.
pub fn walk_demo(file: &Path, demo: &Demo, group: &Group) -> Result<(Vec<Member>, Vec<String>), DriverError> {
    let (members, groups, mut problems) = walk_demo_reporting(file, demo, group)?;
    match problems.is_empty() {
        true => Ok((members, groups)),
        false => Err(problems.remove(0)),
    }
}

/// A demo's datasets, its group paths, and the inconsistencies found on the way.
pub type DemoTree = (Vec<Member>, Vec<String>, Vec<DriverError>);

/// Like `walk_demo`, but inconsistent datasets are collected rather than fatal, so
/// `validate` can list every one.
pub fn walk_demo_reporting(file: &Path, demo: &Demo, group: &Group) -> Result<DemoTree, DriverError> {
    let mut members = Vec::new();
    let mut groups = Vec::new();
    let mut problems = Vec::new();
    walk(file, demo, group, "", &mut members, &mut groups, &mut problems)?;
    Ok((members, groups, problems))
}

fn walk(
    file: &Path,
    demo: &Demo,
    group: &Group,
    prefix: &str,
    members: &mut Vec<Member>,
    groups: &mut Vec<String>,
    problems: &mut Vec<DriverError>,
) -> Result<(), DriverError> {
    let names = group
        .member_names()
        .map_err(|e| h5_error(file, "listing a group", e).episode(demo.name.clone()).key(prefix.to_string()))?;
    for name in names {
        let path = if prefix.is_empty() { name.clone() } else { format!("{prefix}/{name}") };
        if let Ok(sub) = group.group(&name) {
            groups.push(path.clone());
            walk(file, demo, &sub, &path, members, groups, problems)?;
            continue;
        }
        let dataset = group.dataset(&name).map_err(|e| {
            h5_error(file, "cannot open (a link to a missing or unsupported object?)", e)
                .episode(demo.name.clone())
                .key(path.clone())
        })?;
        let shape = dataset.shape();
        if must_be_per_step(&path) && shape.first() != Some(&demo.num_samples) {
            problems.push(
                DriverError::new(
                    file,
                    format!("has {} rows but num_samples is {}", shape.first().copied().unwrap_or(0), demo.num_samples),
                )
                .episode(demo.name.clone())
                .key(path),
            );
            continue;
        }
        let top_level = prefix.is_empty();
        let role = if top_level && PER_CHUNK_NAMES.contains(&name.as_str()) {
            Role::PerChunk
        } else if PER_EPISODE_NAMES.contains(&name.as_str()) {
            Role::PerEpisode
        } else if shape.first() == Some(&demo.num_samples) {
            Role::PerStep
        } else {
            Role::PerEpisode
        };
        members.push(Member { path, dataset, shape, role });
    }
    Ok(())
}

/// The control frequency: `env_args.env_kwargs.control_freq` when present, else robosuite's
/// 20 Hz (the frequency the SCIZOR reference assumes for every robomimic file).
pub fn control_frequency(env_args: Option<&str>) -> (f64, String) {
    let parsed = env_args.and_then(|s| serde_json::from_str::<serde_json::Value>(s).ok());
    let freq = parsed
        .as_ref()
        .and_then(|v| v.get("env_kwargs"))
        .and_then(|k| k.get("control_freq"))
        .and_then(|f| f.as_f64())
        .filter(|f| f.is_finite() && *f > 0.0);
    match freq {
        Some(f) => (f, "env_args.env_kwargs.control_freq".into()),
        None => (20.0, "robosuite default (no env_args.env_kwargs.control_freq)".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_numbers_follow_robomimic() {
        assert_eq!(demo_number("demo_0"), Some(0));
        assert_eq!(demo_number("demo_10"), Some(10));
        assert_eq!(demo_number("demo_"), None);
        assert_eq!(demo_number("demo_1a"), None);
        assert_eq!(demo_number("traj_1"), None);
    }

    #[test]
    fn control_frequency_prefers_env_args() {
        let (f, from) = control_frequency(Some(r#"{"env_kwargs": {"control_freq": 15}}"#));
        assert_eq!(f, 15.0);
        assert!(from.contains("control_freq"));
        assert_eq!(control_frequency(Some("not json")).0, 20.0);
        assert_eq!(control_frequency(None).0, 20.0);
    }
}
