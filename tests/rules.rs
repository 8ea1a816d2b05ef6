//! Rule-based removal on prune (`--trim-idle`, `--drop-static`, `--remove-frames`), end to end
//! on the real binary: planted still stretches of known positions in a generated robomimic file
//! and in copies of the LeRobot and RLDS fixtures, chunking before removal with a history and a
//! horizon above 1, the reasons in the plan, the JSON and mask mode, and the bad input.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use common::{cli, fixture, interop, python, python_snippet, s, testdata};
use serde_json::Value;

/// Per episode key: the planted still frames.
type Planted = BTreeMap<String, BTreeSet<usize>>;

/// A generated robomimic file whose demos start and end with 0.75-2 s of stillness, and the
/// planted frames from the generator's labels.
fn robomimic_with_idle(dir: &Path) -> (std::path::PathBuf, Planted, BTreeMap<String, (usize, usize, usize)>) {
    let (file, labels) = (dir.join("idle.hdf5"), dir.join("idle.json"));
    let run = std::process::Command::new(python())
        .arg(common::root().join("testdata/generate_robomimic.py"))
        .args(["--out", s(&file), "--demos", "12", "--min-len", "60", "--max-len", "140", "--seed", "5"])
        .args(["--image-size", "32", "--cameras", "agentview", "--compress", "gzip", "--image-noise", "0"])
        .args(["--idle-ends", "0.75:2", "--idle-labels", s(&labels)])
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let labels: Value = serde_json::from_slice(&std::fs::read(&labels).unwrap()).unwrap();
    let mut planted = Planted::new();
    let mut shape = BTreeMap::new();
    for (key, demo) in labels["demos"].as_object().unwrap() {
        let (len, head, tail) = (
            demo["length"].as_u64().unwrap() as usize,
            demo["idle_start"].as_u64().unwrap() as usize,
            demo["idle_end"].as_u64().unwrap() as usize,
        );
        assert!((15..=40).contains(&head) && (15..=40).contains(&tail), "0.75-2 s at 20 Hz: {head} {tail}");
        planted.insert(key.clone(), (0..head).chain(len - tail..len).collect());
        shape.insert(key.clone(), (len, head, tail));
    }
    (file, planted, shape)
}

/// Per episode key: the frames a plan says were removed for `reason`, and every removed frame.
fn removed_by(plan: &Value, reason: &str) -> (Planted, Planted) {
    let (mut by_reason, mut all) = (Planted::new(), Planted::new());
    for run in plan["removed"].as_array().unwrap() {
        let key = run["source"].as_str().unwrap().to_string();
        let frames = run["start"].as_u64().unwrap() as usize..run["end"].as_u64().unwrap() as usize;
        all.entry(key.clone()).or_default().extend(frames.clone());
        if run["reasons"].as_array().unwrap().iter().any(|r| r == reason) {
            by_reason.entry(key).or_default().extend(frames);
        }
    }
    (by_reason, all)
}

/// Every planted frame is removed for `reason`, and at most 5% of the other frames are removed.
fn assert_planted_removed(plan: &Value, planted: &Planted, total_frames: usize, reason: &str) {
    let (by_reason, all) = removed_by(plan, reason);
    for (key, frames) in planted {
        let got = by_reason.get(key).cloned().unwrap_or_default();
        let missed: Vec<_> = frames.difference(&got).collect();
        assert!(missed.is_empty(), "{key}: planted still frames not removed: {missed:?}");
    }
    let planted_count: usize = planted.values().map(BTreeSet::len).sum();
    let others_removed: usize =
        all.iter().map(|(key, frames)| frames.difference(&planted.get(key).cloned().unwrap_or_default()).count()).sum();
    let others = total_frames - planted_count;
    assert!(others_removed * 20 <= others, "{others_removed} of {others} unplanted frames removed (more than 5%)");
}

/// The first `head` and last `tail` frames of every episode of a dataset (as `info` lists
/// them), and its frame count.
fn planted_ends(dataset: &Path, flags: &[&str], head: usize, tail: usize) -> (Planted, usize) {
    let info = cli(&[&["info", s(dataset), "--json"][..], flags].concat()).ok().json();
    let mut planted = Planted::new();
    let mut total = 0;
    for (key, len) in info["episode_keys"].as_array().unwrap().iter().zip(info["episode_lengths"].as_array().unwrap()) {
        let len = len.as_u64().unwrap() as usize;
        total += len;
        planted.insert(key.as_str().unwrap().to_string(), (0..head).chain(len - tail..len).collect());
    }
    (planted, total)
}

fn read_plan(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn trim_idle_removes_every_planted_still_frame_of_a_robomimic_file_and_keeps_the_motion() {
    let dir = tempfile::tempdir().unwrap();
    let (input, planted, shape) = robomimic_with_idle(dir.path());
    let total: usize = shape.values().map(|(len, _, _)| len).sum();
    let (out, plan) = (dir.path().join("trimmed.hdf5"), dir.path().join("plan.json"));
    let summary =
        cli(&["prune", s(&input), s(&out), "--trim-idle", "0.5", "--no-scores", "--plan-out", s(&plan), "--json"])
            .ok()
            .json();
    let plan = read_plan(&plan);
    assert_planted_removed(&plan, &planted, total, "trim_idle");
    let planted_count: usize = planted.values().map(BTreeSet::len).sum();
    assert_eq!(summary["scores"], "none (rules only)");
    assert_eq!(summary["removed_suboptimal"], 0);
    assert_eq!(
        summary["rules"]["trim_idle"].as_u64().unwrap() as usize,
        summary["removed_by_rule"].as_u64().unwrap() as usize
    );
    assert!(summary["removed_by_rule"].as_u64().unwrap() as usize >= planted_count);
    assert_eq!(
        summary["transitions_kept"].as_u64().unwrap() as usize + summary["removed_by_rule"].as_u64().unwrap() as usize,
        total
    );

    // The output's demos are the moving parts, value for value (h5py).
    let expect: Vec<String> = shape.iter().map(|(k, (len, head, tail))| format!("{k}:{head}:{}", len - tail)).collect();
    python_snippet(
        r#"
import sys, h5py, numpy as np
src, out = h5py.File(sys.argv[1]), h5py.File(sys.argv[2])
for item in sys.argv[3:]:
    key, start, end = item.split(":"); start, end = int(start), int(end)
    got, want = out[f"data/{key}/actions"][()], src[f"data/{key}/actions"][start:end]
    assert np.array_equal(got, want), key
    assert np.array_equal(out[f"data/{key}/obs/agentview_image"][()], src[f"data/{key}/obs/agentview_image"][start:end]), key
    assert out[f"data/{key}"].attrs["num_samples"] == end - start, key
print("ok")
"#,
        &[&[s(&input), s(&out)][..], &expect.iter().map(String::as_str).collect::<Vec<_>>()].concat(),
    )
    .ok();
}

#[test]
fn chunking_before_removal_keeps_each_kept_sample_its_history_and_chunk_across_trimmed_ends() {
    let dir = tempfile::tempdir().unwrap();
    let (input, _, shape) = robomimic_with_idle(dir.path());
    let (out, plan) = (dir.path().join("chunked.hdf5"), dir.path().join("plan.json"));
    let (history, horizon) = (4usize, 3usize);
    let summary = cli(&[
        "prune",
        s(&input),
        s(&out),
        "--trim-idle",
        "--no-scores",
        "--history",
        &history.to_string(),
        "--horizon",
        &horizon.to_string(),
        "--plan-out",
        s(&plan),
        "--json",
    ])
    .ok()
    .json();
    let plan = read_plan(&plan);
    let segments = plan["segments"].as_array().unwrap();
    assert_eq!(segments.len(), shape.len(), "one segment a demo: only the ends are removed");
    let mut context = 0;
    for seg in segments {
        let key = seg["source"].as_str().unwrap();
        let (len, head, tail) = shape[key];
        // The first kept sample (frame `head`) brings H-1 idle frames of history, the last
        // (len-tail-1) K-1 idle frames of its action chunk.
        assert_eq!(seg["start"].as_u64().unwrap() as usize, head - (history - 1), "{key}");
        assert_eq!(seg["end"].as_u64().unwrap() as usize, len - tail + horizon - 1, "{key}");
        let mask: Vec<u64> = seg["sample_mask"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
        assert_eq!(mask[..history - 1], vec![0; history - 1][..], "{key}: history frames are context");
        assert_eq!(mask[mask.len() - (horizon - 1)..], vec![0; horizon - 1][..], "{key}: chunk frames are context");
        assert!(mask[history - 1..mask.len() - (horizon - 1)].iter().all(|m| *m == 1), "{key}");
        context += history - 1 + horizon - 1;
    }
    assert_eq!(summary["context_frames"].as_u64().unwrap() as usize, context);
}

#[test]
fn drop_static_removes_long_interior_still_stretches_only() {
    let dir = tempfile::tempdir().unwrap();
    let (input, planted, _) = robomimic_with_idle(dir.path());
    let (out, plan) = (dir.path().join("static.hdf5"), dir.path().join("plan.json"));
    // The generator's operator hesitations (6-20 steps of near-zero motion) lie inside demos.
    let summary =
        cli(&["prune", s(&input), s(&out), "--drop-static", "0.25", "--no-scores", "--plan-out", s(&plan), "--json"])
            .ok()
            .json();
    let plan = read_plan(&plan);
    assert_eq!(summary["rules"]["trim_idle"], 0, "without --trim-idle the ends stay");
    assert!(summary["rules"]["drop_static"].as_u64().unwrap() > 0, "{summary}");
    for run in plan["removed"].as_array().unwrap() {
        assert_eq!(run["reasons"], serde_json::json!(["drop_static"]));
        let key = run["source"].as_str().unwrap();
        let (start, end) = (run["start"].as_u64().unwrap() as usize, run["end"].as_u64().unwrap() as usize);
        assert!(end - start > 5, "longer than 0.25 s at 20 Hz: {run}");
        let ends = &planted[key];
        assert!(!(start..end).any(|f| ends.contains(&f)), "{key}: a static run touches the planted ends: {run}");
    }
}

#[test]
fn chosen_ranges_combine_with_stored_scores_and_are_named_in_mask_mode() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let ranges = dir.path().join("bad.csv");
    std::fs::write(&ranges, "episode,start,end\ndemo_1,0,5\ndemo_3,10,12\n").unwrap();
    let out = dir.path().join("mask.hdf5");
    let summary =
        cli(&["prune", s(&input), s(&out), "--remove-frames", s(&ranges), "--mode", "mask", "--json"]).ok().json();
    assert!(summary["scores"].as_str().unwrap().contains("in-file SCIZOR scores"), "{summary}");
    assert!(summary["removed_suboptimal"].as_u64().unwrap() > 0, "the stored scores still decide: {summary}");
    assert_eq!(summary["rules"]["remove_frames"], 7);
    // Bit 32 is the chosen range, beside the scores' bits 1 and 2.
    python_snippet(
        r#"
import sys, h5py, numpy as np
with h5py.File(sys.argv[1]) as f:
    r1, r3 = f["data/demo_1/scizor_removal_reason"][()], f["data/demo_3/scizor_removal_reason"][()]
    assert r1.dtype == np.uint8
    assert all(v & 32 for v in r1[:5]) and not any(v & 32 for v in r1[5:]), r1
    assert all(v & 32 for v in r3[10:12]) and not any(v & 32 for v in r3[:10]), r3
    assert any(v & 1 for d in f["data"].values() for v in d["scizor_removal_reason"][()])
print("ok")
"#,
        &[s(&out)],
    )
    .ok();

    // --no-scores: the ranges alone, from a Parquet table with positions instead of keys.
    let parquet = dir.path().join("bad.parquet");
    python_snippet(
        "import sys, pyarrow as pa, pyarrow.parquet as pq\n\
         pq.write_table(pa.table({'episode': [1], 'start': [0], 'end': [5]}), sys.argv[1])\nprint('ok')",
        &[s(&parquet)],
    )
    .ok();
    let alone = dir.path().join("alone.hdf5");
    let summary =
        cli(&["prune", s(&input), s(&alone), "--remove-frames", s(&parquet), "--no-scores", "--json"]).ok().json();
    assert_eq!(summary["removed_by_rule"], 5);
    assert_eq!(summary["removed_suboptimal"], 0);
    assert_eq!(summary["removed_duplicate"], 0);
}

#[test]
fn bad_rules_are_errors_naming_the_table_and_row_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let out = dir.path().join("out.hdf5");
    let ranges = dir.path().join("ranges.csv");
    std::fs::write(&ranges, "episode,start,end\ndemo_1,0,5\ndemo_2,0,100000\n").unwrap();
    let run = cli(&["prune", s(&input), s(&out), "--remove-frames", s(&ranges), "--no-scores"]);
    assert_eq!(run.status, 1);
    assert!(
        run.stderr.contains("ranges.csv") && run.stderr.contains("row 2") && run.stderr.contains("demo_2"),
        "{}",
        run.stderr
    );
    assert!(!out.exists());

    // A rule that removes everything stops, as thresholds that do.
    let info = cli(&["info", s(&input), "--json"]).ok().json();
    let mut all = String::from("episode,start,end\n");
    for (key, len) in info["episode_keys"].as_array().unwrap().iter().zip(info["episode_lengths"].as_array().unwrap()) {
        all.push_str(&format!("{},0,{len}\n", key.as_str().unwrap()));
    }
    std::fs::write(&ranges, all).unwrap();
    let run = cli(&["prune", s(&input), s(&out), "--remove-frames", s(&ranges), "--no-scores"]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("remove every transition"), "{}", run.stderr);
    assert!(common::listing(dir.path()) == vec!["ranges.csv".to_string()], "{:?}", common::listing(dir.path()));

    // --no-scores without a rule is a usage error.
    let run = cli(&["prune", s(&input), s(&out), "--no-scores"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
    assert!(run.stderr.contains("--no-scores needs a rule"), "{}", run.stderr);
}

/// Freezes the first `head` and last `tail` frames of every episode of a LeRobot v2.1 copy:
/// action and state hold the values of the first (last) moving frame.
const PLANT_LEROBOT: &str = r#"
import sys, glob, json, numpy as np, pyarrow as pa, pyarrow.parquet as pq
root, head, tail = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
for path in sorted(glob.glob(root + "/data/chunk-000/*.parquet")):
    t = pq.read_table(path)
    for col in ("action", "observation.state"):
        i = t.schema.get_field_index(col)
        v = np.array(t[col].to_pylist(), dtype=np.float32)
        n = len(v)
        v[:head] = v[head]
        # The end: the action holds the last moving command, the state the place it reached.
        v[n - tail:] = v[n - tail - 1] if col == "action" else v[n - tail]
        t = t.set_column(i, t.schema.field(i), pa.array(v.tolist(), type=t.schema.field(i).type))
    pq.write_table(t, path)
print("ok")
"#;

#[test]
fn trim_idle_removes_planted_still_frames_of_the_lerobot_fixture_and_lerobot_readers_read_the_result() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("g1");
    common::copy_writable(&fixture("lerobot/v21_g1"), &root);
    let (head, tail) = (30, 45); // 1 s and 1.5 s at 30 fps
    python_snippet(PLANT_LEROBOT, &[s(&root), &head.to_string(), &tail.to_string()]).ok();
    let (planted, total) = planted_ends(&root, &["--skip-corrupt"], head, tail);
    let (out, plan) = (dir.path().join("trimmed"), dir.path().join("plan.json"));
    cli(&[
        "prune",
        s(&root),
        s(&out),
        "--skip-corrupt",
        "--trim-idle",
        "0.5",
        "--no-scores",
        "--plan-out",
        s(&plan),
        "--quiet",
    ])
    .ok();
    assert_planted_removed(&read_plan(&plan), &planted, total, "trim_idle");
    let (_, all) = removed_by(&read_plan(&plan), "trim_idle");
    let removed: usize = all.values().map(BTreeSet::len).sum();
    let run = interop(
        "check_lerobot.py",
        &[
            "check",
            s(&out),
            "--decode-all",
            "--expect-episodes",
            "3",
            "--expect-frames",
            &(total - removed).to_string(),
        ],
    );
    assert_eq!(run.status, 0, "check_lerobot.py:\n{}\n{}", run.stdout, run.stderr);
}

/// Freezes the first `head` and last `tail` steps of every episode of an RLDS copy, with
/// TensorFlow's own Example parser and TFRecord writer: the arm's delta action is zero and the
/// gripper command holds, the state repeats.
const PLANT_RLDS: &str = r#"
import sys, glob, numpy as np, tensorflow as tf
version_dir, head, tail = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
for path in sorted(glob.glob(version_dir + "/*.tfrecord-*")):
    records = [bytes(r.numpy()) for r in tf.data.TFRecordDataset(path)]
    with tf.io.TFRecordWriter(path) as w:
        for raw in records:
            ex = tf.train.Example.FromString(raw)
            f = ex.features.feature
            a = np.array(f["steps/action"].float_list.value, dtype=np.float32).reshape(-1, 7)
            st = np.array(f["steps/observation/state"].float_list.value, dtype=np.float32).reshape(len(a), -1)
            n = len(a)
            a[:head, :6] = 0; a[:head, 6] = a[head, 6]
            a[n - tail:, :6] = 0; a[n - tail:, 6] = a[n - tail - 1, 6]
            st[:head] = st[head]; st[n - tail:] = st[n - tail]
            del f["steps/action"].float_list.value[:]; f["steps/action"].float_list.value.extend(a.ravel().tolist())
            del f["steps/observation/state"].float_list.value[:]
            f["steps/observation/state"].float_list.value.extend(st.ravel().tolist())
            w.write(ex.SerializeToString())
print("ok")
"#;

#[test]
fn trim_idle_removes_planted_still_frames_of_the_rlds_fixture_and_tfds_reads_the_result() {
    let dir = tempfile::tempdir().unwrap();
    let version = dir.path().join("bridge_dataset/1.0.0");
    common::copy_writable(&fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0"), &version);
    // 10-step episodes at 5 Hz: 0.6 s still at each end, 0.8 s of motion between.
    let (head, tail) = (3, 3);
    python_snippet(PLANT_RLDS, &[s(&version), &head.to_string(), &tail.to_string()]).ok();
    let (planted, total) = planted_ends(&version, &[], head, tail);
    let (out, plan) = (dir.path().join("trimmed"), dir.path().join("plan.json"));
    cli(&["prune", s(&version), s(&out), "--trim-idle", "0.5", "--no-scores", "--plan-out", s(&plan), "--quiet"]).ok();
    assert_planted_removed(&read_plan(&plan), &planted, total, "trim_idle");
    let steps = total - planted.values().map(BTreeSet::len).sum::<usize>();
    let out_version = out.join("bridge_dataset/1.0.0");
    let out_version = if out_version.exists() { out_version } else { out.clone() };
    let run = interop(
        "check_rlds.py",
        &[
            "loads",
            s(&out_version),
            "--expect-split",
            "train=25",
            "--expect-split",
            "val=25",
            "--expect-steps",
            &format!("train={}", steps / 2),
            "--expect-steps",
            &format!("val={}", steps / 2),
        ],
    );
    assert_eq!(run.status, 0, "tfds:\n{}\n{}", run.stdout, run.stderr);
    let run = interop("check_rlds.py", &["check-prune", s(&out_version), "--source", s(&version)]);
    assert_eq!(run.status, 0, "check-prune:\n{}\n{}", run.stdout, run.stderr);
}

#[test]
fn report_shows_the_rules_decision_as_prune_makes_it() {
    let dir = tempfile::tempdir().unwrap();
    let (input, planted, _) = robomimic_with_idle(dir.path());
    let html = dir.path().join("idle.html");
    let flags = ["--trim-idle", "--no-scores", "--json"];
    let report = cli(&[&["report", s(&input), "--out", s(&html)][..], &flags[..]].concat()).ok().json();
    let pruned = cli(&[&["prune", s(&input), s(&dir.path().join("out.hdf5"))][..], &flags[..]].concat()).ok().json();
    let planted_count: usize = planted.values().map(BTreeSet::len).sum();
    assert_eq!(report["removed_by_rule"], pruned["removed_by_rule"]);
    assert_eq!(report["rules"], pruned["rules"]);
    assert!(report["removed_by_rule"].as_u64().unwrap() as usize >= planted_count);
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(page.contains("removed: rule") && page.contains("Removed: rules only"), "the page names the rule");
    assert!(page.contains(" idle)") || page.contains(" idle,"), "timelines name the reason");
}
