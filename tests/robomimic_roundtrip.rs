//! Lossless round trips and `info` on robomimic files and their variants, checked by h5py.

mod common;

use common::*;

fn round_trip(name: &str) {
    let dir = tempfile::tempdir().unwrap();
    let src = testdata(name);
    let out = dir.path().join("copy.hdf5");
    let summary = cli(&["convert", s(&src), s(&out), "--json"]).ok().json();
    assert_eq!(summary["episodes_in"], summary["episodes_out"]);
    assert_eq!(summary["episodes_copied_whole"], summary["episodes_in"]);
    let compared = h5py_check(&["compare", s(&src), s(&out)]).ok().json();
    assert!(compared["datasets"].as_u64().unwrap() > 10, "{compared}");
    assert!(compared["attributes"].as_u64().unwrap() > 3, "{compared}");
}

#[test]
fn robomimic_round_trip_keeps_every_value_dtype_and_attribute() {
    round_trip("robomimic_small.hdf5");
}

#[test]
fn libero_round_trip_keeps_uint8_rewards_and_file_attributes() {
    round_trip("robomimic_libero_small.hdf5");
}

#[test]
fn mimicgen_round_trip_keeps_nested_datagen_info() {
    round_trip("robomimic_mimicgen_small.hdf5");
}

#[test]
fn the_compare_check_notices_a_changed_value() {
    // The lossless check itself must be able to fail.
    let dir = tempfile::tempdir().unwrap();
    let src = testdata("robomimic_small.hdf5");
    let out = dir.path().join("copy.hdf5");
    cli(&["convert", s(&src), s(&out), "--quiet"]).ok();
    python_snippet(
        "import sys, h5py\nf = h5py.File(sys.argv[1], 'r+')\nf['data/demo_0/actions'][3, 2] += 1e-9\n",
        &[s(&out)],
    )
    .ok();
    let run = h5py_check(&["compare", s(&src), s(&out)]);
    assert_eq!(run.status, 1);
    assert!(run.stdout.contains("demo_0") && run.stdout.contains("actions"), "{}", run.stdout);
}

#[test]
fn info_lists_demos_in_integer_order_with_fps_from_env_args() {
    let info = cli(&["info", s(&testdata("robomimic_small.hdf5")), "--json"]).ok().json();
    let keys: Vec<&str> = info["episode_keys"].as_array().unwrap().iter().map(|k| k.as_str().unwrap()).collect();
    let numbers: Vec<u64> = keys.iter().map(|k| k[5..].parse().unwrap()).collect();
    let mut sorted = numbers.clone();
    sorted.sort();
    assert_eq!(numbers, sorted, "robomimic orders demos by integer suffix: {keys:?}");
    assert!(keys.contains(&"demo_10") && keys.contains(&"demo_2"));
    assert_eq!(info["fps"].as_f64(), Some(20.0));
    assert!(info["fps_source"].as_str().unwrap().contains("control_freq"));
    let lengths: u64 = info["episode_lengths"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(info["steps"].as_u64(), Some(lengths));
    assert_eq!(info["attributes"]["total"].as_u64(), Some(lengths));
    let image = info["features"].as_array().unwrap().iter().find(|f| f["key"] == "obs/agentview_image").unwrap();
    assert_eq!(image["kind"], "raw_image");
    assert_eq!(image["dtype"], "uint8");
    assert_eq!(image["step_shape"], serde_json::json!([84, 84, 3]));
    assert_eq!(info["subsets"]["valid"].as_u64().unwrap() + info["subsets"]["train"].as_u64().unwrap(), 12);
}

#[test]
fn validate_reports_a_mask_naming_a_missing_demo_and_overlapping_splits() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad_masks.hdf5");
    std::fs::copy(testdata("robomimic_small.hdf5"), &path).unwrap();
    let code = "import sys, h5py, numpy as np\nf = h5py.File(sys.argv[1], 'r+')\n\
                del f['mask/valid']\nf['mask/valid'] = np.array([b'demo_0', b'demo_77'], dtype='S7')\n\
                f['data'].attrs['total'] = 5\n";
    python_snippet(code, &[s(&path)]).ok();
    let run = cli(&["validate", s(&path)]);
    assert_eq!(run.status, 1);
    assert!(run.stdout.contains("names demo_77, which does not exist"), "{}", run.stdout);
    assert!(run.stdout.contains("in both train and valid"), "{}", run.stdout);
    assert!(run.stdout.contains("total is 5"), "{}", run.stdout);
}
