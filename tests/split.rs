//! `split IN OUT --val F`: a seeded train / validation split in each format's own way, read
//! back by the format's reference reader: h5py reading robomimic's filter keys as robomimic does,
//! pyarrow and PyAV on LeRobot (info.json `splits`), tensorflow-datasets on RLDS splits.

mod common;

use common::{cli, fixture, interop, python_snippet, s, testdata};

#[test]
fn robomimic_split_writes_train_and_valid_filter_keys_and_changes_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let (a, b, c) = (dir.path().join("a.hdf5"), dir.path().join("b.hdf5"), dir.path().join("c.hdf5"));
    let summary = cli(&["split", s(&input), s(&a), "--val", "0.25", "--seed", "4", "--json"]).ok().json();
    assert_eq!((summary["train_episodes"].as_u64(), summary["val_episodes"].as_u64()), (Some(9), Some(3)));
    let again = cli(&["split", s(&input), s(&b), "--val", "0.25", "--seed", "4", "--json"]).ok().json();
    assert_eq!(again["val_keys"], summary["val_keys"], "the same seed gives the same split");
    let other = cli(&["split", s(&input), s(&c), "--val", "0.25", "--seed", "5", "--json"]).ok().json();
    assert_ne!(other["val_keys"], summary["val_keys"]);
    let val: Vec<&str> = summary["val_keys"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    python_snippet(
        r#"
import sys, h5py, numpy as np
src, out, val = h5py.File(sys.argv[1]), h5py.File(sys.argv[2]), set(sys.argv[3:])
# robomimic.utils.file_utils reads a filter key as f["mask/KEY"][:] decoded to demo names.
keys = lambda f, k: [e.decode("utf-8") for e in np.array(f["mask/" + k][:])]
train, valid = keys(out, "train"), keys(out, "valid")
assert set(valid) == val and not set(train) & set(valid), (train, valid)
assert sorted(train + valid) == sorted(out["data"].keys()) == sorted(src["data"].keys())
assert keys(out, "20_percent") == keys(src, "20_percent"), "other filter keys unchanged"
def same(a, b, path):
    if isinstance(a, h5py.Dataset):
        assert a.dtype == b.dtype and a.chunks == b.chunks and a.compression == b.compression, path
        assert np.array_equal(a[()], b[()], equal_nan=a.dtype.kind == "f"), path
    else:
        assert sorted(a.keys()) == sorted(b.keys()), path
        for k in a: same(a[k], b[k], path + "/" + k)
    for k, v in a.attrs.items():
        assert np.array_equal(np.asarray(v), np.asarray(b.attrs[k])), (path, k)
same(src["data"], out["data"], "data")
print("ok")
"#,
        &[&[s(&input), s(&a)][..], &val].concat(),
    )
    .ok();

    let run = cli(&["split", s(&input), s(&dir.path().join("t.hdf5")), "--val", "0.2", "--by-task"]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("stores no task"), "{}", run.stderr);
    let run = cli(&["split", s(&input), s(&dir.path().join("t.hdf5")), "--val", "1.0"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
    let run = cli(&["split", s(&input), s(&dir.path().join("t")), "--val", "0.2", "--to", "lerobot"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
    assert!(common::listing(dir.path()).iter().all(|f| !f.starts_with('t')), "{:?}", common::listing(dir.path()));
}

#[test]
fn lerobot_split_is_an_info_json_range_and_the_dataset_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let root = fixture("lerobot/v21_g1");
    let out = dir.path().join("split");
    let summary = cli(&["split", s(&root), s(&out), "--skip-corrupt", "--val", "0.34", "--json"]).ok().json();
    assert_eq!(summary["val_episodes"], 1);
    let run = interop(
        "check_lerobot.py",
        &["check", s(&out), "--decode-all", "--expect-episodes", "3", "--expect-frames", "1093"],
    );
    assert_eq!(run.status, 0, "check_lerobot.py:\n{}\n{}", run.stdout, run.stderr);
    let val_key = summary["val_keys"][0].as_str().unwrap().to_string();
    python_snippet(
        r#"
import sys, json, glob, pyarrow.parquet as pq
src, out, val_key = sys.argv[1], sys.argv[2], int(sys.argv[3])
info = json.load(open(out + "/meta/info.json"))
assert info["codebase_version"] == "v2.1", info["codebase_version"]
assert info["splits"] == {"train": "0:2", "val": "2:3"}, info["splits"]
# The validation episode is the last one, with the source episode's rows.
src_rows = pq.read_table(f"{src}/data/chunk-000/episode_{val_key:06d}.parquet")
out_rows = pq.read_table(f"{out}/data/chunk-000/episode_000002.parquet")
assert src_rows.column("action").to_pylist() == out_rows.column("action").to_pylist()
print("ok")
"#,
        &[s(&root), s(&out), &val_key],
    )
    .ok();
}

#[test]
fn rlds_split_by_task_keeps_the_instruction_balance_and_loads_with_tfds() {
    let dir = tempfile::tempdir().unwrap();
    let version = fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0");
    let out = dir.path().join("split");
    let summary =
        cli(&["split", s(&version), s(&out), "--val", "0.2", "--by-task", "--seed", "1", "--json"]).ok().json();
    let val = summary["val_episodes"].as_u64().unwrap();
    let out_version = out.join("bridge_dataset/1.0.0");
    let run = interop(
        "check_rlds.py",
        &[
            "loads",
            s(&out_version),
            "--expect-split",
            &format!("train={}", 50 - val),
            "--expect-split",
            &format!("val={val}"),
        ],
    );
    assert_eq!(run.status, 0, "tfds:\n{}\n{}", run.stdout, run.stderr);
    // Per instruction: the validation share is round(0.2 x its episodes), read with TensorFlow.
    python_snippet(
        r#"
import sys, glob, collections, tensorflow as tf
def instructions(pattern):
    out = []
    for path in sorted(glob.glob(pattern)):
        for raw in tf.data.TFRecordDataset(path):
            f = tf.train.Example.FromString(raw.numpy()).features.feature
            out.append(f["steps/language_instruction"].bytes_list.value[0].decode("utf-8"))
    return collections.Counter(out)
src, out = sys.argv[1], sys.argv[2]
everything = instructions(src + "/*.tfrecord-*")
val = instructions(out + "/*-val.tfrecord-*")
train = instructions(out + "/*-train.tfrecord-*")
assert train + val == everything, (train, val, everything)
for task, n in everything.items():
    assert val[task] == int(round(0.2 * n + 1e-9)) or abs(val[task] - 0.2 * n) <= 0.5, (task, n, val[task])
print("ok")
"#,
        &[s(&version), s(&out_version)],
    )
    .ok();
}
