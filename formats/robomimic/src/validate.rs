//! `validate` for robomimic: the invariants robomimic's SequenceDataset relies on (and the
//! SCIZOR provenance our pruned outputs add), beyond them the actions' shape and range, each
//! finding with a code of [`CHECKS`]; and `validate --fix`, which rewrites the lengths and
//! totals the data determine.

use std::collections::HashSet;
use std::path::Path;

use scizor_episode::{Check, DriverError, Finding, FixReport};

use crate::h5;
use crate::layout::{self, SAMPLE_MASK};
use crate::source::{open_file, read_masks};

pub const NO_DATA: Check = Check::error(
    "RM001",
    "the file opens as HDF5 and has a /data group",
    "a truncated or damaged HDF5 file, or not a robomimic file (demos live under /data/demo_<n>)",
);
pub const DEMO_NAME: Check = Check::error(
    "RM002",
    "every group under /data is named demo_<int>",
    "robomimic sorts demos by the integer after demo_; rename or remove the group",
);
pub const NUM_SAMPLES: Check = Check::error(
    "RM003",
    "every demo has an integer num_samples attribute",
    "set /data/demo_N.attrs['num_samples'] to the demo's length",
);
pub const ROWS: Check = Check::error("RM004", "per-step datasets have num_samples rows", "`validate --fix` sets num_samples when every per-step dataset of the demo agrees on one length; otherwise re-export the demo").fixable();
pub const UNREADABLE: Check = Check::error(
    "RM005",
    "every dataset of a demo opens",
    "the file is damaged or links to a missing object; re-export it",
);
pub const NO_ACTIONS: Check = Check::error(
    "RM006",
    "every demo has actions",
    "robomimic trains on /data/demo_N/actions; add it or drop the demo",
);
pub const OBS_NEXT_OBS: Check = Check::error(
    "RM007",
    "obs and next_obs have the same keys",
    "re-export with the same observation keys in obs and next_obs",
);
pub const SAMPLE_MASK_VALUES: Check =
    Check::error("RM008", "scizor_sample_mask holds only 0 and 1", "re-run prune on the original file");
pub const SOURCE_RANGE: Check =
    Check::error("RM009", "a pruned demo's source range matches num_samples", "re-run prune on the original file");
pub const TOTAL: Check =
    Check::error("RM010", "data.attrs['total'] is the sum of num_samples", "`validate --fix` rewrites total").fixable();
pub const TOTAL_MISSING: Check =
    Check::error("RM011", "data.attrs['total'] exists and is an integer", "`validate --fix` writes total").fixable();
pub const ENV_ARGS: Check = Check::warning(
    "RM012",
    "data.attrs['env_args'] is JSON",
    "robomimic's EnvUtils parse env_args with json.loads; rewrite it as JSON",
);
pub const MASKS_UNREADABLE: Check = Check::error(
    "RM013",
    "every /mask dataset is an array of strings",
    "rewrite the filter key as an array of demo names (bytes or str)",
);
pub const MASK_UNKNOWN_DEMO: Check = Check::error(
    "RM014",
    "filter keys name existing demos",
    "remove the name from the filter key (a pruned file drops demos: rewrite the masks)",
);
pub const MASK_DUPLICATE: Check = Check::warning(
    "RM015",
    "a filter key names a demo once",
    "remove the repeated name; robomimic would sample that demo twice as often",
);
pub const TRAIN_VALID_OVERLAP: Check = Check::error(
    "RM016",
    "train and valid filter keys are disjoint",
    "a demo in both leaks validation data into training; remove it from one",
);
pub const ACTION_SHAPE: Check = Check::error(
    "RM020",
    "actions are two-dimensional, (num_samples, action_dim)",
    "robomimic expects one action vector per step",
);
pub const ACTION_FINITE: Check =
    Check::error("RM021", "actions are finite", "NaN or infinite actions poison training; drop or repair the steps");
pub const ACTION_RANGE: Check = Check::warning("RM022", "delta actions lie in the controller's input range", "robosuite clips delta actions to input_min..input_max (default -1..1); values outside were not executed as recorded");
pub const ACTION_WIDTH: Check = Check::error(
    "RM023",
    "every demo has the same action dimension",
    "a policy has one action head; re-export the demos with one controller",
);

/// Every code robomimic's validate reports.
pub static CHECKS: &[Check] = &[
    NO_DATA,
    DEMO_NAME,
    NUM_SAMPLES,
    ROWS,
    UNREADABLE,
    NO_ACTIONS,
    OBS_NEXT_OBS,
    SAMPLE_MASK_VALUES,
    SOURCE_RANGE,
    TOTAL,
    TOTAL_MISSING,
    ENV_ARGS,
    MASKS_UNREADABLE,
    MASK_UNKNOWN_DEMO,
    MASK_DUPLICATE,
    TRAIN_VALID_OVERLAP,
    ACTION_SHAPE,
    ACTION_FINITE,
    ACTION_RANGE,
    ACTION_WIDTH,
];

/// One demo as validate saw it.
struct Checked {
    name: String,
    num_samples: usize,
    /// The length every per-step dataset agrees on, when that differs from num_samples.
    agreed_rows: Option<usize>,
    action_dim: Option<usize>,
}

pub fn validate(path: &Path) -> Result<Vec<Finding>, DriverError> {
    Ok(inspect(path)?.0)
}

fn inspect(path: &Path) -> Result<(Vec<Finding>, Vec<Checked>), DriverError> {
    let file = match open_file(path) {
        Ok(file) => file,
        Err(e) => return Ok((vec![NO_DATA.at(e)], vec![])),
    };
    let mut out = Vec::new();
    let Ok(data) = file.group("data") else {
        return Ok((vec![NO_DATA.found("no /data group").file(path).key("data")], vec![]));
    };
    let env_args = h5::read_string_attr(&data, "env_args").ok();
    let range = delta_input_range(env_args.as_deref());
    let mut demos = Vec::new();
    for name in data.member_names().map_err(|e| layout::h5_error(path, "listing /data", e))? {
        let Ok(group) = data.group(&name) else { continue };
        let Some(number) = layout::demo_number(&name) else {
            out.push(DEMO_NAME.found("group under /data is not named demo_<int>").episode(&name));
            continue;
        };
        let num_samples = match layout::read_num_samples(path, &name, &group) {
            Ok(n) => n,
            Err(e) => {
                out.push(NUM_SAMPLES.found(e.message).episode(&name).key("num_samples"));
                continue;
            }
        };
        let demo = layout::Demo { name: name.clone(), number, num_samples };
        demos.push(check_demo(path, &demo, &group, range, &mut out));
    }
    let stored: usize = demos.iter().map(|d| d.num_samples).sum();
    match data.attr("total").and_then(|a| a.read_scalar::<i64>()) {
        Ok(total) if total == stored as i64 => {}
        Ok(total) => out.push(
            TOTAL.found(format!("total is {total} but the demos' num_samples sum to {stored}")).key("data/total"),
        ),
        Err(_) => out.push(TOTAL_MISSING.found("missing or non-integer attribute total").key("data/total")),
    }
    if let Some(args) = &env_args {
        if serde_json::from_str::<serde_json::Value>(args).is_err() {
            out.push(ENV_ARGS.found("env_args is not valid JSON").key("data/env_args"));
        }
    }
    let widths: Vec<(usize, &str)> = demos.iter().filter_map(|d| d.action_dim.map(|w| (w, d.name.as_str()))).collect();
    if let Some(&(first, first_demo)) = widths.first() {
        for &(width, demo) in widths.iter().filter(|(w, _)| *w != first) {
            out.push(
                ACTION_WIDTH
                    .found(format!("action dimension {width}, but {first_demo} has {first}"))
                    .episode(demo)
                    .key("actions"),
            );
        }
    }
    check_masks(path, &file, &demos, &mut out);
    Ok((out, demos))
}

/// The input range of a robosuite delta controller (robosuite scales `input_min..input_max`
/// to the controller's output and clips outside); `None` for absolute control and for files
/// not from robosuite (env_args type other than 1, robomimic's EnvType.ROBOSUITE_TYPE, or no
/// controller), whose actions have no such range.
fn delta_input_range(env_args: Option<&str>) -> Option<(f64, f64)> {
    let parsed: serde_json::Value = serde_json::from_str(env_args?).ok()?;
    let controller = parsed.pointer("/env_kwargs/controller_configs")?;
    if parsed.get("type").is_some_and(|t| t.as_i64() != Some(ROBOSUITE_TYPE)) {
        return None;
    }
    if controller.get("control_delta").and_then(|d| d.as_bool()) == Some(false) {
        return None;
    }
    let bound = |name: &str, default: f64| controller.get(name).and_then(|v| v.as_f64()).unwrap_or(default);
    Some((bound("input_min", -1.0), bound("input_max", 1.0)))
}

/// robomimic's `EnvType.ROBOSUITE_TYPE`.
const ROBOSUITE_TYPE: i64 = 1;

fn check_demo(
    path: &Path,
    demo: &layout::Demo,
    group: &hdf5::Group,
    range: Option<(f64, f64)>,
    out: &mut Vec<Finding>,
) -> Checked {
    let name = demo.name.as_str();
    let mut checked =
        Checked { name: name.to_string(), num_samples: demo.num_samples, agreed_rows: None, action_dim: None };
    let members = match layout::walk_demo_reporting(path, demo, group) {
        Ok((members, _, problems)) => {
            let rows: HashSet<usize> = problems
                .iter()
                .filter_map(|p| p.location.key.as_deref())
                .filter_map(|key| group.dataset(key).ok())
                .filter_map(|ds| ds.shape().first().copied())
                .collect();
            let others_agree = members.iter().filter(|m| layout::must_be_per_step(&m.path)).count() == 0;
            if rows.len() == 1 && others_agree {
                checked.agreed_rows = rows.iter().next().copied();
            }
            for p in problems {
                out.push(ROWS.found(p.message).episode(name).maybe_key(p.location.key));
            }
            members
        }
        Err(e) => {
            out.push(UNREADABLE.found(e.message).episode(name).maybe_key(e.location.key));
            return checked;
        }
    };
    match group.dataset("actions") {
        Err(_) => out.push(NO_ACTIONS.found("missing dataset actions").episode(name).key("actions")),
        Ok(actions) => checked.action_dim = check_actions(&actions, name, range, out),
    }
    let obs: HashSet<&str> = members.iter().filter_map(|m| m.path.strip_prefix("obs/")).collect();
    let next: HashSet<&str> = members.iter().filter_map(|m| m.path.strip_prefix("next_obs/")).collect();
    if !next.is_empty() {
        for key in obs.symmetric_difference(&next) {
            out.push(OBS_NEXT_OBS.found("present in only one of obs and next_obs").episode(name).key(*key));
        }
    }
    if let Ok(ds) = group.dataset(SAMPLE_MASK) {
        if let Ok(values) = ds.read_raw::<u8>() {
            if values.iter().any(|v| *v > 1) {
                out.push(SAMPLE_MASK_VALUES.found("values other than 0 and 1").episode(name).key(SAMPLE_MASK));
            }
        }
        let start = group.attr("scizor_source_start").and_then(|a| a.read_scalar::<i64>());
        let end = group.attr("scizor_source_end").and_then(|a| a.read_scalar::<i64>());
        if let (Ok(s), Ok(e)) = (start, end) {
            if e - s != demo.num_samples as i64 {
                out.push(
                    SOURCE_RANGE
                        .found(format!("source range [{s}, {e}) does not match num_samples {}", demo.num_samples))
                        .episode(name)
                        .key("scizor_source_end"),
                );
            }
        }
    }
    checked
}

/// The action dimension when the actions are a readable 2-D float array.
fn check_actions(ds: &hdf5::Dataset, demo: &str, range: Option<(f64, f64)>, out: &mut Vec<Finding>) -> Option<usize> {
    let shape = ds.shape();
    if shape.len() != 2 {
        out.push(
            ACTION_SHAPE
                .found(format!("shape {shape:?}, expected (num_samples, action_dim)"))
                .episode(demo)
                .key("actions"),
        );
        return None;
    }
    if h5::check_plausible_size(ds).is_err() {
        return Some(shape[1]);
    }
    let Ok(values) = ds.read_raw::<f64>() else { return Some(shape[1]) };
    let width = shape[1].max(1);
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        out.push(
            ACTION_FINITE
                .found(format!("step {} dimension {} is {}", i / width, i % width, values[i]))
                .episode(demo)
                .key("actions"),
        );
    } else if let Some((low, high)) = range {
        let outside = values.iter().filter(|v| **v < low - 1e-6 || **v > high + 1e-6).count();
        if let Some(i) = values.iter().position(|v| *v < low - 1e-6 || *v > high + 1e-6) {
            out.push(
                ACTION_RANGE
                    .found(format!(
                        "{outside} value(s) outside [{low}, {high}], the first at step {} dimension {}: {}",
                        i / width,
                        i % width,
                        values[i]
                    ))
                    .episode(demo)
                    .key("actions"),
            );
        }
    }
    Some(shape[1])
}

fn check_masks(path: &Path, file: &hdf5::File, demos: &[Checked], out: &mut Vec<Finding>) {
    let names: HashSet<&str> = demos.iter().map(|d| d.name.as_str()).collect();
    let masks = match read_masks(path, file) {
        Ok(m) => m,
        Err(e) => {
            out.push(MASKS_UNREADABLE.found(e.message).maybe_key(e.location.key));
            return;
        }
    };
    for (key, listed) in &masks {
        let mut seen = HashSet::new();
        for demo in listed {
            if !names.contains(demo.as_str()) {
                out.push(
                    MASK_UNKNOWN_DEMO.found(format!("names {demo}, which does not exist")).key(format!("mask/{key}")),
                );
            }
            if !seen.insert(demo) {
                out.push(MASK_DUPLICATE.found(format!("lists {demo} twice")).key(format!("mask/{key}")));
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
                out.push(
                    TRAIN_VALID_OVERLAP
                        .found(format!("in both {train_key} and {valid_key}; robomimic requires them disjoint"))
                        .episode(demo)
                        .key(format!("mask/{valid_key}")),
                );
            }
        }
    }
}

/// Copies `path` to `output` and rewrites there what the data determine: a demo's
/// num_samples where all its per-step datasets agree on another length, and `total`.
/// Nothing else changes (the copy is byte for byte before the attributes are rewritten).
pub fn fix(path: &Path, output: &Path) -> Result<FixReport, DriverError> {
    let (findings, demos) = inspect(path)?;
    if let Some(f) = findings.iter().find(|f| f.code == NO_DATA.code || f.code == UNREADABLE.code) {
        return Err(DriverError::new(path, format!("cannot be fixed ({}): {}", f.code, f.message)));
    }
    std::fs::copy(path, output)
        .map_err(|e| DriverError::new(output, format!("cannot copy {}: {e}", path.display())))?;
    let file = hdf5::File::open_rw(output).map_err(|e| layout::h5_error(output, "reopening the copy", e))?;
    let data = file.group("data").map_err(|e| layout::h5_error(output, "opening /data", e))?;
    let mut report = FixReport::default();
    let write = |loc: &hdf5::Location, name: &str, value: usize, what: &str| {
        h5::write_int_attr(loc, name, value as i64)
            .map_err(|e| DriverError::new(output, e.to_string()).key(what.to_string()))
    };
    for demo in &demos {
        if let Some(rows) = demo.agreed_rows {
            let group = data.group(&demo.name).map_err(|e| layout::h5_error(output, "opening the demo", e))?;
            write(&group, "num_samples", rows, "num_samples")?;
            report.add(&ROWS, format!("{}: num_samples {} -> {rows}", demo.name, demo.num_samples));
        }
    }
    let total: usize = demos.iter().map(|d| d.agreed_rows.unwrap_or(d.num_samples)).sum();
    let stored = data.attr("total").and_then(|a| a.read_scalar::<i64>()).ok();
    if stored != Some(total as i64) {
        write(&data, "total", total, "data/total")?;
        let check = if stored.is_some() { &TOTAL } else { &TOTAL_MISSING };
        report.add(check, format!("data/total {} -> {total}", stored.map_or("missing".into(), |s| s.to_string())));
    }
    file.flush().map_err(|e| layout::h5_error(output, "flushing", e))?;
    Ok(report)
}
