//! The invariants a robomimic file must hold for robomimic's SequenceDataset (and for the
//! SCIZOR provenance our pruned outputs add), reported as a list rather than the first crash.

use std::collections::HashSet;
use std::path::Path;

use scizor_episode::{DriverError, Violation};

use crate::h5;
use crate::layout::{self, SAMPLE_MASK};
use crate::source::{open_file, read_masks};

fn violation(episode: Option<&str>, key: Option<&str>, message: String) -> Violation {
    Violation { episode: episode.map(str::to_string), key: key.map(str::to_string), message }
}

pub fn validate(path: &Path) -> Result<Vec<Violation>, DriverError> {
    let file = open_file(path)?;
    let mut out = Vec::new();
    let Ok(data) = file.group("data") else {
        return Ok(vec![violation(None, Some("data"), "no /data group".into())]);
    };
    let mut demos = Vec::new();
    for name in data.member_names().map_err(|e| layout::h5_error(path, "listing /data", e))? {
        let Ok(group) = data.group(&name) else { continue };
        let Some(number) = layout::demo_number(&name) else {
            out.push(violation(Some(&name), None, "group under /data is not named demo_<int>".into()));
            continue;
        };
        let num_samples = match layout::read_num_samples(path, &name, &group) {
            Ok(n) => n,
            Err(e) => {
                out.push(violation(Some(&name), Some("num_samples"), e.message));
                continue;
            }
        };
        let demo = layout::Demo { name: name.clone(), number, num_samples };
        check_demo(path, &demo, &group, &mut out);
        demos.push(demo);
    }
    let sum: usize = demos.iter().map(|d| d.num_samples).sum();
    match data.attr("total").and_then(|a| a.read_scalar::<i64>()) {
        Ok(total) if total == sum as i64 => {}
        Ok(total) => {
            out.push(violation(None, Some("data/total"), format!("total is {total} but the demos hold {sum} samples")))
        }
        Err(_) => out.push(violation(None, Some("data/total"), "missing or non-integer attribute total".into())),
    }
    if let Ok(env_args) = h5::read_string_attr(&data, "env_args") {
        if serde_json::from_str::<serde_json::Value>(&env_args).is_err() {
            out.push(violation(None, Some("data/env_args"), "env_args is not valid JSON".into()));
        }
    }
    check_masks(path, &file, &demos, &mut out)?;
    Ok(out)
}

fn check_demo(path: &Path, demo: &layout::Demo, group: &hdf5::Group, out: &mut Vec<Violation>) {
    let name = Some(demo.name.as_str());
    let (members, _) = match layout::walk_demo_reporting(path, demo, group) {
        Ok((members, groups, problems)) => {
            for p in problems {
                out.push(violation(name, p.location.key.as_deref(), p.message));
            }
            (members, groups)
        }
        Err(e) => {
            out.push(violation(name, e.location.key.as_deref(), e.message));
            return;
        }
    };
    if !members.iter().any(|m| m.path == "actions") {
        out.push(violation(name, Some("actions"), "missing dataset actions".into()));
    }
    let obs: HashSet<&str> = members.iter().filter_map(|m| m.path.strip_prefix("obs/")).collect();
    let next: HashSet<&str> = members.iter().filter_map(|m| m.path.strip_prefix("next_obs/")).collect();
    if !next.is_empty() {
        for key in obs.symmetric_difference(&next) {
            out.push(violation(name, Some(key), "present in only one of obs and next_obs".into()));
        }
    }
    if let Ok(ds) = group.dataset(SAMPLE_MASK) {
        if let Ok(values) = ds.read_raw::<u8>() {
            if values.iter().any(|v| *v > 1) {
                out.push(violation(name, Some(SAMPLE_MASK), "values other than 0 and 1".into()));
            }
        }
        let start = group.attr("scizor_source_start").and_then(|a| a.read_scalar::<i64>());
        let end = group.attr("scizor_source_end").and_then(|a| a.read_scalar::<i64>());
        if let (Ok(s), Ok(e)) = (start, end) {
            if e - s != demo.num_samples as i64 {
                out.push(violation(
                    name,
                    Some("scizor_source_end"),
                    format!("source range [{s}, {e}) does not match num_samples {}", demo.num_samples),
                ));
            }
        }
    }
}

fn check_masks(
    path: &Path,
    file: &hdf5::File,
    demos: &[layout::Demo],
    out: &mut Vec<Violation>,
) -> Result<(), DriverError> {
    let names: HashSet<&str> = demos.iter().map(|d| d.name.as_str()).collect();
    let masks = match read_masks(path, file) {
        Ok(m) => m,
        Err(e) => {
            out.push(violation(None, e.location.key.as_deref(), e.message));
            return Ok(());
        }
    };
    for (key, listed) in &masks {
        let mut seen = HashSet::new();
        for demo in listed {
            if !names.contains(demo.as_str()) {
                out.push(violation(None, Some(&format!("mask/{key}")), format!("names {demo}, which does not exist")));
            }
            if !seen.insert(demo) {
                out.push(violation(None, Some(&format!("mask/{key}")), format!("lists {demo} twice")));
            }
        }
    }
    let find = |k: &str| masks.iter().find(|(name, _)| name == k).map(|(_, v)| v);
    for (train_key, valid_key) in
        masks.iter().filter_map(|(k, _)| k.strip_suffix("train").map(|stem| (k.clone(), format!("{stem}valid"))))
    {
        if let (Some(train), Some(valid)) = (find(&train_key), find(&valid_key)) {
            let train: HashSet<&String> = train.iter().collect();
            for demo in valid.iter().filter(|d| train.contains(d)) {
                out.push(violation(
                    Some(demo),
                    Some(&format!("mask/{valid_key}")),
                    format!("in both {train_key} and {valid_key}; robomimic requires them disjoint"),
                ));
            }
        }
    }
    Ok(())
}
