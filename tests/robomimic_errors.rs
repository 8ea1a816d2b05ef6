//! Bad input: one clear message naming the file, demo and key, a non-zero exit, nothing left
//! behind, and never a panic.

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// A copy of the small sample with one defect made by h5py.
fn broken(dir: &Path, name: &str, mutation: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::copy(testdata("robomimic_small.hdf5"), &path).unwrap();
    let code = format!("import sys, h5py, numpy as np\nf = h5py.File(sys.argv[1], 'r+')\n{mutation}\nf.close()\n");
    python_snippet(&code, &[s(&path)]).ok();
    path
}

/// Runs prune into a fresh folder and checks: failure, message naming `needles`, no panic,
/// and an output folder that holds nothing.
fn prune_fails(input: &Path, needles: &[&str]) -> String {
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().join("out.hdf5");
    let run = cli(&["prune", s(input), s(&out)]);
    assert_ne!(run.status, 0, "prune should fail on {}", input.display());
    assert!(!run.stderr.contains("panicked"), "panic:\n{}", run.stderr);
    for needle in needles {
        assert!(run.stderr.contains(needle), "message lacks {needle:?}:\n{}", run.stderr);
    }
    assert!(listing(out_dir.path()).is_empty(), "left behind: {:?}", listing(out_dir.path()));
    run.stderr
}

#[test]
fn truncated_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("truncated.hdf5");
    let bytes = std::fs::read(testdata("robomimic_small.hdf5")).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    prune_fails(&path, &["truncated.hdf5", "cannot open as HDF5"]);
    let info = cli(&["info", s(&path)]);
    assert_ne!(info.status, 0);
    assert!(info.stderr.starts_with("error: ") && info.stderr.contains("truncated.hdf5"), "{}", info.stderr);
}

#[test]
fn missing_num_samples_names_demo_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = broken(dir.path(), "no_num_samples.hdf5", "del f['data/demo_2'].attrs['num_samples']");
    prune_fails(&path, &["no_num_samples.hdf5", "episode demo_2", "key num_samples", "missing attribute"]);
}

#[test]
fn inconsistent_lengths_name_the_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let path = broken(
        dir.path(),
        "short_actions.hdf5",
        "a = f['data/demo_5/actions'][()]\ndel f['data/demo_5/actions']\nf['data/demo_5/actions'] = a[:-3]",
    );
    prune_fails(&path, &["episode demo_5", "key actions", "rows but num_samples is"]);
    let validate = cli(&["validate", s(&path), "--json"]);
    assert_eq!(validate.status, 1);
    let report = validate.json();
    assert_eq!(report["valid"], false);
    assert!(report["findings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|v| v["key"] == "actions" && v["episode"] == "demo_5" && v["code"] == "RM004"));
}

#[test]
fn wrong_dtypes_are_reported_not_misread() {
    let dir = tempfile::tempdir().unwrap();
    let text_len = broken(dir.path(), "text_num_samples.hdf5", "f['data/demo_1'].attrs['num_samples'] = 'forty'");
    prune_fails(&text_len, &["episode demo_1", "key num_samples", "not an integer"]);
    let text_scores = broken(
        dir.path(),
        "text_scores.hdf5",
        "n = f['data/demo_3'].attrs['num_samples']\ndel f['data/demo_3/subop_score']\nf['data/demo_3/subop_score'] = np.array([b'x'] * n)",
    );
    prune_fails(&text_scores, &["episode demo_3", "key subop_score", "not numeric"]);
    let int_mask = broken(dir.path(), "int_mask.hdf5", "del f['mask/valid']\nf['mask/valid'] = np.arange(3)");
    prune_fails(&int_mask, &["key mask/valid", "strings"]);
}

#[test]
fn non_utf8_strings_are_an_error_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = broken(
        dir.path(),
        "latin1.hdf5",
        "del f['mask/valid']\nf['mask/valid'] = np.array([b'demo_\\xff'], dtype='S6')",
    );
    prune_fails(&path, &["key mask/valid", "not valid UTF-8"]);
}

#[test]
fn bad_chunk_rows_and_sidecars_name_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let path = broken(
        dir.path(),
        "bad_chunks.hdf5",
        "del f['data/demo_0/max_sim_idx']\nf['data/demo_0/max_sim_idx'] = np.array([[0, 9999]] * len(f['data/demo_0/max_sim']))",
    );
    prune_fails(&path, &["episode demo_0", "key max_sim_idx", "outside the demo"]);
    let sidecar = dir.path().join("wrong.parquet");
    let code = "import sys, pyarrow as pa, pyarrow.parquet as pq\npq.write_table(pa.table({'episode': ['demo_99'], 'frame': [0], 'subop_score': [0.5]}), sys.argv[1])";
    python_snippet(code, &[s(&sidecar)]).ok();
    let out = dir.path().join("o.hdf5");
    let run = cli(&["prune", s(&testdata("robomimic_small.hdf5")), s(&out), "--scores", s(&sidecar)]);
    assert_ne!(run.status, 0);
    assert!(run.stderr.contains("wrong.parquet") && run.stderr.contains("episode demo_99 is not in"), "{}", run.stderr);
    assert!(!out.exists());
}

#[test]
fn unscored_files_are_scored_by_the_built_in_model_or_say_why_not() {
    let dir = tempfile::tempdir().unwrap();
    let path = broken(
        dir.path(),
        "unscored.hdf5",
        "for d in f['data']:\n    for k in ('subop_score', 'max_sim', 'max_sim_idx'):\n        del f['data'][d][k]",
    );
    let out = dir.path().join("out.hdf5");
    let run = cli(&["prune", s(&path), s(&out), "--train-steps", "300", "--json"]).ok();
    let summary = run.json();
    let origin = summary["scores"].as_str().unwrap();
    assert!(
        origin.contains("progress model trained here (300 steps, built-in patch embedding")
            && origin.contains("built-in thumbnails"),
        "{origin}"
    );
    assert!(
        origin.contains("state obs/robot0_eef_pos + obs/robot0_gripper_qpos"),
        "the model watches the robot state: {origin}"
    );
    assert!(summary["transitions_kept"].as_u64().unwrap() < 557);
    h5py_check(&["check-prune", s(&path), s(&out), "--history", "1", "--horizon", "1"]).ok();
    // Without scores and without a camera there is nothing to score from.
    let blind = broken(
        dir.path(),
        "blind.hdf5",
        "for d in f['data']:\n    for k in ('subop_score', 'max_sim', 'max_sim_idx'):\n        del f['data'][d][k]\n    \
         for g in ('obs', 'next_obs'):\n        for k in list(f['data'][d][g]):\n            \
         if k.endswith('_image'): del f['data'][d][g][k]",
    );
    prune_fails(&blind, &["blind.hdf5", "no camera images to score"]);
    // A state key the file does not have is named, with the episode.
    let nostate = dir.path().join("nostate.hdf5");
    let run = cli(&["prune", s(&path), s(&nostate), "--train-steps", "10", "--progress-state", "obs/robot0_joint_pos"]);
    assert_ne!(run.status, 0);
    assert!(run.stderr.contains("unscored.hdf5") && run.stderr.contains("key obs/robot0_joint_pos"), "{}", run.stderr);
    assert!(
        run.stderr.contains("not a numeric feature") && run.stderr.contains("obs/robot0_eef_quat"),
        "lists the candidates: {}",
        run.stderr
    );
    assert!(!nostate.exists());
    // A saved model that watched the state refuses a file without it, naming the key.
    let model = dir.path().join("model");
    let scores = dir.path().join("scores.parquet");
    cli(&["score", s(&path), "--out", s(&scores), "--train-steps", "10", "--save-model", s(&model), "--quiet"]).ok();
    let stateless =
        broken(dir.path(), "stateless.hdf5", "for d in f['data']:\n    del f['data'][d]['obs']['robot0_eef_pos']");
    let rescored = dir.path().join("rescored.parquet");
    let run = cli(&["score", s(&stateless), "--out", s(&rescored), "--model", s(&model)]);
    assert_ne!(run.status, 0);
    assert!(
        run.stderr.contains("stateless.hdf5")
            && run.stderr.contains("key obs/robot0_eef_pos")
            && run.stderr.contains("not a numeric feature"),
        "{}",
        run.stderr
    );
    assert!(!rescored.exists());
    // A demo whose state is wider than the others is named, not a crash.
    let ragged = broken(
        dir.path(),
        "ragged.hdf5",
        "for d in f['data']:\n    for k in ('subop_score', 'max_sim', 'max_sim_idx'):\n        if k in f['data'][d]: del f['data'][d][k]\ng = f['data']['demo_1']['obs']\nv = np.concatenate([g['robot0_eef_pos'][:], g['robot0_eef_pos'][:, :1]], axis=1)\ndel g['robot0_eef_pos']\ng['robot0_eef_pos'] = v",
    );
    let out = dir.path().join("ragged_scores.parquet");
    let run = cli(&["score", s(&ragged), "--out", s(&out), "--train-steps", "10"]);
    assert_ne!(run.status, 0);
    assert!(
        run.stderr.contains("ragged.hdf5")
            && run.stderr.contains("demo_1")
            && run.stderr.contains("earlier episodes have 5"),
        "{}",
        run.stderr
    );
    assert!(!out.exists());
}

#[test]
fn the_input_is_never_the_output_nor_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.hdf5");
    std::fs::copy(testdata("robomimic_small.hdf5"), &input).unwrap();
    let before = std::fs::read(&input).unwrap();
    let same = cli(&["prune", s(&input), s(&input)]);
    assert_ne!(same.status, 0);
    assert!(same.stderr.contains("the output is the input"), "{}", same.stderr);
    let via_dot = dir.path().join(".").join("in.hdf5");
    let same = cli(&["convert", s(&input), s(&via_dot), "--force"]);
    assert!(same.stderr.contains("the output is the input"), "{}", same.stderr);
    assert_eq!(std::fs::read(&input).unwrap(), before);
    let existing = dir.path().join("existing.hdf5");
    std::fs::write(&existing, b"keep me").unwrap();
    let refused = cli(&["convert", s(&input), s(&existing)]);
    assert_ne!(refused.status, 0);
    assert!(refused.stderr.contains("--force"));
    assert_eq!(std::fs::read(&existing).unwrap(), b"keep me");
    cli(&["convert", s(&input), s(&existing), "--force", "--quiet"]).ok();
    assert_ne!(std::fs::read(&existing).unwrap(), b"keep me");
    assert_eq!(listing(dir.path()), vec!["existing.hdf5", "in.hdf5"]);
}

#[test]
fn a_generic_hdf5_fixture_is_not_taken_for_robomimic() {
    let path = fixture("hdf5/jhdf/test_file.hdf5");
    let run = cli(&["info", s(&path)]);
    assert_ne!(run.status, 0);
    assert!(run.stderr.contains("test_file.hdf5") && run.stderr.contains("no /data group"), "{}", run.stderr);
    let not_hdf5 = fixture("README.md");
    let run = cli(&["info", s(&not_hdf5)]);
    assert!(run.stderr.contains("not a format scizor-convert reads"), "{}", run.stderr);
}

#[test]
fn an_interrupted_prune_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("long.hdf5");
    let generator = root().join("testdata/generate_robomimic.py");
    let made = std::process::Command::new(python())
        .arg(&generator)
        .args([
            "--out",
            s(&input),
            "--demos",
            "12",
            "--min-len",
            "250",
            "--max-len",
            "300",
            "--compress",
            "gzip",
            "--with-scores",
        ])
        .output()
        .unwrap();
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().join("out.hdf5");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_scizor-convert"))
        .args(["prune", s(&input), s(&out), "--quiet"])
        .spawn()
        .unwrap();
    // Wait until the temporary output exists, then interrupt as Ctrl-C would.
    let started = std::time::Instant::now();
    while listing(out_dir.path()).is_empty() && started.elapsed().as_secs() < 30 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let temp = listing(out_dir.path());
    assert_eq!(temp.len(), 1, "the run should be writing a temporary file: {temp:?}");
    assert!(temp[0].starts_with(".out.hdf5.scizor-tmp-"), "{temp:?}");
    // SAFETY: the pid is our own child's, not yet reaped.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run finished before the interrupt; make the input longer");
    assert!(listing(out_dir.path()).is_empty(), "left behind: {:?}", listing(out_dir.path()));
}
