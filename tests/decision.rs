//! One decision: `prune` and `report` make the same one from the same scores and settings, on
//! every format (both call `curation::decision::decide`; this proves it from the outside, on
//! the real files). And `report` shows thumbnails of a camera that is stored as video.

mod common;

use std::path::{Path, PathBuf};

use common::{cli, fixture, s, testdata};

/// A sidecar score table for `input` (seeded random scores on every frame and 8-frame chunk).
fn scores_for(input: &Path, extra: &[&str], dir: &Path, seed: u32) -> PathBuf {
    let mut args = vec!["info", s(input), "--json"];
    args.extend_from_slice(extra);
    let info = cli(&args).ok();
    let info_path = dir.join("info.json");
    std::fs::write(&info_path, info.stdout).unwrap();
    let table = dir.join("scores.parquet");
    common::interop("make_scores.py", &[s(&info_path), s(&table), &seed.to_string()]).ok();
    table
}

/// Prunes and reports `input` at the same settings and checks that every shared number agrees
/// and that something was removed (so agreement is not 0 == 0).
fn assert_prune_and_report_agree(input: &Path, output_name: &str, extra: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let table = scores_for(input, extra, dir.path(), 7);
    let settings = ["--scores", s(&table), "--subop-remove", "0.3", "--dedup-threshold", "0.9", "--history", "2"];
    let out = dir.path().join(output_name);
    let mut prune = vec!["prune", s(input), s(&out), "--json", "--quiet"];
    prune.extend_from_slice(&settings);
    prune.extend_from_slice(extra);
    let pruned = cli(&prune).ok().json();
    let html = dir.path().join("report.html");
    let mut report = vec!["report", s(input), "--out", s(&html), "--json", "--quiet"];
    report.extend_from_slice(&settings);
    report.extend_from_slice(extra);
    let reported = cli(&report).ok().json();
    for key in common::DECISION_COUNTS.iter().chain(&["subop_threshold", "dedup_threshold"]) {
        assert_eq!(pruned[key], reported[key], "{}: {key} differs between prune and report", input.display());
    }
    let removed = pruned["transitions_in"].as_u64().unwrap() - pruned["transitions_kept"].as_u64().unwrap();
    assert!(removed > 0, "{}: nothing removed, the comparison proves nothing", input.display());
    assert!(pruned["subop_threshold"].as_f64().is_some(), "{pruned}");
}

#[test]
fn prune_and_report_agree_on_robomimic() {
    assert_prune_and_report_agree(&testdata("robomimic_small.hdf5"), "out.hdf5", &[]);
}

#[test]
fn prune_and_report_agree_on_rlds() {
    assert_prune_and_report_agree(&fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0"), "out", &[]);
}

#[test]
fn prune_and_report_agree_on_lerobot_v21_and_v30() {
    // meta/ lists 100 episodes, files exist for 3 of them (fixtures README §3.1).
    let v21 = fixture("lerobot/v21_g1");
    assert_prune_and_report_agree(&v21, "out", &["--skip-corrupt"]);
    // v3.0 with its AV1 camera: the same episodes migrated (video stream-copied). The v3.0
    // fixture itself has no MP4s beside its metadata.
    let dir = tempfile::tempdir().unwrap();
    let v30 = dir.path().join("v30");
    cli(&["convert", s(&v21), s(&v30), "--to", "lerobot", "--skip-corrupt", "--quiet"]).ok();
    assert_prune_and_report_agree(&v30, "out", &[]);
}

#[test]
fn prune_and_report_agree_on_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let mapping = dir.path().join("joints.toml");
    std::fs::write(
        &mapping,
        "[time]\nreference_topic = \"/joint_state\"\n[features]\n\"observation/state\" = { topic = \"/joint_state\", field = \"position\" }\n",
    )
    .unwrap();
    let input = fixture("mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap");
    assert_prune_and_report_agree(&input, "out.mcap", &["--mapping", s(&mapping)]);
}

/// Regression: `report` on a LeRobot dataset whose camera is an AV1 video stopped with "the
/// camera is not a numeric image column"; its thumbnails now come from the decoded frames.
#[test]
fn report_shows_thumbnails_of_a_video_camera() {
    let input = fixture("lerobot/v21_g1");
    let dir = tempfile::tempdir().unwrap();
    let table = scores_for(&input, &["--skip-corrupt"], dir.path(), 3);
    let html = dir.path().join("report.html");
    let args = ["report", s(&input), "--out", s(&html), "--scores", s(&table), "--skip-corrupt", "--json", "--quiet"];
    let run = cli(&args).ok().json();
    let camera = run["camera"].as_str().expect("a camera was picked");
    assert_eq!(camera, "observation/cam_high", "the v2.1 fixture's one camera, an AV1 video");
    let thumbnails = run["thumbnails"].as_u64().unwrap();
    assert!(thumbnails >= 3, "{run}");
    let page = std::fs::read_to_string(&html).unwrap();
    let pngs = page.matches("data:image/png;base64,").count() as u64;
    assert_eq!(pngs, thumbnails, "every thumbnail is an inline PNG");
    // Decoded pixels, not a blank: the thumbnails of different moments differ.
    let uris: std::collections::BTreeSet<&str> =
        page.split("data:image/png;base64,").skip(1).map(|rest| &rest[..rest.find('"').unwrap()]).collect();
    assert!(uris.len() > 1, "all thumbnails are the same image");
}
