//! MCAP end to end on the real rosbag2, rerun and conformance files: `info` lists topics as
//! the contract says, `convert in.mcap out.mcap` is lossless as the python `mcap` library
//! reads it, and mcap_ros2 decodes every ROS 2 message of the output.

mod common;

use std::process::Command;

use common::{cli, fixture, python, root, s, Run};
use serde_json::json;

fn mcap_check(args: &[&str]) -> Run {
    let output = Command::new(python()).arg(root().join("tests/interop/check_mcap.py")).args(args).output().expect("run python");
    Run {
        status: output.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
    }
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
            assert_eq!((before.status, before.stdout.clone()), (after.status, after.stdout), "{name}: {}", after.stderr);
            if before.status != 0 {
                assert!(before.stderr.contains("_Event"), "{name}: only service events fail in mcap_ros2: {}", before.stderr);
                undecodable += 1;
            }
        }
    }
    assert!(undecodable <= 2, "service-event bags only");
    // Empty channels survive: only_topics has three channels, one with messages.
    let out = dir.path().join("8.mcap");
    let info = cli(&["info", s(&out), "--json"]).ok().json();
    let counts: Vec<u64> = info["topics"].as_array().unwrap().iter().map(|t| t["message_count"].as_u64().unwrap()).collect();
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
