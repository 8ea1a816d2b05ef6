//! RLDS end to end on the real Octo debug dataset, judged by tensorflow-datasets
//! (tests/interop/check_rlds.py in the test venv): reading, lossless rewrite, pruning,
//! conversions from and to robomimic, and the broken fixtures' errors.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use common::{cli, fixture, listing, python_snippet, s, testdata, Run};
use scizor_episode::{AttrValue, Column, OpenOptions, Source};
use scizor_rlds::RldsSource;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

const BRIDGE: &str = "rlds/octo_bridge_debug/bridge_dataset/1.0.0";

/// tests/interop/check_rlds.py (tensorflow-datasets).
fn tfds_check(args: &[&str]) -> Run {
    common::interop("check_rlds.py", args)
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
            metadata.insert(
                key.trim_start_matches("episode_metadata/").to_string(),
                numeric_json(value, value.step_shape.clone()),
            );
        }
        for (key, value) in &episode.attributes {
            let AttrValue::Text(t) = value else { panic!("{key}: unexpected attribute {value:?}") };
            metadata
                .insert(key.trim_start_matches("episode_metadata/").to_string(), bytes_json(&[t.as_bytes()], vec![]));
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
        assert_eq!(
            std::fs::read(input.join(&name)).unwrap(),
            std::fs::read(written.join(&name)).unwrap(),
            "{name} differs"
        );
    }
    assert_eq!(listing(&input), listing(&written));
    let loads = tfds_check(&[
        "loads",
        s(&written),
        "--expect-split",
        "train=25",
        "--expect-split",
        "val=25",
        "--expect-steps",
        "train=250",
        "--expect-steps",
        "val=250",
    ])
    .ok();
    assert!(loads.stdout.contains("\"train\""), "{}", loads.stdout);
}

/// A sidecar score table keyed by tfds_id: the last five steps of every third episode are
/// suboptimal.
fn write_sidecar(dir: &Path, input: &Path) -> PathBuf {
    let info = cli(&["info", s(input), "--json"]).ok().json();
    let keys = info["episode_keys"].as_array().expect("info --json lists episode keys");
    let lens = info["episode_lengths"].as_array().unwrap();
    let episodes: Vec<(String, u64)> =
        keys.iter().zip(lens).map(|(k, n)| (k.as_str().unwrap().to_string(), n.as_u64().unwrap())).collect();
    let spec = dir.join("episodes.json");
    std::fs::write(&spec, serde_json::to_vec(&episodes).unwrap()).unwrap();
    let out = dir.join("scores.parquet");
    python_snippet(
        "import json, sys, pyarrow as pa, pyarrow.parquet as pq\n\
         eps = json.load(open(sys.argv[1]))\n\
         ep, fr, sub = [], [], []\n\
         for i, (key, n) in enumerate(eps):\n\
         \x20   for t in range(n):\n\
         \x20       ep.append(key); fr.append(t); sub.append(0.9 if i % 3 == 0 and t >= 5 else 0.1 + (t % 3) * 0.01)\n\
         pq.write_table(pa.table({'episode': ep, 'frame': pa.array(fr, pa.int64()), 'subop_score': sub}), sys.argv[2])\n",
        &[s(&spec), s(&out)],
    )
    .ok();
    out
}

#[test]
fn pruned_rlds_loads_in_tfds_with_segment_flags_provenance_and_exact_shard_lengths() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture(BRIDGE);
    let scores = write_sidecar(dir.path(), &input);
    let out = dir.path().join("pruned");
    let run = cli(&[
        "prune",
        s(&input),
        s(&out),
        "--scores",
        s(&scores),
        "--subop-remove",
        "0.3",
        "--dedup-remove",
        "0",
        "--chunking",
        "octo",
        "--shard-size",
        "400kB",
        "--json",
    ])
    .ok()
    .json();
    let written = out.join("bridge_dataset/1.0.0");
    let shards: Vec<_> = listing(&written).into_iter().filter(|n| n.contains("-train.tfrecord-")).collect();
    assert!(shards.len() > 1, "400 kB shards split the train split: {shards:?}");
    assert_eq!(shards[0], format!("bridge_dataset-train.tfrecord-00000-of-{:05}", shards.len()));
    let checked = tfds_check(&["check-prune", s(&written), "--source", s(&input)]).ok().json();
    let total =
        |field: &str| checked["splits"].as_object().unwrap().values().map(|v| v[field].as_u64().unwrap()).sum::<u64>();
    assert_eq!(total("episodes"), run["episodes_out"].as_u64().unwrap());
    assert_eq!(total("samples"), run["transitions_kept"].as_u64().unwrap());
    assert_eq!(total("steps"), run["frames_written"].as_u64().unwrap());
    assert!(run["context_frames"].as_u64().unwrap() > 0, "octo chunking keeps context frames: {run}");
    assert!(total("steps") < 500 && total("samples") < total("steps"));
    // The features are the source's plus the declared provenance; the name and version stay.
    let features = std::fs::read_to_string(written.join("features.json")).unwrap();
    for key in
        ["scizor_source_id", "scizor_source_start", "scizor_source_end", "scizor_is_sample", "language_embedding"]
    {
        assert!(features.contains(key), "features.json declares {key}");
    }
    let info: Value = serde_json::from_slice(&std::fs::read(written.join("dataset_info.json")).unwrap()).unwrap();
    assert_eq!((info["name"].as_str(), info["version"].as_str()), (Some("bridge_dataset"), Some("1.0.0")));
    assert!(written.join("scizor_run.json").exists());
}

#[test]
fn robomimic_converted_to_rlds_loads_in_tfds() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let out = dir.path().join("rlds");
    let run = cli(&[
        "convert",
        s(&input),
        s(&out),
        "--to",
        "rlds",
        "--image-format",
        "jpeg",
        "--language",
        "lift the cube",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(run["episodes_out"], 12);
    let written = out.join("robomimic_small/1.0.0");
    // The conversion keeps what curation watches: robomimic's end-effector and gripper state.
    let roles = cli(&["info", s(&written), "--json"]).ok().json()["roles"].clone();
    assert_eq!(roles["state"], serde_json::json!(["observation/robot0_eef_pos"]), "{roles}");
    assert_eq!(roles["gripper"], "observation/robot0_gripper_qpos", "{roles}");
    tfds_check(&["loads", s(&written), "--expect-split", "train=12", "--expect-steps", "train=557", "--decode"]).ok();
    let dump_path = dir.path().join("dump.json");
    tfds_check(&["dump", s(&written), s(&dump_path)]).ok();
    let dump: Value = serde_json::from_slice(&std::fs::read(&dump_path).unwrap()).unwrap();
    let first = &dump["episodes"][0]["steps"];
    assert_eq!(first["action"]["shape"][1], 7);
    assert_eq!(first["language_instruction"]["text"][0], "lift the cube");
    assert_eq!(first["is_first"]["values"][0], true);
    let last = first["is_last"]["values"].as_array().unwrap();
    assert_eq!(last.iter().filter(|v| **v == json!(true)).count(), 1);
    assert_eq!(last.last().unwrap(), &json!(true));
    let image_sha = &first["observation/agentview_image"]["sha256"];
    assert!(image_sha.as_array().unwrap().len() > 30, "one JPEG per step");
    // float64 actions are stored as float32, as TFDS itself does: compare at that width.
    let source = scizor_robomimic::RobomimicSource::open(&input).unwrap();
    let actions = source.read_episode(0).unwrap().numeric("actions").unwrap().to_f64();
    let stored: Vec<f64> = first["action"]["values"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert_eq!(stored.len(), actions.len());
    assert!(stored.iter().zip(&actions).all(|(a, b)| *a as f32 == *b as f32));
}

#[test]
fn every_broken_fixture_gives_its_clear_error_and_writes_nothing() {
    let cases = [
        ("bad_data_crc", "bridge_dataset-train.tfrecord-00000-of-00002: episode bridge_dataset-train.tfrecord-00000-of-00002__0: record 0 at byte offset 0: payload CRC mismatch"),
        ("no_features", "features.json is missing"),
        ("no_version", "dataset_info.json: no `version`"),
        ("no_shardlen", "split train: no `shardLengths`"),
        ("wrong_shardlen_small", "holds 6 records but dataset_info.json shardLengths says 3 for split train shard 0"),
        ("wrong_shardlen_big", "holds 6 records but dataset_info.json shardLengths says 9 for split train shard 0"),
        ("name_mismatch", "other_name-train.tfrecord-00000-of-00002: shard file not found"),
        ("unpadded_names", "bridge_dataset-train.tfrecord-00000-of-00002: shard file not found"),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (variant, expected) in cases {
        let input = fixture(&format!("rlds/broken/{variant}/bridge_dataset"));
        let out = dir.path().join(variant);
        let run = cli(&["convert", s(&input), s(&out)]);
        assert_eq!(run.status, 1, "{variant}: {}", run.stderr);
        assert!(run.stderr.contains(expected), "{variant}: expected {expected:?} in:\n{}", run.stderr);
        assert_eq!(run.stderr.lines().count(), 1, "{variant}: one clear line:\n{}", run.stderr);
        assert!(!out.exists(), "{variant}: nothing written");
    }
    assert_eq!(listing(dir.path()), Vec::<String>::new(), "no temporary output left behind");
    // The positive control loads, in our reader and in TFDS.
    let minimal = fixture("rlds/broken/minimal/bridge_dataset/1.0.0");
    let info = cli(&["info", s(&minimal), "--json"]).ok().json();
    assert_eq!(info["episodes"], 22);
    tfds_check(&["loads", s(&minimal), "--expect-split", "train=11", "--expect-split", "val=11"]).ok();
}

#[test]
fn skip_corrupt_leaves_out_and_counts_the_bad_episode() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture("rlds/broken/bad_data_crc/bridge_dataset");
    let out = dir.path().join("out");
    let run = cli(&["convert", s(&input), s(&out), "--skip-corrupt", "--json"]).ok();
    assert!(
        run.stderr.contains("skipped corrupt episode bridge_dataset-train.tfrecord-00000-of-00002__0"),
        "{}",
        run.stderr
    );
    assert_eq!(run.json()["episodes_out"], 21);
    let written = out.join("bridge_dataset/1.0.0");
    tfds_check(&["loads", s(&written), "--expect-split", "train=10", "--expect-split", "val=11"]).ok();
    let validate = cli(&["validate", s(&input)]);
    assert_ne!(validate.status, 0);
    assert!(validate.stdout.contains("payload CRC mismatch") || validate.stderr.contains("payload CRC mismatch"));
}

#[test]
fn oxe_subset_by_mixture_writes_a_data_dir_with_weights_and_reports_missing_datasets() {
    let dir = tempfile::tempdir().unwrap();
    let oxe_root = dir.path().join("oxe");
    std::fs::create_dir(&oxe_root).unwrap();
    std::os::unix::fs::symlink(fixture("rlds/octo_bridge_debug/bridge_dataset"), oxe_root.join("bridge_dataset"))
        .unwrap();
    let scores_dir = dir.path().join("scores");
    std::fs::create_dir(&scores_dir).unwrap();
    let sidecar = write_sidecar(dir.path(), &fixture(BRIDGE));
    std::fs::rename(&sidecar, scores_dir.join("bridge_dataset.parquet")).unwrap();

    let out = dir.path().join("subset");
    let run = cli(&[
        "oxe",
        s(&oxe_root),
        s(&out),
        "--mixture",
        "rt-x",
        "--curate",
        "--scores-dir",
        s(&scores_dir),
        "--subop-remove",
        "0.3",
        "--dedup-remove",
        "0",
        "--json",
    ])
    .ok()
    .json();
    let missing = run["missing"].as_array().unwrap();
    assert_eq!(missing.len(), 10, "RT-X has 11 datasets, one is here: {run}");
    assert!(missing.contains(&json!("fractal20220817_data")));
    let mixture: Value = serde_json::from_slice(&std::fs::read(out.join("scizor_mixture.json")).unwrap()).unwrap();
    assert_eq!(mixture["weights"], json!([["bridge_dataset", 1.0]]));
    assert_eq!(mixture["mixture"], "rtx");
    let bridge = &run["datasets"]["bridge_dataset"];
    assert!(bridge["scores"].as_str().unwrap().contains("bridge_dataset.parquet"), "{bridge}");
    let written = out.join("bridge_dataset/1.0.0");
    let checked = tfds_check(&["check-prune", s(&written), "--source", s(&fixture(BRIDGE))]).ok().json();
    let samples: u64 = checked["splits"].as_object().unwrap().values().map(|v| v["samples"].as_u64().unwrap()).sum();
    assert_eq!(samples, bridge["transitions_kept"].as_u64().unwrap());

    // Without --curate the datasets are copied losslessly; an unknown mixture is an error.
    let copy = dir.path().join("copy");
    cli(&["oxe", s(&oxe_root), s(&copy), "--datasets", "bridge_dataset,toto", "--quiet"]).ok();
    let shard = "bridge_dataset/1.0.0/bridge_dataset-train.tfrecord-00000-of-00001";
    assert_eq!(std::fs::read(copy.join(shard)).unwrap(), std::fs::read(oxe_root.join(shard)).unwrap());
    let bad = cli(&["oxe", s(&oxe_root), s(&dir.path().join("x")), "--mixture", "no_such_mix"]);
    assert_eq!(bad.status, 1);
    assert!(bad.stderr.contains("unknown mixture \"no_such_mix\""), "{}", bad.stderr);
}

#[test]
fn unify_actions_writes_the_profiles_7dof_action_and_keeps_the_native_one() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("unified");
    cli(&["convert", s(&fixture(BRIDGE)), s(&out), "--unify-actions", "--quiet"]).ok();
    let dump_path = dir.path().join("dump.json");
    tfds_check(&["dump", s(&out.join("bridge_dataset/1.0.0")), s(&dump_path)]).ok();
    let dump: Value = serde_json::from_slice(&std::fs::read(&dump_path).unwrap()).unwrap();
    let steps = &dump["episodes"][0]["steps"];
    let values = |key: &str| -> Vec<f64> {
        steps[key]["values"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
    };
    let (action, native, state) = (values("action"), values("action_native"), values("observation/state"));
    assert_eq!(native.len(), 70);
    // bridge: xyz and rotation relabelled from state deltas, gripper binarised; last step still.
    for t in 0..9 {
        for j in 0..6 {
            let delta = (state[(t + 1) * 7 + j] as f32 - state[t * 7 + j] as f32) as f64;
            assert!((action[t * 7 + j] - delta).abs() < 1e-6, "step {t} dim {j}");
        }
        assert!(action[t * 7 + 6] == 0.0 || action[t * 7 + 6] == 1.0);
    }
    assert!(action[63..69].iter().all(|v| *v == 0.0));
}

#[test]
fn rlds_converted_to_robomimic_reads_in_h5py_with_the_tfds_values() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bridge.hdf5");
    let run = cli(&["convert", s(&fixture(BRIDGE)), s(&out), "--to", "robomimic", "--json"]).ok().json();
    assert_eq!(run["episodes_out"], 50);
    cli(&["validate", s(&out)]).ok();
    let tfds_dump = dir.path().join("tfds.json");
    tfds_check(&["dump", s(&fixture(BRIDGE)), s(&tfds_dump)]).ok();
    // h5py reads the file as robomimic does: demos in order, actions bit-equal to TFDS's, one
    // decoded uint8 frame per step, total = sum of num_samples, env_args JSON with the fps.
    let checked = python_snippet(
        "import json, sys, h5py, numpy as np\n\
         dump = json.load(open(sys.argv[2]))\n\
         f = h5py.File(sys.argv[1], 'r')\n\
         demos = sorted(f['data'], key=lambda n: int(n.split('_')[1]))\n\
         assert len(demos) == 50, len(demos)\n\
         assert f['data'].attrs['total'] == sum(f['data'][d].attrs['num_samples'] for d in demos) == 500\n\
         env = json.loads(f['data'].attrs['env_args'])\n\
         assert env['env_kwargs']['control_freq'] == 5.0, env\n\
         for d, ep in zip(demos, dump['episodes']):\n\
         \x20   g = f['data'][d]\n\
         \x20   a = g['actions'][()]\n\
         \x20   assert a.dtype == np.float32 and a.shape == (10, 7), (a.dtype, a.shape)\n\
         \x20   assert a.reshape(-1).tolist() == ep['steps']['action']['values'], d\n\
         \x20   img = g['obs/image_0']\n\
         \x20   assert img.dtype == np.uint8 and img.shape == (10, 64, 64, 3), img.shape\n\
         \x20   assert g['obs/state'].shape == (10, 7)\n\
         print(json.dumps({'demos': len(demos)}))\n",
        &[s(&out), s(&tfds_dump)],
    )
    .ok();
    assert!(checked.stdout.contains("\"demos\": 50"), "{}", checked.stdout);
}

#[test]
fn a_name_folder_means_its_newest_version_with_features() {
    let dir = tempfile::tempdir().unwrap();
    let name_dir = dir.path().join("bridge_dataset");
    std::fs::create_dir(&name_dir).unwrap();
    // 0.9.0 and 1.0.0 are datasets; 2.0.0 has no features.json, so TFDS would not count it.
    std::os::unix::fs::symlink(fixture("rlds/broken/minimal/bridge_dataset/1.0.0"), name_dir.join("0.9.0")).unwrap();
    std::os::unix::fs::symlink(fixture(BRIDGE), name_dir.join("1.0.0")).unwrap();
    std::fs::create_dir(name_dir.join("2.0.0")).unwrap();
    let info = cli(&["info", s(&name_dir), "--json"]).ok().json();
    assert_eq!(info["path"], s(&name_dir.join("1.0.0")));
    assert_eq!(info["episodes"], 50);
}

/// SCIZOR's OXE score files (scores.npy + traj_meta.pkl) written by numpy and pickle as the
/// reference does, beside the dataset's version folder (score_dir = data_dir).
fn write_reference_scores(name_dir: &Path) {
    let info = cli(&["info", s(name_dir), "--json"]).ok().json();
    let spec = name_dir.join("episodes.json");
    std::fs::write(&spec, serde_json::to_vec(&json!([info["episode_keys"], info["episode_lengths"]])).unwrap())
        .unwrap();
    python_snippet(
        "import json, pickle, sys, numpy as np\n\
         keys, lens = json.load(open(sys.argv[1] + '/episodes.json'))\n\
         scores, meta = [], {}\n\
         for i, (k, n) in enumerate(zip(keys, lens)):\n\
         \x20   meta[k.encode()] = {'start': len(scores), 'end': len(scores) + n, 'language_instruction': b''}\n\
         \x20   scores += [0.9 if i % 3 == 0 and t >= 5 else 0.1 + (t % 3) * 0.01 for t in range(n)]\n\
         np.save(sys.argv[1] + '/scores.npy', np.array(scores, dtype=np.float32))\n\
         pickle.dump({'traj_meta': meta}, open(sys.argv[1] + '/traj_meta.pkl', 'wb'))\n",
        &[s(name_dir)],
    )
    .ok();
    std::fs::remove_file(spec).unwrap();
}

#[test]
fn scizor_reference_oxe_scores_are_read_beside_the_dataset_and_written_by_score() {
    let dir = tempfile::tempdir().unwrap();
    let name_dir = dir.path().join("oxe/bridge_dataset");
    std::fs::create_dir_all(&name_dir).unwrap();
    std::os::unix::fs::symlink(fixture(BRIDGE), name_dir.join("1.0.0")).unwrap();
    write_reference_scores(&name_dir);

    // prune finds them as the dataset's own scores and decides as from the same sidecar.
    let flags = ["--subop-remove", "0.3", "--dedup-threshold", "2", "--json"];
    let native = cli(&[&["prune", s(&name_dir), s(&dir.path().join("a"))][..], &flags].concat()).ok().json();
    assert!(native["scores"].as_str().unwrap().contains("subop from the dataset"), "{}", native["scores"]);
    let sidecar = write_sidecar(dir.path(), &fixture(BRIDGE));
    let with_sidecar =
        cli(&[&["prune", s(&fixture(BRIDGE)), s(&dir.path().join("b")), "--scores", s(&sidecar)][..], &flags].concat())
            .ok()
            .json();
    assert_eq!(native["transitions_kept"], with_sidecar["transitions_kept"]);
    assert_eq!(native["episodes_out"], with_sidecar["episodes_out"]);

    // score --write-native writes them for the reference trainers: numpy + pickle read them
    // back, scores[start:end] per tfds_id equal to the sidecar.
    let table = dir.path().join("written.parquet");
    let out = dir.path().join("native");
    cli(&["score", s(&name_dir), "--out", s(&table), "--write-native", s(&out), "--dedup-threshold", "2", "--quiet"])
        .ok();
    let checked = python_snippet(
        "import json, pickle, sys, numpy as np, pyarrow.parquet as pq\n\
         scores = np.load(sys.argv[1] + '/bridge_dataset/scores.npy')\n\
         meta = pickle.load(open(sys.argv[1] + '/bridge_dataset/traj_meta.pkl', 'rb'))['traj_meta']\n\
         t = pq.read_table(sys.argv[2]).to_pydict()\n\
         by = {}\n\
         for e, f, v in zip(t['episode'], t['frame'], t['subop_score']): by.setdefault(e, {})[f] = v\n\
         assert scores.dtype == np.float64 and len(meta) == 50, (scores.dtype, len(meta))\n\
         for k, m in meta.items():\n\
         \x20   ours = scores[m['start']:m['end']].tolist()\n\
         \x20   assert ours == [by[k.decode()][i] for i in range(len(ours))], k\n\
         print(json.dumps({'episodes': len(meta), 'rows': int(scores.shape[0])}))\n",
        &[s(&out), s(&table)],
    )
    .ok();
    assert!(checked.stdout.contains("\"rows\": 500"), "{}", checked.stdout);
    assert!(out.join("bridge_dataset/1.0.0/features.json").exists(), "the dataset is copied beside its scores");
}

#[test]
fn validate_lists_a_wrong_num_bytes_and_a_folder_octo_would_not_find() {
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("renamed/1.0.0");
    std::fs::create_dir_all(&copy).unwrap();
    let source = fixture("rlds/broken/minimal/bridge_dataset/1.0.0");
    for name in listing(&source) {
        std::fs::copy(source.join(&name), copy.join(&name)).unwrap();
    }
    let info_path = copy.join("dataset_info.json");
    let mut info: Value = serde_json::from_slice(&std::fs::read(&info_path).unwrap()).unwrap();
    info["splits"][0]["numBytes"] = json!("12345");
    std::fs::write(&info_path, serde_json::to_vec(&info).unwrap()).unwrap();
    // Both are warnings: TFDS reads the dataset, so only --strict fails on them.
    assert_eq!(cli(&["validate", s(&copy)]).status, 0);
    let run = cli(&["validate", s(&copy), "--json", "--strict"]);
    assert_eq!(run.status, 1, "{}", run.stdout);
    let report = run.json();
    assert_eq!((report["errors"].as_u64(), report["warnings"].as_u64()), (Some(0), Some(2)));
    let codes: Vec<&str> = report["findings"].as_array().unwrap().iter().map(|v| v["code"].as_str().unwrap()).collect();
    assert_eq!(codes, ["RL003", "RL013"]);
    let messages: Vec<&str> =
        report["findings"].as_array().unwrap().iter().map(|v| v["message"].as_str().unwrap()).collect();
    assert_eq!(messages.len(), 2, "{messages:?}");
    assert!(
        messages.iter().any(|m| m.contains("dataset_info.json says 12345 bytes, the records hold 1075366")),
        "{messages:?}"
    );
    assert!(messages.iter().any(|m| m.contains("the dataset folder is \"renamed\"")), "{messages:?}");
}
