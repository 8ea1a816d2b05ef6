//! Each driver declares its own options; a flag the chosen input or output format cannot use
//! is a usage error (exit 2) naming the flag and the format, and nothing is written.

mod common;

use common::{cli, fixture, listing, s, testdata};

/// Runs `args` in a fresh folder holding the output, expects exit 2 with every `needles` in
/// the message, and checks that nothing was written.
fn assert_usage_error(args: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut full: Vec<&str> = args.iter().map(|a| if *a == "OUT" { s(&out) } else { a }).collect();
    full.push("--quiet");
    let run = cli(&full);
    assert_eq!(run.status, 2, "{args:?}: expected a usage error, got {}:\n{}", run.status, run.stderr);
    for needle in needles {
        assert!(run.stderr.contains(needle), "{args:?}: {needle:?} missing from: {}", run.stderr);
    }
    assert_eq!(listing(dir.path()), Vec::<String>::new(), "{args:?}: a usage error wrote something");
}

#[test]
fn lerobot_output_options_are_refused_for_other_outputs() {
    let input = testdata("robomimic_small.hdf5");
    for (flag, value) in [("--vcodec", "libx264"), ("--lerobot-version", "v2.1"), ("--images", "image")] {
        assert_usage_error(&["convert", s(&input), "OUT", "--to", "rlds", flag, value], &[flag, "lerobot", "rlds"]);
    }
}

#[test]
fn rlds_output_options_are_refused_for_other_outputs() {
    let input = testdata("robomimic_small.hdf5");
    for flag in [["--name", "x"], ["--shard-size", "1MB"], ["--image-format", "jpeg"]] {
        assert_usage_error(
            &["convert", s(&input), "OUT", "--to", "lerobot", flag[0], flag[1]],
            &[flag[0], "rlds", "lerobot"],
        );
    }
    assert_usage_error(
        &["prune", s(&input), "OUT", "--to", "robomimic", "--unify-actions"],
        &["--unify-actions", "rlds", "robomimic"],
    );
}

#[test]
fn mcap_input_options_are_refused_for_other_inputs() {
    let input = fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0");
    assert_usage_error(&["convert", s(&input), "OUT", "--mapping", "topics.toml"], &["--mapping", "mcap", "rlds"]);
    assert_usage_error(&["convert", s(&input), "OUT", "--map-fps", "10"], &["--map-fps", "mcap", "rlds"]);
    let run = cli(&["info", s(&input), "--map-episodes", "file"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
    assert!(run.stderr.contains("--map-episodes") && run.stderr.contains("mcap"), "{}", run.stderr);
}

#[test]
fn skip_corrupt_is_refused_where_the_input_cannot_skip() {
    let input = testdata("robomimic_small.hdf5");
    assert_usage_error(&["convert", s(&input), "OUT", "--skip-corrupt"], &["--skip-corrupt", "robomimic"]);
    // Where the driver can skip, it is taken (the fixture's corrupt-free shards).
    let rlds = fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0");
    let run = cli(&["info", s(&rlds), "--skip-corrupt", "--json"]).ok().json();
    assert_eq!(run["episodes"], 50);
}

#[test]
fn language_is_refused_where_the_output_has_no_place_for_it() {
    let input = fixture("mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("copy.mcap");
    let run = cli(&["convert", s(&input), s(&out), "--language", "pick the cube", "--quiet"]);
    assert_eq!(run.status, 2, "{}", run.stderr);
    assert!(run.stderr.contains("--language") && run.stderr.contains("mcap"), "{}", run.stderr);
    assert!(!out.exists());
}

#[test]
fn the_options_of_the_chosen_formats_are_taken() {
    let input = testdata("robomimic_small.hdf5");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rlds");
    let run = cli(&["convert", s(&input), s(&out), "--to", "rlds", "--name", "lift_small", "--json"]).ok().json();
    assert_eq!(run["to"], "rlds");
    assert!(out.join("lift_small/1.0.0/features.json").is_file(), "{:?}", listing(&out));
}

#[test]
fn help_groups_the_options_by_format() {
    let help = cli(&["convert", "--help"]).ok().stdout;
    for heading in ["RLDS output options:", "LeRobot output options:", "MCAP input options:"] {
        assert!(help.contains(heading), "{heading} missing from convert --help:\n{help}");
    }
    // Each flag sits under its format's heading.
    let section = |heading: &str| {
        let start = help.find(heading).unwrap();
        let rest = &help[start + heading.len()..];
        rest[..rest.find("\n\n").unwrap_or(rest.len())].to_string()
    };
    assert!(section("RLDS output options:").contains("--shard-size"));
    assert!(section("LeRobot output options:").contains("--vcodec"));
    assert!(section("MCAP input options:").contains("--map-fps"));
}
