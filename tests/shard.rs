//! Sharded runs: `--shard K/N` on score, prune and convert, the reduce step of `score`, and
//! `merge`, checked against the single run on every format (docs/scale.md).

mod common;

use std::path::{Path, PathBuf};

use common::{cli, fixture, interop, s, testdata};

const MCAP: &str = "mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap";
/// The rerun recording's battery/pressure topics, cut into three episodes by time.
const MCAP_MAPPING: &str = r#"[episodes]
by = "ranges"
ranges = [[1757502238546000000, 1757502238850000000], [1757502238850000000, 1757502239200000000], [1757502239200000000, 1757502239600000000]]
[time]
reference_topic = "/battery_state"
max_age_ms = 150
[features]
"observation/voltage" = { topic = "/battery_state", field = "voltage" }
"observation/pressure" = { topic = "/fluid_pressure", field = "fluid_pressure" }
"#;

fn sha256(path: &Path) -> String {
    let out = std::process::Command::new("sha256sum").arg(path).output().expect("sha256sum");
    String::from_utf8_lossy(&out.stdout).split_whitespace().next().unwrap_or_default().to_string()
}

/// Every file under `root` with its hash, relative paths sorted.
fn tree_hashes(root: &Path) -> Vec<(String, String)> {
    common::files_under(root).into_iter().map(|(path, relative)| (relative, sha256(&path))).collect()
}

/// A sidecar for `input` with seeded scores for every frame (tests/interop/make_scores.py).
fn seeded_scores(input: &Path, extra: &[&str], out: &Path) {
    let mut args = vec!["info", s(input), "--json"];
    args.extend_from_slice(extra);
    let info = cli(&args).ok();
    let info_path = out.with_extension("info.json");
    std::fs::write(&info_path, info.stdout).unwrap();
    interop("make_scores.py", &[s(&info_path), s(out), "11"]).ok();
}

/// Runs `prune` once and as `shards` shards, merges the shards in order, and returns
/// (single output, merged output).
fn prune_single_and_sharded(dir: &Path, input: &Path, name: &str, shards: usize, extra: &[&str]) -> (PathBuf, PathBuf) {
    prune_single_and_sharded_as(dir, input, name, shards, extra, &[])
}

/// As `prune_single_and_sharded`, with `output` options for the prunes only.
fn prune_single_and_sharded_as(
    dir: &Path,
    input: &Path,
    name: &str,
    shards: usize,
    extra: &[&str],
    output: &[&str],
) -> (PathBuf, PathBuf) {
    let scores = dir.join(format!("{name}.scores.parquet"));
    seeded_scores(input, extra, &scores);
    let single = dir.join(format!("single-{name}"));
    let mut args = vec!["prune", s(input), s(&single), "--scores", s(&scores), "--subop-remove", "0.3", "-q"];
    args.extend_from_slice(extra);
    args.extend_from_slice(output);
    cli(&args).ok();
    let mut parts = Vec::new();
    for k in 0..shards {
        let part = dir.join(format!("part-{k}-{name}"));
        let shard = format!("{k}/{shards}");
        let mut args =
            vec!["prune", s(input), s(&part), "--scores", s(&scores), "--subop-remove", "0.3", "--shard", &shard, "-q"];
        args.extend_from_slice(extra);
        args.extend_from_slice(output);
        cli(&args).ok();
        parts.push(part);
    }
    let merged = dir.join(format!("merged-{name}"));
    let mut args = vec!["merge"];
    args.extend(parts.iter().map(|p| s(p)));
    args.extend(["--out", s(&merged), "-q"]);
    cli(&args).ok();
    (single, merged)
}

#[test]
fn robomimic_shards_pruned_and_merged_equal_one_prune_and_convert_shards_rebuild_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let (single, merged) = prune_single_and_sharded(dir.path(), &input, "demos.hdf5", 4, &[]);
    let same = interop("h5_same.py", &[s(&single), s(&merged)]);
    assert_eq!(same.status, 0, "merged shards differ from one prune: {}{}", same.stdout, same.stderr);
    // The comparison can fail: one shard alone is not the whole.
    let part = dir.path().join("part-0-demos.hdf5");
    assert_eq!(interop("h5_same.py", &[s(&single), s(&part)]).status, 1);

    let halves: Vec<PathBuf> = (0..2).map(|k| dir.path().join(format!("half-{k}.hdf5"))).collect();
    for (k, half) in halves.iter().enumerate() {
        cli(&["convert", s(&input), s(half), "--shard", &format!("{k}/2"), "-q"]).ok();
    }
    let rebuilt = dir.path().join("rebuilt.hdf5");
    let merged = cli(&["merge", s(&halves[0]), s(&halves[1]), "--out", s(&rebuilt), "--json"]).ok().json();
    assert_eq!(merged["keys_kept"], true, "{merged}");
    assert_eq!(merged["episodes_out"], 12);
    let same = interop("h5_same.py", &[s(&input), s(&rebuilt)]);
    assert_eq!(same.status, 0, "convert shards merged differ from the input: {}", same.stdout);
}

#[test]
fn sharded_score_reduced_equals_the_single_score_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let model = dir.path().join("model");
    let trained = cli(&[
        "score",
        s(&input),
        "--train-only",
        "--save-model",
        s(&model),
        "--train-steps",
        "40",
        "--train-episodes",
        "8",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(trained["episodes_trained_on"], 8, "{trained}");
    let scoring = ["--model", s(&model), "--builtin-embeddings", "--score-variant", "oxe-compat"];
    let single = dir.path().join("single.parquet");
    let mut args = vec!["score", s(&input), "--out", s(&single), "-q"];
    args.extend_from_slice(&scoring);
    cli(&args).ok();
    let parts = score_shards(&input, &dir.path().join("parts"), 3, &scoring);
    // A partial result whose dedup is dataset-wide cannot be pruned with directly.
    let early = cli(&["prune", s(&input), s(&dir.path().join("x.hdf5")), "--scores", s(&parts)]);
    assert_eq!(early.status, 1);
    assert!(early.stderr.contains("--reduce"), "{}", early.stderr);

    let reduced = dir.path().join("reduced.parquet");
    let mut args = vec!["score", s(&input), "--reduce", s(&parts), "--out", s(&reduced), "-q"];
    args.extend_from_slice(&scoring);
    cli(&args).ok();
    assert_same_sidecar(&single, &reduced);
    // k-means on a seeded sample (2 chunks per centroid), then every chunk assigned and the
    // clusters compared in groups within 1 MB: the reduce reads the shards' features in passes.
    let sampled: Vec<&str> =
        scoring.iter().copied().chain(["--kmeans-points-per-centroid", "2", "--dedup-memory-mb", "1"]).collect();
    let single_sampled = dir.path().join("single-sampled.parquet");
    let mut args = vec!["score", s(&input), "--out", s(&single_sampled), "-q"];
    args.extend_from_slice(&sampled);
    cli(&args).ok();
    let parts_sampled = score_shards(&input, &dir.path().join("parts-sampled"), 3, &sampled);
    let reduced_sampled = dir.path().join("reduced-sampled.parquet");
    let mut args = vec!["score", s(&input), "--reduce", s(&parts_sampled), "--out", s(&reduced_sampled), "--json"];
    args.extend_from_slice(&sampled);
    let run = cli(&args).ok().json();
    assert!(run["settings"]["scores"].as_str().unwrap().contains("k-means trained on 10"), "{run}");
    assert_same_sidecar(&single_sampled, &reduced_sampled);

    // Reduce with other settings than the shards': refused, naming the setting.
    let other = cli(&[
        "score",
        s(&input),
        "--reduce",
        s(&parts),
        "--out",
        s(&dir.path().join("other.parquet")),
        "--model",
        s(&model),
        "--builtin-embeddings",
    ]);
    assert_eq!(other.status, 1);
    assert!(other.stderr.contains("variant"), "{}", other.stderr);
    // A missing shard is named.
    std::fs::remove_file(parts.join("part-1.parquet")).unwrap();
    let (m_out, o_out) = (dir.path().join("m.parquet"), dir.path().join("o.parquet"));
    let mut args = vec!["score", s(&input), "--reduce", s(&parts), "--out", s(&m_out)];
    args.extend_from_slice(&scoring);
    let missing = cli(&args);
    assert_eq!(missing.status, 1);
    assert!(missing.stderr.contains("shard 1/3 is missing"), "{}", missing.stderr);
    // Overlapping partial results are refused, naming both.
    std::fs::copy(parts.join("part-0.parquet"), parts.join("part-0-again.parquet")).unwrap();
    let mut args = vec!["score", s(&input), "--reduce", s(&parts), "--out", s(&o_out)];
    args.extend_from_slice(&scoring);
    let overlap = cli(&args);
    assert_eq!(overlap.status, 1);
    assert!(overlap.stderr.contains("part-0-again.parquet") && overlap.stderr.contains("part-0.parquet"));
    assert!(!o_out.exists() && !m_out.exists());
}

/// `score --shard K/N` for every K into `folder`, each a partial result that needs the reduce.
fn score_shards(input: &Path, folder: &Path, shards: usize, scoring: &[&str]) -> PathBuf {
    std::fs::create_dir(folder).unwrap();
    for k in 0..shards {
        let part = folder.join(format!("part-{k}.parquet"));
        let shard = format!("{k}/{shards}");
        let mut args = vec!["score", s(input), "--out", s(&part), "--shard", &shard, "--json"];
        args.extend_from_slice(scoring);
        let run = cli(&args).ok().json();
        assert_eq!(run["needs_reduce"], true, "{run}");
    }
    folder.to_path_buf()
}

/// Two sidecars with the same schema, metadata and values in every column.
fn assert_same_sidecar(a: &Path, b: &Path) {
    let same = common::python_snippet(
        "import sys, numpy as np, pyarrow as pa, pyarrow.parquet as pq\n\
         a, b = pq.read_table(sys.argv[1]), pq.read_table(sys.argv[2])\n\
         assert a.schema == b.schema, (a.schema, b.schema)\n\
         assert a.schema.metadata == b.schema.metadata\n\
         for c in a.schema.names:\n\
         \x20   x, y = a.column(c), b.column(c)\n\
         \x20   if pa.types.is_floating(x.type):\n\
         \x20       # NaN (a singleton cluster's similarity) equals NaN here.\n\
         \x20       x, y = (np.array(v.to_pylist(), dtype=float) for v in (x, y))\n\
         \x20       assert np.array_equal(x, y, equal_nan=True), c\n\
         \x20   else:\n\
         \x20       assert x.equals(y), c\n\
         assert a.column('dedup_max_sim').null_count < a.num_rows\n\
         print(a.num_rows)\n",
        &[s(a), s(b)],
    );
    assert_eq!(same.status, 0, "{}", same.stderr);
    assert_eq!(same.stdout.trim(), "557");
}

#[test]
fn shard_sidecars_thresholded_together_prune_like_the_whole_sidecar() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    let whole = dir.path().join("whole.parquet");
    seeded_scores(&input, &[], &whole);
    // The whole sidecar cut into per-shard sidecars (as `score --shard` without dataset-wide
    // dedup writes them).
    let split = common::python_snippet(
        "import sys, pyarrow.parquet as pq, pyarrow.compute as pc\n\
         t = pq.read_table(sys.argv[1]); keys = sorted(set(t.column('episode').to_pylist()), key=lambda k: int(k.split('_')[1]))\n\
         for i, part in enumerate([keys[:5], keys[5:9], keys[9:]]):\n\
         \x20   pq.write_table(t.filter(pc.is_in(t.column('episode'), value_set=__import__('pyarrow').array(part))), sys.argv[2] + f'/s{i}.parquet')\n",
        &[s(&whole), s(dir.path())],
    );
    assert_eq!(split.status, 0, "{}", split.stderr);
    let sides: Vec<PathBuf> = (0..3).map(|i| dir.path().join(format!("s{i}.parquet"))).collect();
    let one = cli(&["prune", s(&input), s(&dir.path().join("one.hdf5")), "--scores", s(&whole), "--json"]).ok().json();
    let together = cli(&[
        "prune",
        s(&input),
        s(&dir.path().join("together.hdf5")),
        "--scores",
        s(&sides[0]),
        "--scores",
        s(&sides[1]),
        "--scores",
        s(&sides[2]),
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(one["subop_threshold"], together["subop_threshold"]);
    // A shard's report: its own episodes, at the whole dataset's thresholds.
    let html = dir.path().join("shard.html");
    let report =
        cli(&["report", s(&input), "--scores", s(&whole), "--shard", "1/2", "--out", s(&html), "--json"]).ok().json();
    assert_eq!(report["episodes_in"], 6, "{report}");
    assert_eq!(report["subop_threshold"], one["subop_threshold"]);
    assert!(report["transitions_in"].as_u64().unwrap() < one["transitions_in"].as_u64().unwrap());
    assert_eq!(one["transitions_kept"], together["transitions_kept"]);
    // The settings attribute names where the scores came from; everything else is equal.
    let (one, together) = (dir.path().join("one.hdf5"), dir.path().join("together.hdf5"));
    let same = interop("h5_same.py", &[s(&one), s(&together), "--ignore-attribute", "scizor_settings"]);
    assert_eq!(same.status, 0, "{}", same.stdout);
    // One shard's sidecar alone would threshold over its own episodes: a different cut.
    let missing =
        cli(&["prune", s(&input), s(&dir.path().join("two.hdf5")), "--scores", s(&sides[0]), "--scores", s(&sides[2])]);
    assert_eq!(missing.status, 1);
    assert!(missing.stderr.contains("in none of these 2 score tables"), "{}", missing.stderr);
    let overlap =
        cli(&["prune", s(&input), s(&dir.path().join("three.hdf5")), "--scores", s(&whole), "--scores", s(&sides[1])]);
    assert_eq!(overlap.status, 1);
    assert!(overlap.stderr.contains("also scored in"), "{}", overlap.stderr);
}

#[test]
fn lerobot_v30_shards_pruned_and_merged_equal_one_prune_and_leave_the_input_intact() {
    let dir = tempfile::tempdir().unwrap();
    // A real LeRobot v3.0 dataset: the v2.1 fixture's episodes migrated, MP4s stream-copied.
    let v3 = dir.path().join("v3");
    cli(&["convert", s(&fixture("lerobot/v21_g1")), s(&v3), "--skip-corrupt", "-q"]).ok();
    let before = tree_hashes(&v3);
    let (single, merged) = prune_single_and_sharded(dir.path(), &v3, "lerobot", 4, &[]);
    let same = interop("lerobot_same.py", &[s(&single), s(&merged)]);
    assert_eq!(same.status, 0, "{}{}", same.stdout, same.stderr);
    // Four shards of three episodes: one is empty. Shard outputs link the one source MP4;
    // merging them placed it once and wrote nothing
    // onto it (a copy onto a hard link of itself used to truncate the input's video).
    assert_eq!(tree_hashes(&v3), before);
    let single_mp4s = tree_hashes(&single).into_iter().filter(|(p, _)| p.ends_with(".mp4")).count();
    let merged_mp4s = tree_hashes(&merged).into_iter().filter(|(p, _)| p.ends_with(".mp4")).count();
    assert_eq!((single_mp4s, merged_mp4s), (1, 1));
}

#[test]
fn lerobot_v21_shards_pruned_and_merged_are_byte_identical_to_one_prune() {
    let dir = tempfile::tempdir().unwrap();
    let v21 = dir.path().join("v21");
    cli(&[
        "convert",
        s(&testdata("robomimic_small.hdf5")),
        s(&v21),
        "--to",
        "lerobot",
        "--lerobot-version",
        "v2.1",
        "-q",
    ])
    .ok();
    let (single, merged) = prune_single_and_sharded_as(dir.path(), &v21, "v21", 4, &[], &["--lerobot-version", "v2.1"]);
    let files = tree_hashes(&single);
    assert!(files.iter().any(|(p, _)| p.ends_with("episodes.jsonl")), "{files:?}");
    // merge keeps the inputs' version (v2.1), per-episode MP4s linked, metadata rewritten.
    assert_eq!(files, tree_hashes(&merged));
}

#[test]
fn rlds_shards_pruned_and_merged_are_byte_identical_to_one_prune() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0");
    let (single, merged) = prune_single_and_sharded(dir.path(), &input, "rlds", 4, &[]);
    // The shards are output roots (OUT/<name>/<version>), read as they are.
    let a = tree_hashes(&single);
    assert!(a.len() >= 4, "{a:?}");
    assert_eq!(a, tree_hashes(&merged));
}

#[test]
fn mcap_shards_pruned_and_merged_hold_the_messages_of_one_prune_once() {
    let dir = tempfile::tempdir().unwrap();
    let mapping = dir.path().join("sensors.toml");
    std::fs::write(&mapping, MCAP_MAPPING).unwrap();
    let input = fixture(MCAP);
    let (single, merged) = prune_single_and_sharded(dir.path(), &input, "rec.mcap", 4, &["--mapping", s(&mapping)]);
    let same = interop("mcap_same.py", &[s(&single), s(&merged)]);
    assert_eq!(same.status, 0, "{}{}", same.stdout, same.stderr);
    let part = dir.path().join("part-1-rec.mcap");
    assert_eq!(interop("mcap_same.py", &[s(&single), s(&part)]).status, 1);
}

#[test]
fn bad_shards_and_bad_merges_are_refused_with_nothing_written() {
    let dir = tempfile::tempdir().unwrap();
    let input = testdata("robomimic_small.hdf5");
    for bad in ["4/4", "1", "a/b", "0/0"] {
        let run = cli(&["convert", s(&input), s(&dir.path().join("x.hdf5")), "--shard", bad]);
        assert_eq!(run.status, 2, "--shard {bad}: {}", run.stderr);
    }
    // A shard cannot compute dataset-wide scores itself.
    let lerobot = dir.path().join("lr");
    cli(&["convert", s(&input), s(&lerobot), "--to", "lerobot", "-q"]).ok();
    let run = cli(&["prune", s(&lerobot), s(&dir.path().join("p")), "--shard", "0/2"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
    assert!(run.stderr.contains("--scores"), "{}", run.stderr);
    let run = cli(&["score", s(&input), "--out", s(&dir.path().join("s.parquet")), "--shard", "0/2", "--train"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
    // Features that differ: the first difference is named.
    let other = testdata("robomimic_libero_small.hdf5");
    let run = cli(&["merge", s(&input), s(&other), "--out", s(&dir.path().join("m.hdf5"))]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("features differ") && run.stderr.contains("feature "), "{}", run.stderr);
    // A missing or failed shard is named; another format is refused.
    let run = cli(&["merge", s(&input), s(&dir.path().join("part-9.hdf5")), "--out", s(&dir.path().join("m.hdf5"))]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("part-9.hdf5"), "{}", run.stderr);
    let run = cli(&["merge", s(&input), s(&lerobot), "--out", s(&dir.path().join("m.hdf5"))]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("one format"), "{}", run.stderr);
    // Never onto an input.
    let run = cli(&["merge", s(&input), s(&input), "--out", s(&input), "--force"]);
    assert_eq!(run.status, 1);
    assert!(!dir.path().join("m.hdf5").exists());
    assert_eq!(common::listing(dir.path()), vec!["lr".to_string()]);
}
