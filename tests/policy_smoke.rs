//! The policy benchmark (bench/policy/run.sh) end to end at toy size: 4 scripted robosuite demos
//! of Lift with a rendered camera, the five arms made by this build's `prune`, a few hundred
//! steps of the numpy BC trainer and one rollout per arm. It proves that the pipeline runs and that
//! the arms differ in what they keep as intended; the success rates it yields mean nothing at
//! this size and are only checked to be rates.
//!
//! Needs the simulator venv that scripts/test.sh makes (bench/policy/venv.sh sim).

mod common;

use common::{root, s};
use serde_json::Value;
use std::process::Command;

fn read_json(path: &std::path::Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn policy_benchmark_runs_and_its_arms_keep_what_they_should() {
    let python = root().join("target/venv-sim/bin/python");
    assert!(python.exists(), "{} not found: scripts/test.sh makes it (bench/policy/venv.sh sim)", python.display());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("policy");
    let run = Command::new("bash")
        .arg(root().join("bench/policy/run.sh"))
        .env("TASKS", "Lift")
        .env("DEMOS", "4")
        .env("SEEDS", "1")
        .env("ROLLOUTS", "1")
        .env("STEPS", "300")
        .env("JOBS", "2")
        .env("TRAINER", "numpy")
        .env("POLICY_OUT", &out)
        .env("DOC", "none")
        .env("PRUNE_ARGS", "--train-steps 60")
        .env("SCIZOR_BIN", env!("CARGO_BIN_EXE_scizor-convert"))
        .output()
        .expect("run bench/policy/run.sh");
    assert!(
        run.status.success(),
        "run.sh failed:\n{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );

    let labels = read_json(&out.join("Lift/labels.json"));
    let demos = labels["demos"].as_object().unwrap();
    assert_eq!(demos.len(), 4);
    let frames: usize = demos.values().map(|d| d["labels"].as_array().unwrap().len()).sum();
    let defects: usize = demos
        .values()
        .map(|d| d["labels"].as_array().unwrap().iter().filter(|l| l.as_str() != Some("none")).count())
        .sum();
    let defective = demos.values().filter(|d| !d["defects"].as_array().unwrap().is_empty()).count();
    assert_eq!(defective, 2, "half the demos carry defects");
    assert!(defects > 0 && defects < frames / 2, "{defects} defect frames of {frames}");

    let arms = read_json(&out.join("Lift/arms.json"));
    let samples = |arm: &str| arms[arm]["samples"].as_u64().unwrap() as usize;
    assert_eq!(samples("all"), frames, "(a) keeps every transition");
    assert!(samples("prune") < frames, "(b) removes transitions: {}", arms["prune"]);
    assert_eq!(samples("random"), samples("prune"), "(c) removes as many transitions as (b)");
    assert_eq!(samples("oracle"), frames - defects, "(d) removes exactly the defect frames");
    assert_eq!(arms["oracle"]["recall"].as_f64(), Some(1.0));
    assert_eq!(arms["oracle"]["precision"].as_f64(), Some(1.0));
    assert!(samples("no_discount") < frames, "(e) removes transitions");

    // The file each arm trains on holds exactly the samples its summary counts.
    for arm in ["all", "prune", "random", "oracle", "no_discount"] {
        let path = out.join(format!("Lift/arms/{arm}.hdf5"));
        let info = common::cli(&["info", s(&path), "--json"]).ok().json();
        assert_eq!(info["steps"].as_u64(), Some(samples(arm) as u64), "{arm}: {info}");
        let result = read_json(&out.join(format!("Lift/results/{arm}_seed0.json")));
        assert_eq!(result["samples"].as_u64(), Some(samples(arm) as u64), "{arm}");
        assert_eq!(result["trainer"], "numpy");
        assert_eq!(result["rollouts"], 1);
        let rate = result["success_rate"].as_f64().unwrap();
        assert!(rate == 0.0 || rate == 1.0, "{arm}: {rate}");
    }
    let table = std::fs::read_to_string(out.join("results.md")).unwrap();
    for label in ["(a) all data", "(b) prune, defaults", "(c) random", "(d) oracle", "(e) prune --no-discount"] {
        assert!(table.contains(label), "results.md lacks {label}:\n{table}");
    }
    let svg = std::fs::read_to_string(out.join("success.svg")).unwrap();
    assert_eq!(svg.matches("<rect").count(), 5 + 5, "five bars and five legend keys:\n{svg}");
}
