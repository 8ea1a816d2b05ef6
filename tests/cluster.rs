//! The sharded pipeline on a real engine: a local Ray cluster on 127.0.0.1 (ray from PyPI,
//! pinned in scripts/install-deps.sh), one worker killed mid-task (tests/cluster/ray_kill.py).
//! Slurm runs in scripts/test-slurm.sh (it needs slurmctld, slurmd and munged as root).

mod common;

use common::{python, root, s, testdata};

#[test]
fn ray_with_a_killed_worker_prunes_exactly_as_one_process() {
    let dir = tempfile::tempdir().unwrap();
    let script = root().join("tests/cluster/ray_kill.py");
    let out = std::process::Command::new(python())
        .arg(&script)
        .args([env!("CARGO_BIN_EXE_scizor-convert"), s(&testdata("robomimic_small.hdf5")), s(dir.path())])
        .output()
        .expect("run python");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "ray_kill.py failed:\n{stdout}\n{stderr}");
    let lines: Vec<&str> = stdout.lines().filter(|l| l.starts_with('{')).collect();
    let [first, last] = lines[..] else { panic!("two JSON lines expected:\n{stdout}") };
    let report: serde_json::Value = serde_json::from_str(first).unwrap();
    let resumed: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(resumed["resumed_same"], true, "{resumed}");
    assert_eq!(resumed["resumed_steps"]["prune"], serde_json::json!({"ran": 1, "skipped": 3}), "{resumed}");
    assert!(report["retries"].as_u64().unwrap() >= 1, "{report}");
    assert_eq!(report["same"], true, "{report}");
    assert_eq!(report["sidecar_same"], true, "{report}");
    assert!(report["killed"]["worker"].as_u64().is_some(), "{report}");
}
