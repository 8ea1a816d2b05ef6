//! Shared helpers of the end-to-end tests: the real binary, the real fixtures, the Python
//! reference clients. A test that needs something missing says what and fails.
// Each test binary compiles this module and uses only some of its helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The counts of a curation decision as `prune --json` names them (and `report --json` and the
/// report's deletion table repeat them).
pub const DECISION_COUNTS: [&str; 10] = [
    "transitions_in",
    "transitions_kept",
    "removed_suboptimal",
    "removed_duplicate",
    "removed_both",
    "removed_by_keep_mask",
    "context_frames",
    "frames_written",
    "episodes_in",
    "episodes_out",
];

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn testdata(name: &str) -> PathBuf {
    let path = root().join("testdata").join(name);
    assert!(path.exists(), "{} is missing: run testdata/regenerate.sh", path.display());
    path
}

/// ../shared/fixtures beside the checkout (CI always has it), or SCIZOR_FIXTURES.
pub fn fixture(relative: &str) -> PathBuf {
    let base =
        std::env::var_os("SCIZOR_FIXTURES").map(PathBuf::from).unwrap_or_else(|| root().join("../shared/fixtures"));
    let path = base.join(relative);
    assert!(
        path.exists(),
        "fixture {} not found: the tests read ../shared/fixtures beside the project (or set SCIZOR_FIXTURES)",
        path.display()
    );
    path
}

/// The interop venv made by scripts/test.sh (h5py, numpy, pyarrow), or SCIZOR_PYTHON.
pub fn python() -> PathBuf {
    let path =
        std::env::var_os("SCIZOR_PYTHON").map(PathBuf::from).unwrap_or_else(|| root().join("target/venv/bin/python"));
    assert!(
        path.exists(),
        "{} not found: the interop tests need the venv that scripts/test.sh creates (or set SCIZOR_PYTHON)",
        path.display()
    );
    path
}

pub struct Run {
    pub status: i32,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.stdout).unwrap_or_else(|e| panic!("stdout is not JSON ({e}):\n{}", self.stdout))
    }

    pub fn ok(self) -> Self {
        assert_eq!(self.status, 0, "command failed:\nstdout:\n{}\nstderr:\n{}", self.stdout, self.stderr);
        self
    }
}

fn finish(output: Output) -> Run {
    Run {
        status: output.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
    }
}

/// Runs the scizor-convert binary.
pub fn cli(args: &[&str]) -> Run {
    finish(Command::new(env!("CARGO_BIN_EXE_scizor-convert")).args(args).output().expect("run scizor-convert"))
}

/// Runs one of the reference-library checkers in tests/interop with the venv's Python.
pub fn interop(script: &str, args: &[&str]) -> Run {
    let script = root().join("tests/interop").join(script);
    finish(Command::new(python()).arg(script).args(args).output().expect("run python"))
}

/// tests/interop/check_robomimic.py (h5py).
pub fn h5py_check(args: &[&str]) -> Run {
    interop("check_robomimic.py", args)
}

/// Runs a Python snippet with the venv (h5py, numpy, pyarrow) and returns its stdout.
pub fn python_snippet(code: &str, args: &[&str]) -> Run {
    finish(Command::new(python()).arg("-c").arg(code).args(args).output().expect("run python"))
}

pub fn s(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

/// Files left in a folder, to prove that a failed run wrote nothing.
pub fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

/// Every file under the folder `root`, with its path relative to `root`, sorted by that path.
pub fn files_under(root: &Path) -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap().flatten() {
            let path = entry.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let relative = path.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                out.push((path, relative));
            }
        }
    }
    out.sort_by(|a, b| a.1.cmp(&b.1));
    out
}

/// A topic mapping of the ROS 2 sensor recording (fixtures/mcap/rerun): three numeric topics
/// aligned to /battery_state.
pub const SENSORS_MAPPING: &str = r#"
[time]
reference_topic = "/battery_state"
max_age_ms = 150
[features]
"observation/voltage" = { topic = "/battery_state", field = "voltage" }
"observation/pressure" = { topic = "/fluid_pressure", field = "fluid_pressure" }
"observation/illuminance" = { topic = "/illuminance", field = "illuminance" }
"#;

/// What `validate --json ARGS` found: its exit status and report.
pub struct Diagnosis {
    pub status: i32,
    pub report: serde_json::Value,
}

impl Diagnosis {
    /// The codes of every finding, in report order.
    pub fn codes(&self) -> Vec<String> {
        codes_of(&self.report["findings"])
    }

    pub fn findings(&self) -> Vec<serde_json::Value> {
        self.report["findings"].as_array().cloned().unwrap_or_default()
    }

    /// The first finding with `code`; panics naming what was found instead.
    pub fn finding(&self, code: &str) -> serde_json::Value {
        self.findings()
            .into_iter()
            .find(|f| f["code"] == code)
            .unwrap_or_else(|| panic!("no {code} among {:#?}", self.findings()))
    }

    pub fn has(&self, code: &str) -> bool {
        self.codes().iter().any(|c| c == code)
    }
}

/// The codes of a JSON list of findings or repairs (such as `report["fixed"]["repairs"]`).
pub fn codes_of(list: &serde_json::Value) -> Vec<String> {
    let items = list.as_array().unwrap_or_else(|| panic!("not a list: {list}"));
    items.iter().map(|item| item["code"].as_str().unwrap_or_default().to_string()).collect()
}

/// `scizor-convert validate PATH --json` plus `extra`.
pub fn diagnose(path: &Path, extra: &[&str]) -> Diagnosis {
    let mut args = vec!["validate", s(path), "--json"];
    args.extend_from_slice(extra);
    let run = cli(&args);
    Diagnosis { status: run.status, report: run.json() }
}

/// Copies a file or folder (fixtures are read-only) into `to`, every copy writable.
pub fn copy_writable(from: &Path, to: &Path) {
    if from.is_dir() {
        std::fs::create_dir_all(to).unwrap();
        for entry in std::fs::read_dir(from).unwrap().flatten() {
            copy_writable(&entry.path(), &to.join(entry.file_name()));
        }
    } else {
        std::fs::copy(from, to).unwrap();
        let mut permissions = std::fs::metadata(to).unwrap().permissions();
        #[allow(clippy::permissions_set_readonly_false)] // a scratch copy the test owns and mutates
        permissions.set_readonly(false);
        std::fs::set_permissions(to, permissions).unwrap();
    }
}

/// Every file under a path (a file: itself) with its bytes, to prove an input unchanged.
pub fn contents(path: &Path) -> Vec<(String, Vec<u8>)> {
    if path.is_file() {
        return vec![(String::new(), std::fs::read(path).unwrap())];
    }
    files_under(path).into_iter().map(|(p, relative)| (relative, std::fs::read(p).unwrap())).collect()
}
