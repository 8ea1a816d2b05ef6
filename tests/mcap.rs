//! MCAP end to end on the real rosbag2, rerun and conformance files: `info` lists topics as
//! the contract says, `convert in.mcap out.mcap` is lossless as the python `mcap` library
//! reads it, and mcap_ros2 decodes every ROS 2 message of the output.

mod common;

use common::{cli, fixture, s, Run, SENSORS_MAPPING};
use serde_json::json;

/// tests/interop/check_mcap.py (python mcap, mcap_ros2).
fn mcap_check(args: &[&str]) -> Run {
    common::interop("check_mcap.py", args)
}

const RECORDINGS: &[&str] = &[
    "rosbag2/talker/talker.mcap",
    "rosbag2/wbag/wbag_0.mcap",
    "rosbag2/multiple_files/multiple_files_2.mcap",
    "rosbag2/convert_a/rewriter_a_0.mcap",
    "rosbag2/convert_b/rewriter_b_0.mcap",
    "rosbag2/cdr_test/cdr_test_0.mcap",
    "rosbag2/bag_with_topics_and_service_events/bag_with_topics_and_service_events.mcap",
    "rosbag2/test_bag_for_seek/test_bag_for_seek_0.mcap",
    "rosbag2/cpp_bags/only_topics.mcap",
    "rosbag2/cpp_bags/topics_and_services.mcap",
    "rerun/rosbag2_2025_09_10-13_03_56_0.mcap",
    "rerun/simple-protobuf.mcap",
    "rerun/foxglove_log.mcap",
    "conformance/OneAttachment/OneAttachment-ax-pad-st-sum.mcap",
    "conformance/OneMetadata/OneMetadata-mdx-pad-st-sum.mcap",
];

#[test]
fn info_lists_every_topic_with_counts_and_times() {
    let info = cli(&["info", s(&fixture("mcap/rosbag2/talker/talker.mcap")), "--json"]).ok().json();
    assert_eq!(info["format"], "mcap");
    let topics = info["topics"].as_array().unwrap();
    assert_eq!(topics.len(), 3);
    assert_eq!(
        topics[0],
        json!({"topic": "/parameter_events", "schema_name": "rcl_interfaces/msg/ParameterEvent", "message_encoding": "cdr",
               "message_count": 0, "first_log_time_ns": null, "last_log_time_ns": null})
    );
    assert_eq!(topics[2]["topic"], "/topic");
    assert_eq!(topics[2]["schema_name"], "std_msgs/msg/String");
    assert_eq!(topics[2]["message_count"], 10);
    assert!(topics[2]["last_log_time_ns"].as_u64().unwrap() > topics[2]["first_log_time_ns"].as_u64().unwrap());
    let text = cli(&["info", s(&fixture("mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap"))]).ok().stdout;
    assert!(text.contains("/joint_state ") && text.contains("sensor_msgs/msg/JointState"), "{text}");
}

#[test]
fn convert_mcap_to_mcap_keeps_every_record_as_python_mcap_reads_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut undecodable = 0;
    for (i, name) in RECORDINGS.iter().enumerate() {
        let input = fixture(&format!("mcap/{name}"));
        let output = dir.path().join(format!("{i}.mcap"));
        cli(&["convert", s(&input), s(&output), "--quiet"]).ok();
        let compared = mcap_check(&["compare", s(&input), s(&output)]);
        assert_eq!(compared.status, 0, "{name}: {}", compared.stderr);
        if name.starts_with("rosbag2/") || name.contains("rosbag2_") {
            // mcap_ros2 cannot parse rosbag2's service-event schemas (they hold the .srv text,
            // not the event type; our decoder expands them, tests/ros2_decode.rs): there the
            // output must fail as the input does, everywhere else decode in full.
            let (before, after) = (mcap_check(&["decode", s(&input)]), mcap_check(&["decode", s(&output)]));
            assert_eq!(
                (before.status, before.stdout.clone()),
                (after.status, after.stdout),
                "{name}: {}",
                after.stderr
            );
            if before.status != 0 {
                assert!(
                    before.stderr.contains("_Event"),
                    "{name}: only service events fail in mcap_ros2: {}",
                    before.stderr
                );
                undecodable += 1;
            }
        }
    }
    assert!(undecodable <= 2, "service-event bags only");
    // Empty channels survive: only_topics has three channels, one with messages.
    let out = dir.path().join("8.mcap");
    let info = cli(&["info", s(&out), "--json"]).ok().json();
    let counts: Vec<u64> =
        info["topics"].as_array().unwrap().iter().map(|t| t["message_count"].as_u64().unwrap()).collect();
    assert_eq!(counts.len(), 3);
    assert_eq!(counts.iter().sum::<u64>(), 7);
}

#[test]
fn what_needs_a_topic_mapping_is_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture("mcap/rosbag2/talker/talker.mcap");
    let run = cli(&["convert", s(&input), s(&dir.path().join("x.hdf5")), "--to", "robomimic"]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("needs a topic mapping"), "{}", run.stderr);
    assert!(!dir.path().join("x.hdf5").exists());
}

const RERUN: &str = "mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap";

#[test]
fn a_mapping_makes_episodes_of_topics_aligned_to_the_reference_ticks() {
    let dir = tempfile::tempdir().unwrap();
    let mapping = dir.path().join("joints.toml");
    std::fs::write(&mapping, "[time]\nreference_topic = \"/joint_state\"\n[features]\n\"observation/state\" = { topic = \"/joint_state\", field = \"position\" }\n\"observation/effort\" = { topic = \"/joint_state\", field = \"effort\" }\n").unwrap();
    let input = fixture(RERUN);
    let info = cli(&["info", s(&input), "--mapping", s(&mapping), "--json"]).ok().json();
    assert_eq!(info["episode_lengths"], json!([15]));
    assert!((info["fps"].as_f64().unwrap() - 10.0).abs() < 1.0, "{}", info["fps"]);
    // Through RLDS, as TFDS reads it: the first JointState's values.
    let out = dir.path().join("rlds");
    cli(&["convert", s(&input), s(&out), "--mapping", s(&mapping), "--to", "rlds", "--quiet"]).ok();
    let dump = dir.path().join("dump.json");
    common::interop("check_rlds.py", &["dump", s(&out.join("rosbag2_2025_09_10_13_03_56_0/1.0.0")), s(&dump)]).ok();
    let dump: serde_json::Value = serde_json::from_slice(&std::fs::read(&dump).unwrap()).unwrap();
    let steps = &dump["episodes"][0]["steps"];
    let first = |key: &str| -> Vec<f64> {
        steps[key]["values"].as_array().unwrap()[..4].iter().map(|v| v.as_f64().unwrap()).collect()
    };
    assert_eq!(first("observation/state"), vec![0.0, 1.3f32 as f64, -0.2f32 as f64, 0.1f32 as f64]);
    assert_eq!(first("observation/effort"), vec![2.0, 4.5, 1.2f32 as f64, 0.5]);

    // A topic whose messages never come near the ticks is reported as gaps, not invented.
    std::fs::write(&mapping, "[time]\nreference_topic = \"/joint_state\"\n[features]\n\"observation/state\" = { topic = \"/joint_state\", field = \"position\" }\n\"observation/light\" = { topic = \"/illuminance\", field = \"illuminance\" }\n").unwrap();
    let info = cli(&["info", s(&input), "--mapping", s(&mapping), "--json"]).ok().json();
    assert_eq!(info["episode_lengths"], json!([0]));
    assert_eq!(info["attributes"]["gaps/observation/light"], 15);
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[time]\nfps = 10.0\n[features]\n\"x\" = { topic = \"/nope\" }\n").unwrap();
    let run = cli(&["info", s(&input), "--mapping", s(&bad)]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("topic /nope is not in the recording"), "{}", run.stderr);
}

#[test]
fn a_pruned_recording_drops_every_topics_messages_in_removed_ranges_and_keeps_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let mapping = dir.path().join("sensors.toml");
    std::fs::write(&mapping, SENSORS_MAPPING).unwrap();
    let input = fixture(RERUN);
    let info = cli(&["info", s(&input), "--mapping", s(&mapping), "--json"]).ok().json();
    let key = info["episode_keys"][0].as_str().unwrap().to_string();
    assert_eq!(info["episode_lengths"], json!([10]));
    // Frames 4..7 suboptimal; no duplicates.
    let scores = dir.path().join("scores.parquet");
    let made = common::python_snippet(
        "import sys, pyarrow as pa, pyarrow.parquet as pq\n\
         n = 10\n\
         pq.write_table(pa.table({'episode': [sys.argv[1]] * n, 'frame': pa.array(range(n), pa.int64()),\n\
         \x20   'subop_score': [0.9 if 4 <= t < 7 else 0.1 for t in range(n)], 'dedup_max_sim': [0.0] * n}), sys.argv[2])\n",
        &[&key, s(&scores)],
    );
    assert_eq!(made.status, 0, "{}", made.stderr);
    let out = dir.path().join("pruned.mcap");
    let plan = dir.path().join("plan.json");
    let run = cli(&[
        "prune",
        s(&input),
        s(&out),
        "--mapping",
        s(&mapping),
        "--scores",
        s(&scores),
        "--subop-threshold",
        "0.5",
        "--alpha",
        "0",
        "--plan-out",
        s(&plan),
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(run["transitions_kept"], 7, "{run}");
    let checked = mcap_check(&["check-prune", s(&input), s(&out), s(&plan), "/battery_state"]);
    assert_eq!(checked.status, 0, "{}", checked.stderr);
    let summary: serde_json::Value = serde_json::from_str(&checked.stdout).unwrap();
    assert_eq!(summary["removed_ranges"], 1);
    assert_eq!(summary["per_topic"]["/battery_state"], 7);
    assert!(summary["messages_out"].as_u64().unwrap() < summary["messages_in"].as_u64().unwrap());
    let decoded = mcap_check(&["decode", s(&out)]);
    assert_eq!(decoded.status, 0, "{}", decoded.stderr);
}

#[test]
fn json_channels_feed_features_and_bad_messages_are_errors_or_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let mapping = dir.path().join("mouse.toml");
    std::fs::write(&mapping, "[time]\nreference_topic = \"mouse\"\n[features]\n\"observation/pointer\" = { topic = \"mouse\" }\n\"observation/x\" = { topic = \"mouse\", field = \"clientX\" }\n").unwrap();
    let input = fixture("mcap/rerun/simple-protobuf.mcap");
    let info = cli(&["info", s(&input), "--mapping", s(&mapping), "--json"]).ok().json();
    assert_eq!(info["episode_lengths"], json!([292]));
    let out = dir.path().join("mouse.hdf5");
    cli(&["convert", s(&input), s(&out), "--mapping", s(&mapping), "--to", "robomimic", "--quiet"]).ok();
    let read = common::python_snippet(
        "import json, sys, h5py\nf = h5py.File(sys.argv[1], 'r')\ng = f['data/demo_0/obs']\n\
         print(json.dumps({'pointer': g['pointer'][0].tolist(), 'x': float(g['x'][0]), 'n': len(g['x'])}))\n",
        &[s(&out)],
    )
    .ok();
    let values: serde_json::Value = serde_json::from_str(read.stdout.trim()).unwrap();
    // JSON objects give their numbers in key order: clientX, clientY.
    assert_eq!(values, json!({"pointer": [1022.6953125, 1171.1796875], "x": 1022.6953125, "n": 292}));

    // A field that some messages lack: an error naming the topic and log time, or, with
    // --skip-bad-messages, those messages are left out and counted.
    std::fs::write(&mapping, "[time]\nfps = 5.0\nmax_age_ms = 10000\n[features]\n\"observation/missing\" = { topic = \"mouse\", field = \"clientZ\" }\n").unwrap();
    let run =
        cli(&["convert", s(&input), s(&dir.path().join("bad.hdf5")), "--mapping", s(&mapping), "--to", "robomimic"]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("no field \"clientZ\""), "{}", run.stderr);
    std::fs::write(&mapping, "[time]\nfps = 5.0\nmax_age_ms = 10000\n[features]\n\"observation/x\" = { topic = \"mouse\", field = \"clientX\" }\n\"observation/missing\" = { topic = \"mouse\", field = \"clientZ\" }\n").unwrap();
    let skipped = cli(&["info", s(&input), "--mapping", s(&mapping), "--skip-bad-messages", "--json"]).ok().json();
    assert_eq!(skipped["attributes"]["bad_messages/observation/missing"], 292);
    assert!(skipped["attributes"].get("bad_messages/observation/x").is_none());
    assert_eq!(skipped["episode_lengths"], json!([0]), "no tick has the missing field");
}

/// A recording of end-effector poses and a gripper (made by check_mcap.py make-poses) and the
/// mapping that samples it at 10 Hz and forms the action from pose deltas.
fn poses_recording(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let recording = dir.join("poses.mcap");
    let made = mcap_check(&["make-poses", s(&recording)]);
    assert_eq!(made.status, 0, "{}", made.stderr);
    let mapping = dir.join("poses.toml");
    std::fs::write(
        &mapping,
        "[time]\nfps = 10.0\nmax_age_ms = 150\n[features]\n\
         \"observation/eef_pose\" = { topic = \"/eef_pose\", field = \"pose\" }\n\
         \"observation/gripper\" = { topic = \"/gripper\", field = \"data\" }\n\
         [action]\nfrom_pose = \"observation/eef_pose\"\ngripper = \"observation/gripper\"\n",
    )
    .unwrap();
    (recording, mapping)
}

#[test]
fn without_an_action_topic_the_action_comes_from_end_effector_pose_deltas() {
    let dir = tempfile::tempdir().unwrap();
    let (recording, mapping) = poses_recording(dir.path());
    let info = cli(&["info", s(&recording), "--mapping", s(&mapping), "--json"]).ok().json();
    // The first tick comes before any gripper message, so it is a gap.
    assert_eq!(info["episode_lengths"], json!([19]));
    assert_eq!(info["attributes"]["gaps/observation/gripper"], 1);
    let out = dir.path().join("rlds");
    cli(&["convert", s(&recording), s(&out), "--mapping", s(&mapping), "--to", "rlds", "--quiet"]).ok();
    let dump = dir.path().join("dump.json");
    common::interop("check_rlds.py", &["dump", s(&out.join("poses/1.0.0")), s(&dump)]).ok();
    let dump: serde_json::Value = serde_json::from_slice(&std::fs::read(&dump).unwrap()).unwrap();
    let action: Vec<f64> = dump["episodes"][0]["steps"]["action"]["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(action.len(), 19 * 7);
    for t in 0..18 {
        let a = &action[t * 7..t * 7 + 7];
        assert!((a[0] - 0.01).abs() < 1e-6 && a[1].abs() < 1e-6 && a[2].abs() < 1e-6, "step {t}: {a:?}");
        assert!(a[3].abs() < 1e-6 && a[4].abs() < 1e-6 && (a[5] - 0.1).abs() < 1e-5, "step {t}: {a:?}");
        // The gripper observed at t + 1 (ticks 1..19 see gripper messages 0..18).
        assert_eq!(a[6], if t + 1 < 10 { 1.0 } else { 0.0 }, "step {t}");
    }
    assert!(action[18 * 7..18 * 7 + 6].iter().all(|v| *v == 0.0), "the last step holds still");
}

#[test]
fn a_recording_converts_to_lerobot_that_passes_the_lerobot_checks() {
    let dir = tempfile::tempdir().unwrap();
    let (recording, mapping) = poses_recording(dir.path());
    let out = dir.path().join("lerobot");
    cli(&[
        "convert",
        s(&recording),
        s(&out),
        "--mapping",
        s(&mapping),
        "--to",
        "lerobot",
        "--language",
        "pick the cube",
        "--quiet",
    ])
    .ok();
    let run =
        common::interop("check_lerobot.py", &["check", s(&out), "--expect-episodes", "1", "--expect-frames", "19"]);
    assert_eq!(run.status, 0, "{}\n{}", run.stdout, run.stderr);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(info["fps"], 10);
    assert_eq!(info["features"]["action"]["shape"], json!([7]));
    assert!(info["features"]["observation.eef_pose"].is_object(), "{}", info["features"]);
    let action =
        common::interop("check_lerobot.py", &["dump", s(&out), "--episode", "0", "--column", "action"]).ok().json();
    let first = action["values"].as_array().unwrap()[0]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect::<Vec<_>>();
    assert!((first[0] - 0.01).abs() < 1e-6 && (first[5] - 0.1).abs() < 1e-5, "{first:?}");
    let tasks = common::python_snippet(
        "import sys, pyarrow.parquet as pq; print(pq.read_table(sys.argv[1]).column('__index_level_0__').to_pylist())",
        &[s(&out.join("meta/tasks.parquet"))],
    )
    .ok();
    assert_eq!(tasks.stdout.trim(), "['pick the cube']");
}

#[test]
fn episodes_of_any_format_export_to_a_ros2_recording_foxglove_can_show() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::testdata("robomimic_small.hdf5");
    let out = dir.path().join("out.mcap");
    cli(&["convert", s(&input), s(&out), "--quiet"]).ok();
    let summary = mcap_check(&["summary", s(&out)]).ok().json();
    assert_eq!(summary["profile"], "ros2");
    assert_eq!(summary["failure_count"], 0, "{}", summary["failures"]);
    assert_eq!(summary["stamp_mismatches"], 0);
    assert_eq!(summary["out_of_order"], 0);
    assert_eq!(summary["statistics"]["compression"], json!(["zstd"]));
    let topics = summary["topics"].as_object().unwrap();
    let total: u64 = topics.values().map(|t| t["count"].as_u64().unwrap()).sum();
    assert_eq!(summary["decoded"].as_u64().unwrap(), total);
    assert_eq!(summary["statistics"]["message_count"].as_u64().unwrap(), total);
    let image_topics: Vec<&String> = topics.keys().filter(|t| t.ends_with("_image")).collect();
    assert!(image_topics.iter().any(|t| t.ends_with("/agentview_image")), "{topics:?}");
    for topic in &image_topics {
        let t = &topics[topic.as_str()];
        assert_eq!(t["schema"], "sensor_msgs/msg/CompressedImage", "{topic}");
        assert_eq!((t["schema_encoding"].as_str(), t["message_encoding"].as_str()), (Some("ros2msg"), Some("cdr")));
        assert_eq!(t["count"], 557, "{topic}");
        let images = &summary["images"][topic.as_str()];
        assert_eq!(images["bad"], 0, "{topic}");
        assert_eq!(images["formats"], json!(["jpeg"]), "{topic}");
        assert_eq!(images["sizes"], json!([[84, 84]]), "{topic}");
    }
    let actions = &topics["/actions"];
    assert_eq!(actions["schema"], "sensor_msgs/msg/JointState");
    assert_eq!(actions["count"], 557);
    for (topic, t) in topics.iter().filter(|(t, _)| !t.ends_with("_image")) {
        assert_eq!(t["schema"], "sensor_msgs/msg/JointState", "{topic}");
        assert_eq!(t["count"], 557, "{topic}");
    }
    let first = &summary["first_joint_states"]["/actions"];
    assert_eq!(first["log_time"], 0);
    assert_eq!(
        first["name"],
        json!(["actions/0", "actions/1", "actions/2", "actions/3", "actions/4", "actions/5", "actions/6"])
    );
    assert_eq!(first["velocity"], json!([]));
    let expected = common::python_snippet(
        "import h5py, json, sys; print(json.dumps([float(v) for v in h5py.File(sys.argv[1], 'r')['data/demo_0/actions'][0]]))",
        &[s(&input)],
    )
    .ok()
    .json();
    assert_eq!(first["position"], expected);
    let metadata = summary["metadata"].as_array().unwrap();
    let episodes: Vec<&serde_json::Value> =
        metadata.iter().filter(|m| m["name"] == "scizor_episode").map(|m| &m["metadata"]).collect();
    assert_eq!(episodes.len(), 12);
    assert_eq!(metadata.iter().filter(|m| m["name"] == "scizor_dataset").count(), 1);
    // episodes follow one another with a 1 s gap, frames over the whole of each source episode
    let mut frames = 0;
    let mut previous_end: Option<u64> = None;
    for (i, e) in episodes.iter().enumerate() {
        assert_eq!(e["index"], i.to_string());
        let (start, end): (u64, u64) =
            (e["start_ns"].as_str().unwrap().parse().unwrap(), e["end_ns"].as_str().unwrap().parse().unwrap());
        assert_eq!(start, previous_end.map_or(0, |p| p + 1_000_000_000));
        assert!(end > start);
        assert_eq!(e["source_start"], "0");
        frames += e["source_end"].as_str().unwrap().parse::<u64>().unwrap();
        previous_end = Some(end);
    }
    assert_eq!(frames, 557);

    // LeRobot (video) in: frames decoded from the videos, encoded as JPEG
    let lerobot = dir.path().join("lerobot");
    cli(&["convert", s(&input), s(&lerobot), "--to", "lerobot", "--vcodec", "libx264", "--quiet"]).ok();
    let out2 = dir.path().join("out2.mcap");
    cli(&["convert", s(&lerobot), s(&out2), "--quiet"]).ok();
    let summary = mcap_check(&["summary", s(&out2)]).ok().json();
    assert_eq!(summary["failure_count"], 0, "{}", summary["failures"]);
    let images = summary["images"].as_object().unwrap();
    assert!(!images.is_empty(), "{}", summary["topics"]);
    for (topic, info) in images {
        assert_eq!(summary["topics"][topic]["count"], 557, "{topic}");
        assert_eq!(info["bad"], 0, "{topic}");
        assert_eq!(info["sizes"], json!([[84, 84]]), "{topic}");
    }
    assert_eq!(summary["metadata"].as_array().unwrap().iter().filter(|m| m["name"] == "scizor_episode").count(), 12);
}

#[test]
fn mapping_flags_make_episodes_alone_or_over_a_mapping_file() {
    let input = fixture(RERUN);
    // Flags alone: the same episodes as the joints mapping file of the test above.
    let info = cli(&[
        "info",
        s(&input),
        "--map",
        "observation/state=/joint_state:position",
        "--map-reference-topic",
        "/joint_state",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(info["episode_lengths"], json!([15]));
    let keys: Vec<&str> = info["features"].as_array().unwrap().iter().map(|f| f["key"].as_str().unwrap()).collect();
    assert_eq!(keys, vec!["observation/state"]);
    // Over a file: the flag's time base replaces the file's, the flag's feature is added.
    let dir = tempfile::tempdir().unwrap();
    let mapping = dir.path().join("fixed.toml");
    std::fs::write(
        &mapping,
        "[time]\nfps = 2.0\n[features]\n\"observation/state\" = { topic = \"/joint_state\", field = \"position\" }\n",
    )
    .unwrap();
    let over = cli(&[
        "info",
        s(&input),
        "--mapping",
        s(&mapping),
        "--map-reference-topic",
        "/joint_state",
        "--map",
        "observation/effort=/joint_state:effort",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(over["episode_lengths"], json!([15]));
    assert_eq!(over["features"].as_array().unwrap().len(), 2);
    // Flags without a time base are refused, naming what is missing.
    let run = cli(&["info", s(&input), "--map", "observation/state=/joint_state:position"]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("--map flags") && run.stderr.contains("reference_topic or fps"), "{}", run.stderr);
    // The episode rule by flag: the joint messages split into two log-time ranges.
    let topics = cli(&["info", s(&input), "--json"]).ok().json();
    let joints = topics["topics"].as_array().unwrap().iter().find(|t| t["topic"] == "/joint_state").unwrap().clone();
    let (first, last) = (joints["first_log_time_ns"].as_u64().unwrap(), joints["last_log_time_ns"].as_u64().unwrap());
    let middle = first + (last - first) / 2;
    let ranges = format!("ranges:{first}-{middle},{middle}-{}", last + 1);
    let split = cli(&[
        "info",
        s(&input),
        "--map",
        "observation/state=/joint_state:position",
        "--map-reference-topic",
        "/joint_state",
        "--map-episodes",
        &ranges,
        "--json",
    ])
    .ok()
    .json();
    let lengths: Vec<u64> = split["episode_lengths"].as_array().unwrap().iter().map(|l| l.as_u64().unwrap()).collect();
    assert_eq!(lengths.len(), 2, "{split}");
    assert_eq!(lengths.iter().sum::<u64>(), 15);
    assert!(lengths.iter().all(|l| *l >= 5), "{lengths:?}");
    let bad = cli(&[
        "info",
        s(&input),
        "--map",
        "observation/state=/joint_state:position",
        "--map-fps",
        "2",
        "--map-episodes",
        "ranges:9-3",
    ]);
    assert_eq!(bad.status, 1);
    assert!(bad.stderr.contains("range 9-3 is empty"), "{}", bad.stderr);
    // The action from poses by flag, as the [action] table of the poses mapping gives it.
    let (recording, _) = poses_recording(dir.path());
    let info = cli(&[
        "info",
        s(&recording),
        "--map",
        "observation/eef_pose=/eef_pose:pose",
        "--map",
        "observation/gripper=/gripper:data",
        "--map-fps",
        "10",
        "--map-max-age-ms",
        "150",
        "--map-action-from-pose",
        "observation/eef_pose",
        "--map-action-gripper",
        "observation/gripper",
        "--json",
    ])
    .ok()
    .json();
    assert_eq!(info["episode_lengths"], json!([19]));
    let action =
        info["features"].as_array().unwrap().iter().find(|f| f["key"] == "action").expect("an action feature").clone();
    assert_eq!(action["step_shape"], json!([7]), "{action}");
}

#[test]
fn pruning_robomimic_into_mcap_writes_the_kept_segments_as_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let input = common::testdata("robomimic_small.hdf5");
    let (out, plan) = (dir.path().join("pruned.mcap"), dir.path().join("plan.json"));
    let report = cli(&["prune", s(&input), s(&out), "--plan-out", s(&plan), "--json"]).ok().json();
    assert_eq!(report["to"], "mcap");
    let kept = report["transitions_kept"].as_u64().unwrap();
    assert!(kept > 0 && kept < 557, "{report}");
    let summary = mcap_check(&["summary", s(&out)]).ok().json();
    assert_eq!(summary["failure_count"], 0, "{}", summary["failures"]);
    for (topic, t) in summary["topics"].as_object().unwrap() {
        assert_eq!(t["count"].as_u64(), Some(kept), "{topic}");
    }
    let episodes = summary["metadata"].as_array().unwrap().iter().filter(|m| m["name"] == "scizor_episode").count();
    assert_eq!(Some(episodes as u64), report["episodes_out"].as_u64());
    // Every /actions message is the source action of the frame the plan keeps there.
    common::python_snippet(
        r#"
import sys, json, h5py, numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
src, out, plan = sys.argv[1:4]
f = h5py.File(src, "r")
want = np.concatenate([f["data"][s["source"]]["actions"][s["start"]:s["end"]] for s in json.load(open(plan))["segments"]])
with open(out, "rb") as stream:
    got = np.array([m.position for _, _, _, m in make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=["/actions"])])
assert got.shape == want.shape, (got.shape, want.shape)
assert np.array_equal(got, want.astype(np.float64)), np.abs(got - want).max()
print(len(got))
"#,
        &[s(&input), s(&out), s(&plan)],
    )
    .ok();
}

#[test]
fn a_channel_whose_schema_record_is_damaged_is_an_input_error() {
    // Found by the corruption campaign (bench/corrupt.sh 300 1, mcap mutant 189): zeroing 8
    // bytes of the summary's Schema record left channel 3 pointing at no schema, and the
    // rewrite failed inside the writer with an error that named the output.
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("damaged.mcap");
    let mut bytes = std::fs::read(fixture(RERUN)).unwrap();
    bytes[1_400_417..1_400_425].fill(0);
    std::fs::write(&input, &bytes).unwrap();
    let out = dir.path().join("out.mcap");
    let run = cli(&["convert", s(&input), s(&out), "--quiet"]);
    assert_eq!(run.status, 1, "{}", run.stderr);
    assert!(
        run.stderr.contains(&format!(
            "error: {}: channel 3 (/events/write_split) references schema 3, which the recording does not define",
            input.display()
        )),
        "{}",
        run.stderr
    );
    assert_eq!(common::listing(dir.path()), vec!["damaged.mcap".to_string()]);
}
