//! validate as a doctor on LeRobot datasets: the real fixtures, and v3.0 / v2.1 datasets with
//! their MP4s converted from the real G1 fixture; each check caught on a copy mutated with
//! pyarrow or by hand, absent on the clean ones, and `--fix` recomputing totals and stats.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use common::{cli, contents, copy_writable, diagnose, fixture, python_snippet, s};
use serde_json::Value;

const CAMERA: &str = "observation.images.cam_high";

/// The G1 fixture's three complete episodes converted to `version`, MP4s passed through.
fn converted(dir: &Path, version: &str) -> PathBuf {
    let out = dir.join(format!("g1_{version}"));
    let input = fixture("lerobot/v21_g1");
    cli(&["convert", s(&input), s(&out), "--skip-corrupt", "--quiet", "--lerobot-version", version]).ok();
    out
}

/// A writable copy of a clean dataset, to mutate.
fn scratch(clean: &Path, dir: &Path, name: &str) -> PathBuf {
    let copy = dir.join(name);
    copy_writable(clean, &copy);
    copy
}

/// Rewrites a Parquet file after `code` edited `cols` (its columns as Python lists); the
/// schema, with lerobot's metadata, is kept.
fn edit_parquet(path: &Path, code: &str) {
    let script = format!(
        "import sys, pyarrow as pa, pyarrow.parquet as pq\nt = pq.read_table(sys.argv[1])\ncols = t.to_pydict()\n{code}\n\
         pq.write_table(pa.Table.from_pydict(cols, schema=t.schema), sys.argv[1])\n"
    );
    python_snippet(&script, &[s(path)]).ok();
}

fn edit_json(path: &Path, edit: impl FnOnce(&mut Value)) {
    let mut value: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    edit(&mut value);
    std::fs::write(path, serde_json::to_vec_pretty(&value).unwrap()).unwrap();
}

fn code_set(codes: Vec<String>) -> BTreeSet<String> {
    codes.into_iter().collect()
}

const DATA: &str = "data/chunk-000/file-000.parquet";
const EPISODES: &str = "meta/episodes/chunk-000/file-000.parquet";

#[test]
fn clean_datasets_have_no_findings_and_the_trimmed_fixtures_only_their_real_ones() {
    let dir = tempfile::tempdir().unwrap();
    for version in ["v3.0", "v2.1"] {
        let d = diagnose(&converted(dir.path(), version), &["--strict"]);
        assert_eq!((d.status, d.codes()), (0, Vec::<String>::new()), "{version}: {:#?}", d.findings());
    }
    // v30_rerun keeps 3 of 50 episodes' rows but the full dataset's info.json, and no MP4.
    let d = diagnose(&fixture("lerobot/v30_rerun"), &[]);
    assert_eq!(d.status, 1);
    assert_eq!(code_set(d.codes()), code_set(vec!["LR011".into(), "LR013".into(), "LR040".into()]));
    // v21_g1 keeps the files of 3 of its 100 episodes.
    let d = diagnose(&fixture("lerobot/v21_g1"), &[]);
    assert_eq!(code_set(d.codes()), code_set(vec!["LR040".into(), "LR050".into()]));
    assert_eq!(d.report["errors"], 2 * 97);
}

#[test]
fn the_trimmed_fixture_gets_its_totals_fixed_into_a_new_folder() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture("lerobot/v30_rerun");
    let before = contents(&input);
    let fixed = dir.path().join("fixed");
    let run = cli(&["validate", s(&input), "--fix", s(&fixed), "--json"]);
    assert_eq!(run.status, 1, "the MP4s are still missing: {}", run.stdout);
    let report = run.json();
    let repaired = common::codes_of(&report["fixed"]["repairs"]);
    assert_eq!(repaired, ["LR011", "LR013"]);
    let after = common::codes_of(&report["fixed"]["findings"]);
    assert_eq!(code_set(after), code_set(vec!["LR040".into()]));
    let info: Value = serde_json::from_slice(&std::fs::read(fixed.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!((info["total_frames"].as_u64(), info["splits"]["train"].as_str()), (Some(899), Some("0:3")));
    assert_eq!(std::fs::read(fixed.join(DATA)).unwrap(), std::fs::read(input.join(DATA)).unwrap());
    assert_eq!(contents(&input), before, "--fix changed its input");
}

#[test]
fn stats_json_against_the_data_is_caught_and_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let clean = converted(dir.path(), "v3.0");
    let stale = scratch(&clean, dir.path(), "stale");
    edit_json(&stale.join("meta/stats.json"), |stats| {
        let mean = stats["action"]["mean"][0].as_f64().unwrap();
        stats["action"]["mean"][0] = (mean + 0.5).into();
        stats["observation.state"]["std"][3] = 0.9.into();
    });
    let d = diagnose(&stale, &[]);
    assert_eq!(d.status, 0, "stale stats are a warning");
    assert_eq!(d.codes(), ["LR023", "LR023"]);
    let f = d.finding("LR023");
    assert_eq!((f["key"].as_str(), f["severity"].as_str()), (Some("action"), Some("warning")));
    assert!(f["message"].as_str().unwrap().starts_with("mean[0] is "), "{f}");
    assert_eq!(diagnose(&stale, &["--strict"]).status, 1);

    let fixed = dir.path().join("fixed");
    let run = cli(&["validate", s(&stale), "--fix", s(&fixed), "--strict"]);
    assert_eq!(run.status, 0, "{}{}", run.stdout, run.stderr);
    assert!(run.stdout.contains("repaired LR023: action: recomputed"), "{}", run.stdout);
    let written: Value = serde_json::from_slice(&std::fs::read(fixed.join("meta/stats.json")).unwrap()).unwrap();
    let original: Value = serde_json::from_slice(&std::fs::read(clean.join("meta/stats.json")).unwrap()).unwrap();
    let (a, b) = (written["action"]["mean"][0].as_f64().unwrap(), original["action"]["mean"][0].as_f64().unwrap());
    assert!((a - b).abs() < 1e-6, "recomputed {a}, written by the conversion {b}");
    assert_eq!(written[CAMERA], original[CAMERA], "camera stats are kept as stored");
    // The repaired copy is a dataset lerobot's layout checker (pyarrow + PyAV) accepts whole.
    let checked = common::interop("check_lerobot.py", &["check", s(&fixed), "--decode-all", "--expect-frames", "1093"]);
    assert_eq!(checked.status, 0, "{}\n{}", checked.stdout, checked.stderr);
}

#[test]
fn per_episode_stats_against_the_data_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let clean = converted(dir.path(), "v2.1");
    let stale = scratch(&clean, dir.path(), "stale");
    let path = stale.join("meta/episodes_stats.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let max = lines[1]["stats"]["action"]["max"][2].as_f64().unwrap();
    lines[1]["stats"]["action"]["max"][2] = (max + 1.0).into();
    let rewritten: Vec<String> = lines.iter().map(|l| serde_json::to_string(l).unwrap()).collect();
    std::fs::write(&path, rewritten.join("\n") + "\n").unwrap();
    let d = diagnose(&stale, &[]);
    assert_eq!(d.codes(), ["LR022"]);
    let f = d.finding("LR022");
    assert_eq!((f["episode"].as_str(), f["key"].as_str()), (Some("1"), Some("action")));
    assert!(f["message"].as_str().unwrap().starts_with("max[2] is "), "{f}");
}

#[test]
fn timestamps_off_the_fps_grid_and_broken_frame_indexes_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let clean = converted(dir.path(), "v3.0");
    let fps = {
        let info: Value = serde_json::from_slice(&std::fs::read(clean.join("meta/info.json")).unwrap()).unwrap();
        info["fps"].as_f64().unwrap()
    };
    let off_grid = scratch(&clean, dir.path(), "off_grid");
    edit_parquet(&off_grid.join(DATA), &format!("cols['timestamp'][400] += {}", 0.5 / fps));
    let d = diagnose(&off_grid, &[]);
    assert_eq!(d.codes(), ["LR055"]);
    let f = d.finding("LR055");
    // Row 400 is frame 7 of episode 1 (episode 0 has 393 rows).
    assert_eq!((f["episode"].as_str(), f["key"].as_str()), (Some("1"), Some("timestamp")));
    assert!(f["message"].as_str().unwrap().starts_with("frame 7:"), "{f}");
    assert!(f["file"].as_str().unwrap().ends_with(DATA), "{f}");

    let frames = scratch(&clean, dir.path(), "frames");
    edit_parquet(&frames.join(DATA), "cols['frame_index'][7] = 100\ncols['index'][500] += 1000");
    let d = diagnose(&frames, &[]);
    assert!(d.has("LR053") && d.has("LR054"), "{:#?}", d.findings());
    assert_eq!(d.finding("LR053")["episode"], "0");
    assert_eq!(d.finding("LR054")["episode"], "1");
}

#[test]
fn episode_numbering_and_index_ranges_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let clean = converted(dir.path(), "v3.0");
    let renumbered = scratch(&clean, dir.path(), "renumbered");
    edit_parquet(&renumbered.join(EPISODES), "cols['episode_index'][2] = 7");
    let d = diagnose(&renumbered, &[]);
    assert_eq!(d.finding("LR030")["episode"], "7");

    let ranges = scratch(&clean, dir.path(), "ranges");
    edit_parquet(&ranges.join(EPISODES), "cols['dataset_from_index'][1] += 5\ncols['dataset_to_index'][1] += 5");
    let d = diagnose(&ranges, &[]);
    let f = d.finding("LR031");
    assert_eq!(f["episode"], "1");
    assert!(f["message"].as_str().unwrap().contains("expected to start at 393"), "{f}");
}

#[test]
fn tasks_are_referenced_both_ways() {
    let dir = tempfile::tempdir().unwrap();
    let clean = converted(dir.path(), "v3.0");
    let unknown = scratch(&clean, dir.path(), "unknown");
    edit_parquet(&unknown.join(DATA), "cols['task_index'][3] = 4");
    edit_parquet(&unknown.join(EPISODES), "cols['tasks'][2] = ['stack the cups']");
    let d = diagnose(&unknown, &[]);
    assert_eq!(d.status, 1);
    assert_eq!(d.finding("LR033")["episode"], "0");
    let f = d.finding("LR032");
    assert_eq!(f["episode"], "2");
    assert!(f["message"].as_str().unwrap().contains("stack the cups"), "{f}");
    // The table's only task is now referenced by episodes 0 and 1 still: no LR034.
    assert!(!d.has("LR034"));

    let unused = scratch(&clean, dir.path(), "unused");
    edit_parquet(
        &unused.join("meta/tasks.parquet"),
        "cols['task_index'].append(1)\ncols['__index_level_0__'].append('wipe the table')",
    );
    let d = diagnose(&unused, &[]);
    assert_eq!(code_set(d.codes()), code_set(vec!["LR012".into(), "LR034".into()]));
    assert!(d.finding("LR034")["message"].as_str().unwrap().contains("wipe the table"));
}

#[test]
fn video_frame_counts_and_spans_against_the_rows_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    // v2.1: one MP4 per episode. Episode 0 has 393 rows, episode 1 has 343.
    let clean = converted(dir.path(), "v2.1");
    let swapped = scratch(&clean, dir.path(), "swapped");
    let video = |e: usize| swapped.join(format!("videos/chunk-000/{CAMERA}/episode_{e:06}.mp4"));
    let (first, second) = (std::fs::read(video(0)).unwrap(), std::fs::read(video(1)).unwrap());
    std::fs::write(video(0), second).unwrap();
    std::fs::write(video(1), first).unwrap();
    let d = diagnose(&swapped, &[]);
    let short = d.finding("LR044");
    assert_eq!((short["episode"].as_str(), short["severity"].as_str()), (Some("0"), Some("error")));
    assert_eq!(short["message"], "343 video frames for 393 rows");
    let long = d.finding("LR045");
    assert_eq!((long["episode"].as_str(), long["severity"].as_str()), (Some("1"), Some("warning")));

    // v3.0: one MP4, each episode a span of it.
    let clean = converted(dir.path(), "v3.0");
    let span = scratch(&clean, dir.path(), "span");
    let column = format!("videos/{CAMERA}/to_timestamp");
    edit_parquet(&span.join(EPISODES), &format!("cols['{column}'][2] += 2.0"));
    let d = diagnose(&span, &[]);
    assert_eq!(code_set(d.codes()), code_set(vec!["LR042".into(), "LR044".into()]));
    assert!(d.finding("LR044")["message"].as_str().unwrap().contains("past the video's end"));
    assert_eq!(d.finding("LR042")["episode"], "2");

    let gone = scratch(&clean, dir.path(), "gone");
    std::fs::remove_file(gone.join(format!("videos/{CAMERA}/chunk-000/file-000.mp4"))).unwrap();
    let d = diagnose(&gone, &[]);
    assert_eq!(d.codes(), ["LR040", "LR040", "LR040"]);
}

#[test]
fn info_totals_are_caught_and_fixed() {
    let dir = tempfile::tempdir().unwrap();
    let clean = converted(dir.path(), "v2.1");
    let wrong = scratch(&clean, dir.path(), "wrong");
    edit_json(&wrong.join("meta/info.json"), |info| {
        info["total_episodes"] = 7.into();
        info["total_frames"] = 12.into();
        info["total_videos"] = 1.into();
    });
    let before = contents(&wrong);
    let d = diagnose(&wrong, &[]);
    assert_eq!(d.codes(), ["LR010", "LR011", "LR014"]);
    let fixed = dir.path().join("fixed");
    cli(&["validate", s(&wrong), "--fix", s(&fixed), "--strict"]).ok();
    assert_eq!(
        std::fs::read(fixed.join("meta/info.json")).unwrap(),
        std::fs::read(clean.join("meta/info.json")).unwrap(),
        "the fix writes back what the conversion wrote"
    );
    assert_eq!(contents(&wrong), before);
}

#[test]
fn missing_stats_and_undeclared_columns_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let clean = converted(dir.path(), "v3.0");
    let no_stats = scratch(&clean, dir.path(), "no_stats");
    std::fs::remove_file(no_stats.join("meta/stats.json")).unwrap();
    assert_eq!(diagnose(&no_stats, &[]).codes(), ["LR020"]);
    let fixed = dir.path().join("fixed");
    let run = cli(&["validate", s(&no_stats), "--fix", s(&fixed), "--json"]);
    let report = run.json();
    let after = common::codes_of(&report["fixed"]["findings"]);
    assert_eq!(after, ["LR021"], "the numeric entries are written, the camera's needs a conversion");
    assert_eq!(report["fixed"]["findings"][0]["key"], CAMERA);

    let entry = scratch(&clean, dir.path(), "entry");
    edit_json(&entry.join("meta/stats.json"), |stats| {
        stats.as_object_mut().unwrap().remove("observation.state");
    });
    assert_eq!(diagnose(&entry, &[]).finding("LR021")["key"], "observation.state");

    let declared = scratch(&clean, dir.path(), "declared");
    edit_json(&declared.join("meta/info.json"), |info| {
        let features = info["features"].as_object_mut().unwrap();
        features
            .insert("observation.effort".into(), serde_json::json!({"dtype": "float32", "shape": [2], "names": null}));
    });
    let d = diagnose(&declared, &[]);
    let f = d.finding("LR051");
    assert_eq!((f["key"].as_str(), f["episode"].as_str()), (Some("observation.effort"), Some("0")));
}
