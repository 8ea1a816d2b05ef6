//! `--drop-feature` and `--rename-feature` on convert and prune, on every format that takes
//! them, read back by each format's reference reader (h5py, pyarrow + PyAV, tensorflow-datasets),
//! and the edits a format forbids refused before anything is written.

mod common;

use common::{cli, fixture, interop, python_snippet, s, testdata};

#[test]
fn robomimic_edits_drop_and_rename_datasets_and_their_next_obs_pairs_values_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let out = dir.path().join("edited.hdf5");
    let edits =
        ["--drop-feature", "obs/robot0_eye_in_hand_image", "--rename-feature", "obs/agentview_image=obs/front_image"];
    cli(&[&["convert", s(&input), s(&out), "--quiet"][..], &edits[..]].concat()).ok();
    // A prune's cut demos take the same edits.
    let ranges = dir.path().join("cut.csv");
    std::fs::write(&ranges, "episode,start,end\ndemo_0,0,10\n").unwrap();
    let pruned = dir.path().join("pruned.hdf5");
    cli(&[&["prune", s(&input), s(&pruned), "--remove-frames", s(&ranges), "--no-scores", "--quiet"][..], &edits[..]]
        .concat())
    .ok();
    python_snippet(
        r#"
import sys, h5py, numpy as np
src, out, pruned = (h5py.File(p) for p in sys.argv[1:4])
for d in src["data"]:
    s, o = src["data/" + d], out["data/" + d]
    for g in ("obs", "next_obs"):
        assert "robot0_eye_in_hand_image" not in o[g] and "agentview_image" not in o[g], (d, list(o[g]))
        a, b = s[g + "/agentview_image"], o[g + "/front_image"]
        assert a.dtype == b.dtype and a.chunks == b.chunks and a.compression == b.compression, d
        assert np.array_equal(a[()], b[()]), d
        for k in ("object", "robot0_eef_pos", "robot0_gripper_qpos"):
            assert np.array_equal(s[g + "/" + k][()], o[g + "/" + k][()]), (d, k)
    assert np.array_equal(s["actions"][()], o["actions"][()]), d
    assert dict(s.attrs)["num_samples"] == dict(o.attrs)["num_samples"], d
first = [k for k in pruned["data"]][0]
cut = pruned["data/" + first]
assert "front_image" in cut["obs"] and "agentview_image" not in cut["obs"] and "robot0_eye_in_hand_image" not in cut["obs"]
print("ok")
"#,
        &[s(&input), s(&out), s(&pruned)],
    )
    .ok();
}

#[test]
fn edits_a_format_forbids_are_errors_naming_the_key_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let out = dir.path().join("out.hdf5");
    for (flags, status, want) in [
        (&["--drop-feature", "actions"][..], 1, "actions: robomimic requires it"),
        (&["--rename-feature", "obs/agentview_image=obs/robot0_eef_pos"][..], 1, "two features would have this name"),
        (&["--rename-feature", "obs/agentview_image=front"][..], 1, "keeps its group"),
        (&["--drop-feature", "obs/camera"][..], 1, "no feature obs/camera"),
        (&["--drop-feature", "obs/object", "--rename-feature", "obs/object=obs/thing"][..], 2, "edited twice"),
        (&["--rename-feature", "obs/object"][..], 2, "expected OLD=NEW"),
    ] {
        let run = cli(&[&["convert", s(&input), s(&out)][..], flags].concat());
        assert_eq!(run.status, status, "{flags:?}: {}", run.stderr);
        assert!(run.stderr.contains(want), "{flags:?}: {}", run.stderr);
        assert!(common::listing(dir.path()).is_empty(), "{flags:?} left {:?}", common::listing(dir.path()));
    }
    // Within one format only.
    let run =
        cli(&["convert", s(&input), s(&dir.path().join("lr")), "--to", "lerobot", "--drop-feature", "obs/object"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
    let lerobot = fixture("lerobot/v21_g1");
    let run =
        cli(&["convert", s(&lerobot), s(&dir.path().join("lr")), "--skip-corrupt", "--drop-feature", "timestamp"]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("timestamp: lerobot writes and requires it"), "{}", run.stderr);
    let bridge = fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0");
    let run = cli(&["convert", s(&bridge), s(&dir.path().join("rl")), "--drop-feature", "is_first"]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("is_first: RLDS requires it"), "{}", run.stderr);
    assert!(common::listing(dir.path()).is_empty(), "left {:?}", common::listing(dir.path()));
}

#[test]
fn lerobot_edits_rename_the_camera_with_its_videos_and_stats_and_drop_the_state() {
    let dir = tempfile::tempdir().unwrap();
    let root = fixture("lerobot/v21_g1");
    let out = dir.path().join("edited");
    cli(&[
        "convert",
        s(&root),
        s(&out),
        "--skip-corrupt",
        "--quiet",
        "--rename-feature",
        "observation/cam_high=observation.images.front",
        "--drop-feature",
        "observation/state",
    ])
    .ok();
    let run = interop(
        "check_lerobot.py",
        &["check", s(&out), "--decode-all", "--expect-episodes", "3", "--expect-frames", "1093"],
    );
    assert_eq!(run.status, 0, "check_lerobot.py:\n{}\n{}", run.stdout, run.stderr);
    python_snippet(
        r#"
import sys, json, glob, av, numpy as np, pyarrow.parquet as pq
src, out = sys.argv[1], sys.argv[2]
info = json.load(open(out + "/meta/info.json"))
assert "observation.images.front" in info["features"] and "observation.state" not in info["features"], list(info["features"])
assert "observation.images.cam_high" not in info["features"]
stats = json.load(open(out + "/meta/stats.json"))
assert "observation.images.front" in stats and "observation.state" not in stats, list(stats)
data = pq.read_table(sorted(glob.glob(out + "/data/*/*.parquet"))[0])
assert "observation.state" not in data.column_names and "action" in data.column_names, data.column_names
hf = json.loads(data.schema.metadata[b"huggingface"])
assert "observation.state" not in json.dumps(hf), "the schema metadata describes the columns written"
# The video under its new key holds the source's frames.
def first_frame(path):
    with av.open(path) as c:
        return next(c.decode(video=0)).to_ndarray(format="rgb24")
a = first_frame(src + "/videos/chunk-000/observation.images.cam_high/episode_000001.mp4")
b = first_frame(sorted(glob.glob(out + "/videos/observation.images.front/*/*.mp4"))[0])
assert np.array_equal(a, b)
print("ok")
"#,
        &[s(&root), s(&out)],
    )
    .ok();
}

#[test]
fn rlds_edits_rewrite_features_json_and_the_examples_and_tfds_reads_them() {
    let dir = tempfile::tempdir().unwrap();
    let version = fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0");
    let out = dir.path().join("edited");
    cli(&[
        "convert",
        s(&version),
        s(&out),
        "--quiet",
        "--drop-feature",
        "observation/image_3",
        "--rename-feature",
        "observation/image_0=observation/front",
    ])
    .ok();
    let out_version = out.join("bridge_dataset/1.0.0");
    let run = interop(
        "check_rlds.py",
        &["loads", s(&out_version), "--decode", "--expect-split", "train=25", "--expect-split", "val=25"],
    );
    assert_eq!(run.status, 0, "tfds:\n{}\n{}", run.stdout, run.stderr);
    python_snippet(
        r#"
import sys, glob, tensorflow_datasets as tfds, tensorflow as tf
src, out = sys.argv[1], sys.argv[2]
builder = tfds.builder_from_directory(out)
obs = builder.info.features["steps"]["observation"]
assert "front" in obs and "image_0" not in obs and "image_3" not in obs, list(obs.keys())
def steps(path, key):
    for raw in tf.data.TFRecordDataset(sorted(glob.glob(path + "/*-train.tfrecord-*"))[0]).take(1):
        return list(tf.train.Example.FromString(raw.numpy()).features.feature[key].bytes_list.value)
assert steps(src, "steps/observation/image_0") == steps(out, "steps/observation/front")
print("ok")
"#,
        &[s(&version), s(&out_version)],
    )
    .ok();
}
