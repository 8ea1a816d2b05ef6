//! LeRobot end to end on the real v2.1 (AV1 video) and v3.0 fixtures and on datasets we
//! write: values as pyarrow reads them, frames as PyAV decodes them by lerobot's rule, the
//! invariants of the format checked by tests/interop/check_lerobot.py (pyarrow + PyAV only).

mod common;

use std::path::Path;

use common::{cli, fixture, interop, python_snippet, s, testdata};
use serde_json::Value;

fn check(root: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["check", s(root), "--decode-all"];
    args.extend_from_slice(extra);
    let run = interop("check_lerobot.py", &args);
    assert_eq!(run.status, 0, "check_lerobot.py found violations:\n{}\n{}", run.stdout, run.stderr);
    run.json()
}

fn mp4_hashes(root: &Path) -> Value {
    interop("check_lerobot.py", &["mp4-sha", s(root)]).ok().json()
}

/// Frame-level scores that mark frames [len/3, len/3 + 8) of episodes 0 and 3 as suboptimal,
/// so pruning must cut inside those episodes.
fn cut_scores(root: &Path, out: &Path) {
    python_snippet(
        r#"
import sys, pyarrow as pa, pyarrow.parquet as pq
root, out = sys.argv[1], sys.argv[2]
t = pq.read_table(root + "/meta/episodes/chunk-000/file-000.parquet", columns=["episode_index", "length"]).to_pydict()
rows = {"episode": [], "frame": [], "subop_score": [], "dedup_max_sim": []}
for e, n in zip(t["episode_index"], t["length"]):
    for f in range(n):
        bad = e in (0, 3) and n // 3 <= f < n // 3 + 8
        rows["episode"].append(str(e)); rows["frame"].append(f)
        rows["subop_score"].append(0.9 if bad else 0.1); rows["dedup_max_sim"].append(0.0)
pq.write_table(pa.table(rows), out)
"#,
        &[s(root), s(out)],
    )
    .ok();
}

const PRUNE_FLAGS: &[&str] =
    &["--subop-threshold", "0.5", "--dedup-threshold", "2", "--history", "1", "--horizon", "1", "--quiet"];

#[test]
fn v30_fixture_reads_with_pyarrow_values_and_validate_names_its_contradictions() {
    let root = fixture("lerobot/v30_rerun");
    let info = cli(&["info", s(&root), "--json"]).ok().json();
    assert_eq!(info["format"], "lerobot");
    assert_eq!(info["episodes"], 3);
    assert_eq!(info["steps"], 899);
    assert_eq!(info["fps"], 30.0);

    // The data columns, read through our driver into robomimic, equal pyarrow's values.
    let dir = tempfile::tempdir().unwrap();
    let h5 = dir.path().join("r30.hdf5");
    cli(&["convert", s(&root), s(&h5), "--skip-corrupt", "--quiet"]).ok();
    python_snippet(
        r#"
import sys, h5py, numpy as np, pyarrow.parquet as pq
root, h5 = sys.argv[1], sys.argv[2]
t = pq.read_table(root + "/data/chunk-000/file-000.parquet")
ep = np.array(t["episode_index"].to_pylist())
with h5py.File(h5) as f:
    for e in range(3):
        for col, key in (("action", "actions"), ("observation.state", "obs/state")):
            want = np.array(t[col].to_pylist(), dtype=np.float32)[ep == e]
            got = f[f"data/demo_{e}/{key}"][()]
            assert got.dtype == np.float32, got.dtype
            assert np.array_equal(got, want), (e, col)
print("ok")
"#,
        &[s(&root), s(&h5)],
    )
    .ok();

    let run = cli(&["validate", s(&root), "--json"]);
    assert_ne!(run.status, 0, "the fixture's info.json contradicts itself");
    let text = run.stdout.clone() + &run.stderr;
    assert!(text.contains("total_frames") && text.contains("14983") && text.contains("899"), "{text}");
    assert!(text.contains("splits.train") && text.contains("0:50"), "{text}");
}

#[test]
fn v21_av1_fixture_migrates_to_v30_with_every_frame_decoding_and_the_video_stream_copied() {
    let root = fixture("lerobot/v21_g1");
    // meta/ describes 100 episodes, files exist for 1, 2 and 4 only.
    let run = cli(&["validate", s(&root)]);
    assert_ne!(run.status, 0);
    assert!(run.stdout.contains("missing episode file") || run.stdout.contains("missing video file"), "{}", run.stdout);
    let dir = tempfile::tempdir().unwrap();
    let refused = cli(&["convert", s(&root), s(&dir.path().join("refused")), "--to", "lerobot", "--quiet"]);
    assert_ne!(refused.status, 0);
    assert!(
        refused.stderr.contains("episode_000000.parquet") && refused.stderr.contains("episode 0"),
        "{}",
        refused.stderr
    );
    assert!(common::listing(dir.path()).is_empty(), "a failed conversion left {:?}", common::listing(dir.path()));

    let out = dir.path().join("g1_v30");
    cli(&["convert", s(&root), s(&out), "--to", "lerobot", "--skip-corrupt", "--quiet"]).ok();
    let report = check(&out, &["--expect-episodes", "3", "--expect-frames", "1093"]);
    assert_eq!(report["codebase_version"], "v3.0");
    assert_eq!(report["frames_decoded"], 1093);
    cli(&["validate", s(&out)]).ok();

    // Source frame t of episode 1 and output frame t of its new episode 0 decode to the same
    // pixels: the AV1 packets were appended, not re-encoded.
    python_snippet(
        r#"
import sys, av, numpy as np, pyarrow.parquet as pq
src, out = sys.argv[1], sys.argv[2]
def frames(path, times):
    c = av.open(path); got = {}
    for f in c.decode(video=0):
        for t in times:
            if abs(f.time - t) < 1e-4: got[t] = f.to_ndarray(format="rgb24")
    c.close(); return [got[t] for t in times]
a = frames(src + "/videos/chunk-000/observation.images.cam_high/episode_000001.mp4", [0.0, 100/30, 392/30])
m = pq.read_table(out + "/meta/episodes/chunk-000/file-000.parquet").to_pydict()
base = m["videos/observation.images.cam_high/from_timestamp"][0]
b = frames(out + "/videos/observation.images.cam_high/chunk-000/file-000.mp4", [base, base + 100/30, base + 392/30])
assert all(np.array_equal(x, y) for x, y in zip(a, b))
assert m["videos/observation.images.cam_high/from_timestamp"][1] > 13.09
print("ok")
"#,
        &[s(&root), s(&out)],
    )
    .ok();
}

#[test]
fn robomimic_to_lerobot_and_back_keeps_values_and_encodes_video_lerobot_reads() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lr");
    cli(&["convert", s(&testdata("robomimic_small.hdf5")), s(&out), "--to", "lerobot", "--quiet"]).ok();
    let report = check(&out, &["--expect-episodes", "12", "--expect-frames", "557"]);
    assert_eq!(report["frames_decoded"], 557 * 2);
    // The conversion keeps what curation watches: robomimic's end-effector and gripper state
    // (LeRobot's own `observation.state` is absent), and its agentview camera.
    let roles = cli(&["info", s(&out), "--json"]).ok().json()["roles"].clone();
    assert_eq!(roles["state"], serde_json::json!(["observation/robot0_eef_pos"]), "{roles}");
    assert_eq!(roles["gripper"], "observation/robot0_gripper_qpos", "{roles}");
    assert_eq!(roles["camera"], "observation/agentview_image", "{roles}");
    let info: Value = serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    let camera = &info["features"]["observation.images.agentview_image"];
    assert_eq!(camera["dtype"], "video");
    assert_eq!(camera["info"]["video.codec"], "av1");
    assert_eq!(info["features"]["action"]["shape"], serde_json::json!([7]));
    // stats.json holds lerobot's keys, image stats per channel in [0, 1].
    let stats: Value = serde_json::from_str(&std::fs::read_to_string(out.join("meta/stats.json")).unwrap()).unwrap();
    for key in ["min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"] {
        assert!(stats["action"][key].is_array(), "stats.json action lacks {key}");
    }
    let image_mean = &stats["observation.images.agentview_image"]["mean"];
    assert_eq!(image_mean.as_array().unwrap().len(), 3);
    assert!(image_mean[0][0][0].as_f64().unwrap() > 0.0 && image_mean[0][0][0].as_f64().unwrap() < 1.0);

    let back = dir.path().join("back.hdf5");
    cli(&["convert", s(&out), s(&back), "--quiet"]).ok();
    python_snippet(
        r#"
import sys, h5py, numpy as np
a, b = h5py.File(sys.argv[1]), h5py.File(sys.argv[2])
names = sorted(a["data"].keys(), key=lambda n: int(n.split("_")[1]))
for i, name in enumerate(names):
    for key in ("actions", "obs/robot0_eef_pos", "obs/object", "rewards", "dones"):
        x, y = a[f"data/{name}/{key}"][()], b[f"data/demo_{i}/{key}"][()]
        assert x.dtype == y.dtype and np.array_equal(x, y), (name, key)
    x, y = a[f"data/{name}/obs/agentview_image"][()], b[f"data/demo_{i}/obs/agentview_image"][()]
    assert x.shape == y.shape, (x.shape, y.shape)
    err = np.abs(x.astype(int) - y.astype(int)).mean()
    assert err < 12, err  # AV1 at crf 30 is lossy; the frames are the same pictures
print("ok")
"#,
        &[s(&testdata("robomimic_small.hdf5")), s(&back)],
    )
    .ok();

    // Without scores, prune scores the LeRobot dataset first: the progress model on the
    // decoded video, dedup on the raw `action` (LeRobot does not say what its actions mean).
    let pruned = dir.path().join("pruned");
    let summary = cli(&["prune", s(&out), s(&pruned), "--train-steps", "100", "--json"]).ok().json();
    let origin = summary["scores"].as_str().unwrap();
    assert!(
        origin.contains("progress model trained here (100 steps")
            && origin.contains("camera observation/agentview_image"),
        "{origin}"
    );
    assert!(origin.contains("dedup from built-in thumbnails of observation/agentview_image (23 chunks"), "{origin}");
    let kept = summary["transitions_kept"].as_u64().unwrap();
    assert!(kept > 0 && kept < 557, "{summary}");
    let report = check(&pruned, &[]);
    assert_eq!(report["frames"], summary["frames_written"]);
}

#[test]
fn pruning_v30_cuts_inside_episodes_without_touching_a_video_byte() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full");
    cli(&[
        "convert",
        s(&testdata("robomimic_small.hdf5")),
        s(&full),
        "--to",
        "lerobot",
        "--vcodec",
        "libx264",
        "--quiet",
    ])
    .ok();
    let scores = dir.path().join("scores.parquet");
    cut_scores(&full, &scores);
    let pruned = dir.path().join("pruned");
    let mut args = vec!["prune", s(&full), s(&pruned), "--scores", s(&scores)];
    args.extend_from_slice(PRUNE_FLAGS);
    cli(&args).ok();

    assert_eq!(mp4_hashes(&full), mp4_hashes(&pruned), "pruning re-encoded or changed an MP4");
    let report = check(&pruned, &[]);
    // Episodes 0 and 3 lose 8 frames each in the middle and become two episodes each.
    assert_eq!(report["episodes"], 14);
    assert_eq!(report["frames"], 557 - 16);
    cli(&["validate", s(&pruned)]).ok();

    // Provenance and frame-exact video: each output frame shows its source frame.
    python_snippet(
        r#"
import sys, av, numpy as np, pyarrow.parquet as pq
full, pruned = sys.argv[1], sys.argv[2]
m = pq.read_table(pruned + "/meta/episodes/chunk-000/file-000.parquet").to_pydict()
src = pq.read_table(full + "/meta/episodes/chunk-000/file-000.parquet").to_pydict()
assert m["scizor_source_episode"][:3] == ["0", "0", "1"], m["scizor_source_episode"][:3]
n0 = src["length"][0]
assert (m["scizor_source_start"][0], m["scizor_source_end"][0]) == (0, n0 // 3)
assert (m["scizor_source_start"][1], m["scizor_source_end"][1]) == (n0 // 3 + 8, n0)
key = "videos/observation.images.agentview_image/from_timestamp"
assert abs(m[key][1] - (src[key][0] + (n0 // 3 + 8) / 20)) < 1e-9
data = pq.read_table(pruned + "/data/chunk-000/file-000.parquet").to_pydict()
assert "scizor_is_sample" in data
# A cut segment's image stats are its own frames' (all of them: lerobot samples every frame of
# an episode under 100), not the source episode's.
cam = "observation.images.agentview_image"
with av.open(full + "/videos/" + cam + "/chunk-000/file-000.mp4") as c:
    frames = np.stack([f.to_ndarray(format="rgb24") for f in c.decode(video=0)])
start = round(src[key][0] * 20)
# As lerobot 0.6 reduces a uint8 batch: NCHW, promoted to float32, then / 255.
seg = frames[start:start + n0 // 3].transpose(0, 3, 1, 2).astype(np.float32)
assert m["length"][0] == n0 // 3
for stat, fn in (("mean", np.mean), ("std", np.std), ("min", np.min), ("max", np.max)):
    want = fn(seg, axis=(0, 2, 3)) / np.float32(255)
    got = np.array(m[f"stats/{cam}/{stat}"][0], dtype=np.float64).reshape(3)
    # lerobot 0.6 takes std as sqrt(E[x^2] - E[x]^2) of float32 running sums: up to 1% off numpy here.
    assert np.allclose(got, want, atol=1e-6, rtol=2e-2 if stat == "std" else 0), (stat, got, want)
whole = np.array(src[f"stats/{cam}/mean"][0], dtype=np.float64).reshape(3)
assert np.abs(whole - seg.mean(axis=(0, 2, 3)) / 255).max() > 1e-4, "the source episode's stats would pass too"
print("ok")
"#,
        &[s(&full), s(&pruned)],
    )
    .ok();
}

#[test]
fn v21_output_and_its_pruning_pass_the_checks_with_per_episode_videos() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("v21");
    cli(&[
        "convert",
        s(&testdata("robomimic_small.hdf5")),
        s(&full),
        "--to",
        "lerobot",
        "--lerobot-version",
        "v2.1",
        "--vcodec",
        "libx264",
        "--quiet",
    ])
    .ok();
    let report = check(&full, &["--expect-episodes", "12"]);
    assert_eq!(report["codebase_version"], "v2.1");
    assert!(full.join("meta/episodes_stats.jsonl").is_file() && full.join("meta/tasks.jsonl").is_file());

    // v2.1 -> v3.0 migration stream-copies the per-episode files into one.
    let v30 = dir.path().join("v30");
    cli(&["convert", s(&full), s(&v30), "--to", "lerobot", "--quiet"]).ok();
    check(&v30, &["--expect-episodes", "12", "--expect-frames", "557"]);

    // Pruning v2.1: cut segments that start later than frame 0 are re-encoded exactly.
    let scores = dir.path().join("scores.parquet");
    cut_scores(&v30, &scores);
    let pruned = dir.path().join("pruned");
    let mut args =
        vec!["prune", s(&full), s(&pruned), "--scores", s(&scores), "--lerobot-version", "v2.1", "--vcodec", "libx264"];
    args.extend_from_slice(PRUNE_FLAGS);
    cli(&args).ok();
    let report = check(&pruned, &[]);
    assert_eq!(report["codebase_version"], "v2.1");
    assert_eq!(report["episodes"], 14);
    assert_eq!(report["frames"], 557 - 16);
}
