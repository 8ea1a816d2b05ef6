//! RLDS end to end on the real Octo debug dataset, judged by tensorflow-datasets
//! (tests/interop/check_rlds.py in the test venv): reading, lossless rewrite, pruning,
//! conversions from and to robomimic, and the broken fixtures' errors.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use common::{cli, fixture, listing, python, python_snippet, root, s, testdata, Run};
use scizor_episode::{AttrValue, Column, OpenOptions, Source};
use scizor_rlds::RldsSource;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

const BRIDGE: &str = "rlds/octo_bridge_debug/bridge_dataset/1.0.0";

fn tfds_check(args: &[&str]) -> Run {
    let script = root().join("tests/interop/check_rlds.py");
    let output = Command::new(python()).arg(script).args(args).output().expect("run python");
    Run {
        status: output.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
    }
}

fn sha(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

fn bytes_json(items: &[&[u8]], shape: Vec<usize>) -> Value {
    let text: Vec<Value> = items
        .iter()
        .map(|b| match std::str::from_utf8(b) {
            Ok(t) if b.len() < 2000 => json!(t),
            _ => Value::Null,
        })
        .collect();
    json!({
        "dtype": "bytes", "shape": shape,
        "sha256": items.iter().map(|b| sha(b)).collect::<Vec<_>>(),
        "len": items.iter().map(|b| b.len()).collect::<Vec<_>>(),
        "text": text,
    })
}

fn numeric_json(col: &scizor_episode::NumericColumn, shape: Vec<usize>) -> Value {
    let values: Vec<Value> = match col.dtype {
        scizor_episode::DType::Bool => col.data.iter().map(|b| json!(*b != 0)).collect(),
        d if d.is_float() => col.to_f64().into_iter().map(|v| json!(v)).collect(),
        _ => col.to_f64().into_iter().map(|v| json!(v as i64)).collect(),
    };
    json!({ "dtype": col.dtype.numpy_name(), "shape": shape, "values": values })
}

/// Our reader's view of a dataset in check_rlds.py's dump schema.
fn our_dump(path: &Path) -> Value {
    let source = RldsSource::open(path, &OpenOptions::default()).unwrap();
    let mut splits = BTreeMap::new();
    let mut by_split: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for (index, entry) in source.episodes().iter().enumerate() {
        let episode = source.read_episode(index).unwrap();
        let mut steps = serde_json::Map::new();
        for (key, column) in &episode.steps {
            let value = match column {
                Column::Numeric(c) => {
                    let mut shape = vec![c.len()];
                    shape.extend(&c.step_shape);
                    numeric_json(c, shape)
                }
                Column::EncodedImages { frames, .. } => {
                    bytes_json(&frames.iter().map(Vec::as_slice).collect::<Vec<_>>(), vec![frames.len()])
                }
                Column::Text(t) => bytes_json(&t.iter().map(|s| s.as_bytes()).collect::<Vec<_>>(), vec![t.len()]),
                Column::VideoFrames { .. } => panic!("RLDS has no video"),
            };
            steps.insert(key.clone(), value);
        }
        let mut metadata = serde_json::Map::new();
        for (key, value) in &episode.values {
            metadata.insert(key.trim_start_matches("episode_metadata/").to_string(), numeric_json(value, value.step_shape.clone()));
        }
        for (key, value) in &episode.attributes {
            let AttrValue::Text(t) = value else { panic!("{key}: unexpected attribute {value:?}") };
            metadata.insert(key.trim_start_matches("episode_metadata/").to_string(), bytes_json(&[t.as_bytes()], vec![]));
        }
        let split = source.split_name(index).to_string();
        *splits.entry(split.clone()).or_insert(0) += 1;
        by_split.entry(split.clone()).or_default().push(json!({
            "tfds_id": entry.key, "split": split, "steps": steps, "episode_metadata": metadata,
        }));
    }
    json!({
        "name": source.dataset_info.name, "version": source.dataset_info.version,
        "splits": splits, "episodes": by_split.into_values().flatten().collect::<Vec<_>>(),
    })
}

fn write_json(dir: &Path, name: &str, value: &Value) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_vec(value).unwrap()).unwrap();
    path
}

#[test]
fn reading_the_octo_debug_set_gives_what_tensorflow_datasets_decodes() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture(BRIDGE);
    let tfds_dump = dir.path().join("tfds.json");
    tfds_check(&["dump", s(&input), s(&tfds_dump)]).ok();
    let ours = write_json(dir.path(), "ours.json", &our_dump(&input));
    let compared = tfds_check(&["compare", s(&tfds_dump), s(&ours)]).ok();
    assert!(compared.stdout.contains("50"), "{}", compared.stdout);

    // Known values from the fixtures README, so the comparison itself is anchored.
    let dump: Value = serde_json::from_slice(&std::fs::read(&tfds_dump).unwrap()).unwrap();
    assert_eq!(dump["splits"], json!({"train": 25, "val": 25}));
    let first = &dump["episodes"][0];
    assert_eq!(first["tfds_id"], "bridge_dataset-train.tfrecord-00000-of-00001__0");
    assert_eq!(first["episode_metadata"]["episode_id"]["values"], json!([5]));
    let lens = first["steps"]["observation/image_0"]["len"].as_array().unwrap();
    assert_eq!(lens[..3], [json!(3807), json!(3791), json!(3813)]);
    let action = first["steps"]["action"]["values"].as_array().unwrap();
    assert!((action[7].as_f64().unwrap() + 0.0018).abs() < 1e-4 && action[13].as_f64().unwrap() == 1.0);
    let state = first["steps"]["observation/state"]["values"][0].as_f64().unwrap();
    assert_eq!(state as f32, 0.233_814_79_f32);
}

#[test]
fn rlds_to_rlds_without_curation_is_byte_identical_and_loads() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture(BRIDGE);
    let out = dir.path().join("out");
    let run = cli(&["convert", s(&input), s(&out), "--json"]).ok().json();
    assert_eq!(run["episodes_copied_whole"], 50);
    let written = out.join("bridge_dataset/1.0.0");
    for name in listing(&input) {
        assert_eq!(std::fs::read(input.join(&name)).unwrap(), std::fs::read(written.join(&name)).unwrap(), "{name} differs");
    }
    assert_eq!(listing(&input), listing(&written));
    let loads = tfds_check(&["loads", s(&written), "--expect-split", "train=25", "--expect-split", "val=25",
        "--expect-steps", "train=250", "--expect-steps", "val=250"]).ok();
    assert!(loads.stdout.contains("\"train\""), "{}", loads.stdout);
}
