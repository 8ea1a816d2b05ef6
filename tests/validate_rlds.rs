//! validate as a doctor on the RLDS fixture (Octo's bridge debug set): each check caught on a
//! mutated copy, absent on the clean one, and `--fix` rewriting dataset_info.json's counts.

mod common;

use std::path::{Path, PathBuf};

use common::{cli, contents, copy_writable, diagnose, fixture, s};
use serde_json::{json, Value};

const DATASET: &str = "rlds/octo_bridge_debug/bridge_dataset/1.0.0";
const TRAIN: &str = "bridge_dataset-train.tfrecord-00000-of-00001";

/// A writable copy at `dir/bridge_dataset/1.0.0` (the folder name TFDS looks for).
fn copy(dir: &Path) -> PathBuf {
    let root = dir.join("bridge_dataset/1.0.0");
    copy_writable(&fixture(DATASET), &root);
    root
}

fn edit_json(path: &Path, edit: impl FnOnce(&mut Value)) {
    let mut value: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    edit(&mut value);
    std::fs::write(path, serde_json::to_vec_pretty(&value).unwrap()).unwrap();
}

/// The byte offset of record `index` of a shard, walking its framing.
fn record_offset(shard: &[u8], index: usize) -> usize {
    let mut at = 0;
    for _ in 0..index {
        let len = u64::from_le_bytes(shard[at..at + 8].try_into().unwrap()) as usize;
        at += 8 + 4 + len + 4;
    }
    at
}

#[test]
fn the_clean_fixture_has_no_findings_even_when_strict() {
    let d = diagnose(&fixture(DATASET), &["--strict"]);
    assert_eq!((d.status, d.codes()), (0, Vec::<String>::new()), "{:#?}", d.findings());
}

#[test]
fn shard_lengths_against_dataset_info_are_caught_and_fixed() {
    let dir = tempfile::tempdir().unwrap();
    let root = copy(dir.path());
    edit_json(&root.join("dataset_info.json"), |info| {
        info["splits"][0]["shardLengths"] = json!(["24"]);
        info["splits"][1]["numBytes"] = json!("99");
    });
    let before = contents(&root);
    let d = diagnose(&root, &[]);
    assert_eq!(d.status, 1);
    assert_eq!(d.codes(), ["RL012", "RL013"]);
    let lengths = d.finding("RL012");
    assert_eq!(lengths["key"], "splits[train].shardLengths[0]");
    assert!(lengths["file"].as_str().unwrap().ends_with(TRAIN), "{lengths}");
    assert!(lengths["message"].as_str().unwrap().contains("holds 25 records"), "{lengths}");

    let fixed = dir.path().join("fixed/bridge_dataset/1.0.0");
    std::fs::create_dir_all(fixed.parent().unwrap()).unwrap();
    let run = cli(&["validate", s(&root), "--fix", s(&fixed), "--json"]);
    assert_eq!(run.status, 0, "{}{}", run.stdout, run.stderr);
    let report = run.json();
    let repaired = common::codes_of(&report["fixed"]["repairs"]);
    assert_eq!(repaired, ["RL012", "RL013"]);
    assert_eq!(report["fixed"]["findings"], json!([]));
    assert_eq!(contents(&root), before, "--fix changed its input");
    // The shards and features.json are copied byte for byte.
    for name in [TRAIN, "features.json"] {
        assert_eq!(std::fs::read(fixed.join(name)).unwrap(), std::fs::read(fixture(DATASET).join(name)).unwrap());
    }
}

#[test]
fn a_damaged_record_names_its_offset_and_a_cut_shard_its_framing() {
    let dir = tempfile::tempdir().unwrap();
    let root = copy(dir.path());
    let shard = root.join(TRAIN);
    let mut bytes = std::fs::read(&shard).unwrap();
    let at = record_offset(&bytes, 3);
    bytes[at + 12 + 100] ^= 0x40;
    std::fs::write(&shard, &bytes).unwrap();
    let d = diagnose(&root, &[]);
    assert_eq!(d.status, 1);
    let crc = d.finding("RL014");
    assert_eq!(crc["offset"].as_u64(), Some(at as u64));
    assert_eq!(crc["episode"], format!("{TRAIN}__3"));
    assert!(!d.has("RL020"), "a bad CRC is reported once: {:#?}", d.findings());
    // Records are not the fix's to change: nothing to repair, so nothing written.
    let unrepaired = cli(&["validate", s(&root), "--fix", s(&dir.path().join("never"))]);
    assert_eq!(unrepaired.status, 1, "{}", unrepaired.stderr);
    assert!(unrepaired.stdout.contains("nothing to repair losslessly"), "{}", unrepaired.stdout);
    assert!(!dir.path().join("never").exists());

    let cut = tempfile::tempdir().unwrap();
    let root = copy(cut.path());
    let shard = root.join(TRAIN);
    let len = std::fs::metadata(&shard).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&shard).unwrap().set_len(len - 100).unwrap();
    let framing = diagnose(&root, &[]).finding("RL011");
    assert!(framing["message"].as_str().unwrap().contains("truncated"), "{framing}");
    assert_eq!(
        framing["offset"].as_u64(),
        Some(record_offset(&std::fs::read(fixture(DATASET).join(TRAIN)).unwrap(), 24) as u64)
    );
    let refused = cli(&["validate", s(&root), "--fix", s(&cut.path().join("fixed"))]);
    assert_eq!(refused.status, 1);
    assert!(refused.stderr.contains("cannot be fixed losslessly"), "{}", refused.stderr);
    assert!(!cut.path().join("fixed").exists());
    assert!(!common::listing(cut.path()).iter().any(|n| n.contains("scizor-tmp")), "{:?}", common::listing(cut.path()));

    let missing = tempfile::tempdir().unwrap();
    let root = copy(missing.path());
    std::fs::remove_file(root.join("bridge_dataset-val.tfrecord-00000-of-00001")).unwrap();
    assert!(diagnose(&root, &[]).has("RL010"));
}

#[test]
fn features_json_against_the_records_both_ways() {
    let dir = tempfile::tempdir().unwrap();
    let root = copy(dir.path());
    let steps = "/featuresDict/features/steps/sequence/feature/featuresDict/features";
    edit_json(&root.join("features.json"), |features| {
        let step = features.pointer_mut(steps).unwrap().as_object_mut().unwrap();
        step.remove("language_embedding");
    });
    let d = diagnose(&root, &[]);
    assert_eq!((d.status, d.codes()), (0, vec!["RL021".to_string()]), "{:#?}", d.findings());
    assert_eq!(d.finding("RL021")["key"], "steps/language_embedding");

    let declared = tempfile::tempdir().unwrap();
    let root = copy(declared.path());
    edit_json(&root.join("features.json"), |features| {
        let observation = format!("{steps}/observation/featuresDict/features");
        let obs = features.pointer_mut(&observation).unwrap().as_object_mut().unwrap();
        let mut depth = obs["state"].clone();
        depth["tensor"]["shape"]["dimensions"] = json!(["1"]);
        obs.insert("depth".into(), depth);
    });
    let d = diagnose(&root, &[]);
    assert_eq!(d.status, 1);
    let f = d.finding("RL022");
    assert_eq!(f["key"], "steps/observation/depth");
    assert!(f["message"].as_str().unwrap().contains("absent from 50 of 50 records"), "{f}");
}
