//! `score --encoder`: the frozen DINOv2 frame encoder (here the small random-weight model of
//! testdata/dinov2_tiny, whose outputs the unit tests check against transformers) drives the
//! progress model and the chunk embedding on the real Bridge RLDS fixture (JPEG frames); the
//! saved model scores again through `--model` with the same numbers, and with the robot state
//! it was trained to watch; and with `--no-discount`, each score the trailing mean of its windows.

mod common;

use std::process::Command;

use common::*;

const BRIDGE: &str = "rlds/octo_bridge_debug/bridge_dataset/1.0.0";

/// Every column of a sidecar table plus its `scizor.settings` metadata, as pyarrow reads them.
const READ_SIDECAR: &str = r#"
import sys, json, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
meta = json.loads(t.schema.metadata[b'scizor.settings'])
print(json.dumps({'meta': meta, 'subop': t.column('subop_score').to_pylist(), 'rows': t.num_rows,
                  'columns': t.column_names}))
"#;

fn sidecar(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&python_snippet(READ_SIDECAR, &[s(path)]).ok().stdout).unwrap()
}

#[test]
fn dinov2_scores_bridge_and_a_saved_model_scores_it_again() {
    let dir = tempfile::tempdir().unwrap();
    let (first, again, model) =
        (dir.path().join("first.parquet"), dir.path().join("again.parquet"), dir.path().join("model"));
    let encoder = testdata("dinov2_tiny");
    let bridge = fixture(BRIDGE);
    let run = cli(&[
        "score",
        s(&bridge),
        "--out",
        s(&first),
        "--encoder",
        s(&encoder),
        "--encoder-image-size",
        "56",
        "--encoder-pool",
        "2",
        "--train-steps",
        "60",
        "--save-model",
        s(&model),
        "--json",
    ])
    .ok();
    let summary = run.json();
    assert_eq!(summary["rows"], 500, "50 episodes of 10 steps");
    let origin = summary["settings"]["scores"].as_str().unwrap();
    let folder = encoder.canonicalize().unwrap();
    assert!(origin.contains(&format!("frozen DINOv2 from {}", folder.display())), "{origin}");
    assert!(origin.contains("2 layers, hidden 32, 56 px frames, CLS + 2x2 pooled tokens"), "{origin}");
    assert!(origin.contains("dedup from frame-encoder CLS tokens"), "{origin}");

    // The model folder records the encoder it was trained on.
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("config.json")).unwrap()).unwrap();
    assert_eq!(config["frozen_encoder"]["folder"], folder.display().to_string());
    assert_eq!(config["frozen_encoder"]["dinov2"]["hidden_size"], 32);
    assert_eq!(config["frozen_encoder"]["pool"], 2);
    assert_eq!(config["steps"], 60);
    // And the robot state it watched, with the normalisation it learned (Bridge: 7 values).
    assert_eq!(config["state"]["keys"], serde_json::json!(["observation/state"]));
    assert_eq!(config["state"]["mean"].as_array().unwrap().len(), 7);

    let table = sidecar(&first);
    assert_eq!(table["rows"], 500);
    assert_eq!(table["meta"]["scoring"]["encoder"]["name"], s(&encoder));
    let subop: Vec<f64> = table["subop"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(subop.iter().all(|v| v.is_finite()));
    assert!(subop.iter().any(|v| (v - subop[0]).abs() > 1e-6), "scores vary across frames");

    // The saved model, used from another working directory, finds its encoder and gives the
    // same subop scores (the frozen features and the weights are the same).
    let output = Command::new(env!("CARGO_BIN_EXE_scizor-convert"))
        .current_dir(dir.path())
        .args(["score", s(&bridge), "--out", s(&again), "--model", "model", "--json"])
        .output()
        .unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let reused_summary: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert!(
        reused_summary["settings"]["scores"].as_str().unwrap().contains(", state observation/state)"),
        "{reused_summary}"
    );
    let again = sidecar(&again);
    let reused: Vec<f64> = again["subop"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(reused, subop);

    // The same model with --no-discount: on the real frames each score is the trailing mean
    // of the window scores covering it (Bridge at 5 Hz: W = 10), and the discount is off.
    let flat = dir.path().join("flat.parquet");
    cli(&["score", s(&bridge), "--out", s(&flat), "--model", s(&model), "--no-discount", "--quiet"]).ok();
    let check = python_snippet(
        r#"
import sys, json, numpy as np, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
meta = json.loads(t.schema.metadata[b'scizor.settings'])
ep, v, s = (t.column(c).to_pylist() for c in ('episode', 'window_score', 'subop_score'))
worst, start = 0.0, 0
while start < len(ep):
    end = start
    while end < len(ep) and ep[end] == ep[start]:
        end += 1
    w = np.array(v[start:end])
    mean = [w[max(0, i - 9):i + 1].mean() for i in range(end - start)]
    worst = max(worst, float(np.abs(np.array(s[start:end]) - mean).max()))
    start = end
print(json.dumps({'worst': worst, 'discount': meta['scoring']['subopt']['discount'], 'subop': s}))
"#,
        &[s(&flat)],
    )
    .ok()
    .json();
    assert!(check["worst"].as_f64().unwrap() < 1e-12, "{}", check["worst"]);
    assert_eq!(check["discount"], false);
    let undiscounted: Vec<f64> = check["subop"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!(undiscounted.iter().zip(&subop).any(|(a, b)| (a - b).abs() > 1e-9), "the discount changed nothing");
}

#[test]
fn a_dinov2_missing_from_the_cache_is_a_clear_error_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("hub");
    std::fs::create_dir(&cache).unwrap();
    let out = dir.path().join("scores.parquet");
    let output = Command::new(env!("CARGO_BIN_EXE_scizor-convert"))
        .env("HF_HUB_CACHE", &cache)
        .args(["score", s(&fixture(BRIDGE)), "--out", s(&out), "--encoder", "dinov2-base"])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("facebook/dinov2-base is not in the Hugging Face cache"), "{stderr}");
    assert!(stderr.contains("models--facebook--dinov2-base"), "{stderr}");
    assert_eq!(listing(dir.path()), vec!["hub"]);
}
