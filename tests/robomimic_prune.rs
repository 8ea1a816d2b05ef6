//! `prune` on robomimic files end to end: the real binary writes, h5py and an independent
//! numpy implementation of the reference thresholds check what it wrote.

mod common;

use common::*;

const SMALL: &str = "robomimic_small.hdf5";
const SIDECAR: &str = "robomimic_small_scores.parquet";

fn prune(out: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let src = testdata(SMALL);
    let mut args = vec!["prune", s(&src), s(out), "--json"];
    args.extend_from_slice(extra);
    cli(&args).ok().json()
}

fn expect_removal(out: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let src = testdata(SMALL);
    let script = root().join("tests/interop/expected_removal.py");
    let mut args = vec![s(&src), s(out)];
    args.extend_from_slice(extra);
    let run = std::process::Command::new(python()).arg(script).args(&args).output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    assert!(run.status.success(), "numpy disagrees with prune:\n{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_str(&stdout).unwrap()
}

fn check_prune(out: &std::path::Path, h: &str, k: &str) -> serde_json::Value {
    let src = testdata(SMALL);
    h5py_check(&["check-prune", s(&src), s(out), "--history", h, "--horizon", k]).ok().json()
}

fn n(v: &serde_json::Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

#[test]
fn in_file_scores_with_the_robomimic_preset_match_the_reference_and_h5py() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.hdf5");
    let summary = prune(&out, &[]);
    let removed = n(&summary, "removed_suboptimal") + n(&summary, "removed_duplicate") + n(&summary, "removed_both");
    assert_eq!(n(&summary, "transitions_in"), 557);
    assert_eq!(n(&summary, "transitions_kept") + removed, 557);
    assert_eq!(n(&summary, "context_frames"), 0, "H = K = 1 needs no context");
    // The preset removes the top 29.3% mixed scores: about 163 of 557 transitions.
    let subop = n(&summary, "removed_suboptimal") + n(&summary, "removed_both");
    assert!((160..=166).contains(&subop), "{summary}");
    let numpy = expect_removal(&out, &["--subop-remove", "0.293", "--dedup-remove", "0.003"]);
    assert_eq!(numpy["actual_kept"], summary["transitions_kept"]);
    let checked = check_prune(&out, "1", "1");
    assert_eq!(checked["demos"].as_u64(), summary["episodes_out"].as_u64());
    assert_eq!(n(&checked, "samples"), n(&summary, "transitions_kept"));
    let valid = cli(&["validate", s(&out)]);
    assert_eq!(valid.status, 0, "{}", valid.stdout);
}

#[test]
fn sidecar_scores_replace_in_file_scores_and_keep_bc_transformer_context() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.hdf5");
    let sidecar = testdata(SIDECAR);
    let summary = prune(&out, &["--scores", s(&sidecar), "--chunking", "bc-transformer"]);
    assert!(summary["scores"].as_str().unwrap().contains("sidecar"));
    assert!(n(&summary, "context_frames") > 0);
    assert_eq!(n(&summary, "frames_written"), n(&summary, "transitions_kept") + n(&summary, "context_frames"));
    expect_removal(&out, &["--sidecar", s(&sidecar), "--subop-remove", "0.293", "--dedup-remove", "0.003"]);
    let checked = check_prune(&out, "10", "10");
    assert_eq!(n(&checked, "context_frames"), n(&summary, "context_frames"));
    // The in-file scores give a different plan: the sidecar really was the source.
    let in_file = prune(&dir.path().join("in_file.hdf5"), &["--chunking", "bc-transformer"]);
    assert_ne!(in_file["transitions_kept"], summary["transitions_kept"]);
}

#[test]
fn absolute_and_fractional_thresholds_follow_numpy() {
    let dir = tempfile::tempdir().unwrap();
    let absolute = dir.path().join("abs.hdf5");
    let a = prune(&absolute, &["--subop-threshold", "0.3", "--dedup-threshold", "0.99"]);
    expect_removal(&absolute, &["--subop-threshold", "0.3", "--dedup-threshold", "0.99"]);
    assert_eq!(a["subop_threshold"].as_f64(), Some(0.3));
    let ratio = dir.path().join("ratio.hdf5");
    let r = prune(&ratio, &["--subop-remove", "0.2", "--dedup-remove", "0.05"]);
    expect_removal(&ratio, &["--subop-remove", "0.2", "--dedup-remove", "0.05"]);
    let subop = n(&r, "removed_suboptimal") + n(&r, "removed_both");
    assert!((110..=112).contains(&subop), "20% of 557 transitions: {r}");
    assert_ne!(a["transitions_kept"], r["transitions_kept"]);
    let paper = dir.path().join("paper.hdf5");
    let p = prune(&paper, &["--preset", "paper"]);
    assert_eq!(p["subop_threshold"].as_f64(), Some(0.58));
    assert_eq!(p["dedup_threshold"].as_f64(), Some(0.99));
    expect_removal(&paper, &["--subop-threshold", "0.58", "--dedup-threshold", "0.99"]);
}

#[test]
fn alpha_mix_changes_the_decision_as_the_reference_does() {
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("alpha0.hdf5");
    let a0 = prune(&plain, &["--alpha", "0", "--subop-remove", "0.3"]);
    expect_removal(&plain, &["--alpha", "0", "--subop-remove", "0.3", "--dedup-remove", "0.003"]);
    // alpha = 1 scores every frame with its demo's mean: whole demos go or stay.
    let mean_only = dir.path().join("alpha1.hdf5");
    let a1 = prune(&mean_only, &["--alpha", "1", "--subop-remove", "0.3", "--dedup-remove", "0"]);
    expect_removal(&mean_only, &["--alpha", "1", "--subop-remove", "0.3"]);
    assert_ne!(a0["transitions_kept"], a1["transitions_kept"]);
    assert_eq!(n(&a1, "episodes_copied_whole"), n(&a1, "episodes_out"), "{a1}");
    assert!(n(&a1, "episodes_out") < 12);
}

#[test]
fn octo_chunking_and_merge_gap_keep_every_sample_window() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("octo.hdf5");
    let split = prune(&out, &["--chunking", "octo", "--subop-remove", "0.4"]);
    check_prune(&out, "2", "4");
    let merged_out = dir.path().join("merged.hdf5");
    let merged = prune(&merged_out, &["--chunking", "octo", "--subop-remove", "0.4", "--merge-gap", "8"]);
    check_prune(&merged_out, "2", "4");
    assert_eq!(split["transitions_kept"], merged["transitions_kept"]);
    assert!(n(&merged, "episodes_out") < n(&split, "episodes_out"), "{split}\n{merged}");
    assert!(n(&merged, "context_frames") > n(&split, "context_frames"));
}

#[test]
fn masks_are_remapped_to_segments_and_stay_disjoint() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.hdf5");
    let plan = dir.path().join("plan.json");
    prune(&out, &["--plan-out", s(&plan)]);
    let plan: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let code = r#"
import sys, json, h5py
src, out = h5py.File(sys.argv[1], 'r'), h5py.File(sys.argv[2], 'r')
masks = lambda f: {k: sorted(x.decode() for x in f['mask'][k][()]) for k in f['mask']}
print(json.dumps({'src': masks(src), 'out': masks(out),
                  'dtype': {k: str(out['mask'][k].dtype) for k in out['mask']}}))
"#;
    let run = python_snippet(code, &[s(&testdata(SMALL)), s(&out)]).ok();
    let m = run.json();
    for (key, names) in m["out"].as_object().unwrap() {
        assert!(m["dtype"][key].as_str().unwrap().starts_with("|S"), "mask {key} must be fixed-length bytes");
        let src_names: Vec<&str> = m["src"][key].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
        let expected: Vec<String> = plan["segments"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|seg| src_names.contains(&seg["source"].as_str().unwrap()))
            .map(|seg| seg["output"].as_str().unwrap().to_string())
            .collect();
        let mut expected = expected;
        expected.sort();
        let got: Vec<String> = names.as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
        assert_eq!(got, expected, "mask {key}");
    }
    let train: Vec<_> = m["out"]["train"].as_array().unwrap().iter().collect();
    assert!(m["out"]["valid"].as_array().unwrap().iter().all(|v| !train.contains(&v)));
    assert!(!m["out"]["valid"].as_array().unwrap().is_empty());
}

#[test]
fn mask_mode_keeps_every_frame_and_records_the_decision() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("masked.hdf5");
    let summary = prune(&out, &["--mode", "mask"]);
    assert_eq!(n(&summary, "episodes_out"), 12);
    assert_eq!(n(&summary, "frames_written"), 557);
    let checked = h5py_check(&["check-mask", s(&testdata(SMALL)), s(&out)]).ok().json();
    let removed = n(&summary, "transitions_in") - n(&summary, "transitions_kept");
    assert_eq!(n(&checked, "zeros"), removed, "{checked}");
    expect_removal(&out, &["--subop-remove", "0.293", "--dedup-remove", "0.003"]);
}

#[test]
fn a_whole_kept_demo_is_copied_and_scores_without_a_demo_keep_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.hdf5");
    // Only dedup at an absolute threshold nothing reaches: every demo is kept whole.
    let summary = prune(&out, &["--subop-threshold", "1e9", "--dedup-threshold", "2"]);
    assert_eq!(n(&summary, "episodes_copied_whole"), 12);
    assert_eq!(n(&summary, "transitions_kept"), 557);
    check_prune(&out, "1", "1");
}

#[test]
fn score_exports_in_file_scores_that_prune_reads_back_to_the_same_plan() {
    let dir = tempfile::tempdir().unwrap();
    let table = dir.path().join("scores.parquet");
    let src = testdata(SMALL);
    let exported = cli(&["score", s(&src), "--out", s(&table), "--json"]).ok().json();
    assert_eq!(n(&exported, "rows"), 557);
    let code = r#"
import sys, json, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
meta = json.loads(t.schema.metadata[b'scizor.settings'])
print(json.dumps({'columns': t.column_names, 'rows': t.num_rows, 'kept': sum(t.column('keep').to_pylist()),
                  'subop_threshold': meta['subop_threshold']}))
"#;
    let table_info = python_snippet(code, &[s(&table)]).ok().json();
    assert_eq!(
        table_info["columns"],
        serde_json::json!(["episode", "frame", "subop_score", "dedup_max_sim", "dedup_chunk", "keep"])
    );
    assert_eq!(table_info["kept"], exported["kept"]);
    let from_file = prune(&dir.path().join("a.hdf5"), &[]);
    let from_table = prune(&dir.path().join("b.hdf5"), &["--scores", s(&table)]);
    assert_eq!(from_file["transitions_kept"], from_table["transitions_kept"]);
    assert_eq!(from_file["episodes_out"], from_table["episodes_out"]);
    assert_eq!(from_file["subop_threshold"], from_table["subop_threshold"]);
    assert_eq!(from_file["transitions_kept"], exported["kept"]);
    assert_eq!(table_info["subop_threshold"], from_file["subop_threshold"]);
}

#[test]
fn a_keep_column_alone_decides_and_beside_scores_only_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let keep_only = dir.path().join("keep.parquet");
    let code = "import sys, pyarrow as pa, pyarrow.parquet as pq\n\
                frames = list(range(50))\n\
                pq.write_table(pa.table({'episode': ['demo_0'] * 50, 'frame': frames, 'keep': [not (5 <= f < 10) for f in frames]}), sys.argv[1])";
    python_snippet(code, &[s(&keep_only)]).ok();
    let out = dir.path().join("k.hdf5");
    let summary = prune(&out, &["--scores", s(&keep_only)]);
    assert_eq!(n(&summary, "removed_by_keep_mask"), 5);
    assert_eq!(n(&summary, "transitions_kept"), 552);
    assert_eq!(n(&summary, "episodes_out"), 13, "demo_0 split in two, the rest whole: {summary}");
    check_prune(&out, "1", "1");
    // A table from `score` carries scores and keep: thresholds given here decide, unless --use-keep.
    let table = dir.path().join("scores.parquet");
    cli(&["score", s(&testdata(SMALL)), "--out", s(&table), "--subop-remove", "0.5"]).ok();
    let redecided = prune(&dir.path().join("a.hdf5"), &["--scores", s(&table), "--subop-remove", "0.1"]);
    assert_eq!(redecided["keep_column_ignored"], true);
    assert_eq!(n(&redecided, "removed_by_keep_mask"), 0);
    let both = prune(&dir.path().join("b.hdf5"), &["--scores", s(&table), "--subop-remove", "0.1", "--use-keep"]);
    assert!(n(&both, "transitions_kept") < n(&redecided, "transitions_kept"), "{both}");
}
