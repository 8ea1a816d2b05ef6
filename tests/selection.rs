//! Episode selection on convert and prune (`--episodes`, `--exclude-episodes`, `--min-length`,
//! `--filter-key`, `--task`), end to end on the real binary, with each format's reference reader
//! reading what was written: h5py (robomimic's filter keys as robomimic reads them), pyarrow and
//! PyAV (LeRobot), tensorflow-datasets (RLDS).

mod common;

use common::{cli, fixture, interop, python_snippet, s, testdata};

const BRIDGE: &str = "rlds/octo_bridge_debug/bridge_dataset/1.0.0";

#[test]
fn robomimic_selection_writes_the_chosen_demos_unchanged_and_filter_keys_name_only_written_demos() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let out = dir.path().join("subset.hdf5");
    // Positions 0-2 in the file's order (demo_0, demo_1, demo_2), demo_9 by key, minus demo_1.
    let summary =
        cli(&["convert", s(&input), s(&out), "--episodes", "0-2,demo_9", "--exclude-episodes", "demo_1", "--json"])
            .ok()
            .json();
    assert_eq!(summary["episodes_selected"], 3);
    // robomimic's own filter-key reading (robomimic.utils.file_utils: f["mask/KEY"][:] decoded)
    // finds every listed demo, and the values are the input's, byte for byte.
    python_snippet(
        r#"
import sys, h5py, numpy as np
src, out = h5py.File(sys.argv[1]), h5py.File(sys.argv[2])
assert sorted(out["data"].keys()) == ["demo_0", "demo_2", "demo_9"], list(out["data"].keys())
for key in out["mask"]:
    demos = [e.decode("utf-8") for e in np.array(out["mask/" + key][:])]
    assert all(d in out["data"] for d in demos), (key, demos)
    want = [e.decode("utf-8") for e in np.array(src["mask/" + key][:]) if e.decode("utf-8") in out["data"]]
    assert demos == want, (key, demos, want)
def same(a, b, path):
    if isinstance(a, h5py.Dataset):
        assert a.dtype == b.dtype and np.array_equal(a[()], b[()]), path
    else:
        assert sorted(a.keys()) == sorted(b.keys()), path
        for k in a: same(a[k], b[k], path + "/" + k)
    assert dict(a.attrs) .keys() == dict(b.attrs).keys(), path
for d in out["data"]:
    same(src["data/" + d], out["data/" + d], d)
print("ok")
"#,
        &[s(&input), s(&out)],
    )
    .ok();

    // --filter-key: robomimic's valid mask; --min-length in frames and seconds (20 Hz).
    let valid = dir.path().join("valid.hdf5");
    let summary = cli(&["convert", s(&input), s(&valid), "--filter-key", "valid", "--json"]).ok().json();
    assert_eq!(summary["episodes_selected"], 1);
    let info = cli(&["info", s(&input), "--json"]).ok().json();
    let lengths: Vec<u64> = info["episode_lengths"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    let long = dir.path().join("long.hdf5");
    let summary = cli(&["prune", s(&input), s(&long), "--min-length", "2.5s", "--json"]).ok().json();
    assert_eq!(summary["episodes_selected"].as_u64().unwrap(), lengths.iter().filter(|l| **l >= 50).count() as u64);
    assert_eq!(summary["transitions_in"].as_u64().unwrap(), lengths.iter().filter(|l| **l >= 50).sum::<u64>());
}

#[test]
fn a_selection_naming_what_is_not_there_is_an_error_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let out = dir.path().join("out.hdf5");
    for (flags, want) in [
        (&["--episodes", "demo_4"][..], "--episodes: episode demo_4 is not in the dataset"),
        (&["--episodes", "12"][..], "past the last of 12 episodes"),
        (
            &["--filter-key", "test"][..],
            "--filter-key test: no such filter key or split (it has: 20_percent, train, valid)",
        ),
        (&["--min-length", "1000"][..], "selects no episode"),
        (&["--task", "lift"][..], "stores no task"),
    ] {
        let run = cli(&[&["convert", s(&input), s(&out)][..], flags].concat());
        assert_eq!(run.status, 1, "{flags:?}: {}", run.stderr);
        assert!(run.stderr.contains(want) && run.stderr.contains("robomimic_small.hdf5"), "{flags:?}: {}", run.stderr);
        assert!(common::listing(dir.path()).is_empty(), "{flags:?} left {:?}", common::listing(dir.path()));
    }
    let run = cli(&["convert", s(&input), s(&out), "--episodes", "0", "--shard", "0/2"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
}

#[test]
fn lerobot_selection_by_episode_index_and_task_reads_back_with_pyarrow_and_pyav() {
    let dir = tempfile::tempdir().unwrap();
    let root = fixture("lerobot/v21_g1");
    let out = dir.path().join("two");
    // LeRobot's numbers are episode_index values: the fixture holds 1, 2 and 4 (393, 343, 357 frames).
    let summary = cli(&["convert", s(&root), s(&out), "--skip-corrupt", "--episodes", "2,4", "--json"]).ok().json();
    assert_eq!(summary["episodes_selected"], 2);
    let run = interop(
        "check_lerobot.py",
        &["check", s(&out), "--decode-all", "--expect-episodes", "2", "--expect-frames", "700"],
    );
    assert_eq!(run.status, 0, "check_lerobot.py:\n{}\n{}", run.stdout, run.stderr);
    python_snippet(
        r#"
import sys, json, pyarrow.parquet as pq, glob
out = sys.argv[1]
rows = [json.loads(l) for l in open(out + "/meta/episodes.jsonl")] if glob.glob(out + "/meta/episodes.jsonl") else pq.read_table(glob.glob(out + "/meta/episodes/*/*.parquet")[0]).to_pylist()
assert sorted(r["length"] for r in rows) == [343, 357], rows
print("ok")
"#,
        &[s(&out)],
    )
    .ok();

    let by_task = dir.path().join("task");
    let summary =
        cli(&["convert", s(&root), s(&by_task), "--skip-corrupt", "--task", "YELLOW bottle", "--json"]).ok().json();
    assert_eq!(summary["episodes_selected"], 3, "case-insensitive part of the task");
    let run = cli(&["convert", s(&root), s(&dir.path().join("none")), "--skip-corrupt", "--task", "red cup"]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("selects no episode"), "{}", run.stderr);
}

#[test]
fn rlds_selection_by_split_and_instruction_loads_with_tfds() {
    let dir = tempfile::tempdir().unwrap();
    let version = fixture(BRIDGE);
    let val = dir.path().join("val");
    let summary = cli(&["convert", s(&version), s(&val), "--filter-key", "val", "--json"]).ok().json();
    assert_eq!(summary["episodes_selected"], 25);
    let run = interop("check_rlds.py", &["loads", s(&val.join("bridge_dataset/1.0.0")), "--expect-split", "val=25"]);
    assert_eq!(run.status, 0, "tfds:\n{}\n{}", run.stdout, run.stderr);

    // --task against TensorFlow's own count of the episodes whose instruction holds "put".
    let put = dir.path().join("put");
    let summary = cli(&["convert", s(&version), s(&put), "--task", "put", "--json"]).ok().json();
    let count = python_snippet(
        r#"
import sys, glob, tensorflow as tf
n = 0
for path in sorted(glob.glob(sys.argv[1] + "/*.tfrecord-*")):
    for raw in tf.data.TFRecordDataset(path):
        f = tf.train.Example.FromString(raw.numpy()).features.feature
        text = f["steps/language_instruction"].bytes_list.value[0].decode("utf-8")
        n += "put" in text.lower()
print(n)
"#,
        &[s(&version)],
    )
    .ok();
    let want: u64 = count.stdout.trim().parse().unwrap();
    assert!(want > 0 && want < 50, "{want}");
    assert_eq!(summary["episodes_selected"].as_u64().unwrap(), want);
    let run = interop("check_rlds.py", &["loads", s(&put.join("bridge_dataset/1.0.0"))]);
    assert_eq!(run.status, 0, "tfds:\n{}\n{}", run.stdout, run.stderr);
}
