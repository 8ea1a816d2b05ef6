//! validate as a doctor on robomimic files: each check caught on a file mutated with h5py,
//! absent on the clean files, and `--fix` repairing what the data determine.

mod common;

use std::path::{Path, PathBuf};

use common::{cli, contents, diagnose, python_snippet, s, testdata};

const CLEAN: [&str; 3] = ["robomimic_small.hdf5", "robomimic_libero_small.hdf5", "robomimic_mimicgen_small.hdf5"];

/// A copy of robomimic_small.hdf5 changed by `code` (h5py, with `f` open read-write).
fn mutated(dir: &Path, name: &str, code: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::copy(testdata("robomimic_small.hdf5"), &path).unwrap();
    let script = format!("import sys, h5py, numpy as np\nf = h5py.File(sys.argv[1], 'r+')\n{code}\nf.close()\n");
    python_snippet(&script, &[s(&path)]).ok();
    path
}

#[test]
fn clean_robomimic_files_have_no_findings_even_when_strict() {
    for name in CLEAN {
        let d = diagnose(&testdata(name), &["--strict"]);
        assert_eq!((d.status, d.codes()), (0, vec![]), "{name}: {:#?}", d.findings());
        assert_eq!(d.report["valid"], true);
    }
}

#[test]
fn num_samples_and_total_against_the_data_are_caught_and_fixed() {
    let dir = tempfile::tempdir().unwrap();
    let path = mutated(dir.path(), "lengths.hdf5", "f['data/demo_0'].attrs['num_samples'] = 40");
    let before = contents(&path);
    let d = diagnose(&path, &[]);
    assert_eq!(d.status, 1);
    let rows = d.finding("RM004");
    assert_eq!((rows["severity"].as_str(), rows["episode"].as_str()), (Some("error"), Some("demo_0")));
    assert!(rows["message"].as_str().unwrap().contains("rows but num_samples is 40"), "{rows}");
    assert!(rows["hint"].as_str().unwrap().contains("--fix"), "{rows}");
    assert!(rows["file"].is_null() || rows["file"].as_str().unwrap().ends_with("lengths.hdf5"));
    let total = d.finding("RM010");
    assert_eq!(total["key"], "data/total");

    let fixed = dir.path().join("fixed.hdf5");
    let run = cli(&["validate", s(&path), "--fix", s(&fixed), "--json"]);
    assert_eq!(run.status, 0, "{}{}", run.stdout, run.stderr);
    let report = run.json();
    let repaired = common::codes_of(&report["fixed"]["repairs"]);
    // total already held the data's sum: only num_samples was wrong, and RM010 goes with it.
    assert_eq!(repaired, ["RM004"]);
    assert_eq!(report["fixed"]["findings"], serde_json::json!([]));
    assert_eq!(contents(&path), before, "--fix changed its input");
    let read = python_snippet(
        "import sys, h5py\nf = h5py.File(sys.argv[1])\nprint(f['data/demo_0'].attrs['num_samples'], f['data'].attrs['total'])",
        &[s(&fixed)],
    )
    .ok();
    let original = python_snippet(
        "import sys, h5py\nf = h5py.File(sys.argv[1])\nprint(f['data/demo_0/actions'].shape[0], f['data'].attrs['total'])",
        &[s(&testdata("robomimic_small.hdf5"))],
    )
    .ok();
    assert_eq!(read.stdout, original.stdout, "the fix restores the lengths the data hold");
}

#[test]
fn a_total_alone_is_fixed_and_the_fix_never_writes_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let path = mutated(dir.path(), "total.hdf5", "f['data'].attrs['total'] = 5");
    let d = diagnose(&path, &[]);
    assert_eq!((d.status, d.codes()), (1, vec!["RM010".to_string()]));
    let refused = cli(&["validate", s(&path), "--fix", s(&path)]);
    assert_eq!(refused.status, 1, "{}", refused.stderr);
    assert!(refused.stderr.contains("the output is the input"), "{}", refused.stderr);
    let fixed = dir.path().join("fixed.hdf5");
    cli(&["validate", s(&path), "--fix", s(&fixed)]).ok();
    assert!(diagnose(&fixed, &["--strict"]).codes().is_empty());
    assert!(diagnose(&path, &[]).has("RM010"), "the input is still as it was");
}

#[test]
fn masks_naming_missing_demos_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let path =
        mutated(dir.path(), "masks.hdf5", "del f['mask/valid']\nf['mask/valid'] = np.array([b'demo_77'], dtype='S7')");
    let d = diagnose(&path, &[]);
    assert_eq!(d.status, 1);
    let f = d.finding("RM014");
    assert_eq!(f["key"], "mask/valid");
    assert!(f["message"].as_str().unwrap().contains("demo_77"), "{f}");
}

#[test]
fn actions_shape_finiteness_range_and_width_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let shape = mutated(
        dir.path(),
        "shape.hdf5",
        "a = f['data/demo_1/actions'][()]\ndel f['data/demo_1/actions']\nf['data/demo_1/actions'] = a[:, 0]",
    );
    let d = diagnose(&shape, &[]);
    assert_eq!(d.status, 1);
    assert_eq!(d.finding("RM020")["episode"], "demo_1");

    let nan = mutated(dir.path(), "nan.hdf5", "a = f['data/demo_2/actions']\na[3, 4] = np.nan");
    let f = diagnose(&nan, &[]).finding("RM021");
    assert_eq!((f["episode"].as_str(), f["severity"].as_str()), (Some("demo_2"), Some("error")));
    assert!(f["message"].as_str().unwrap().contains("step 3 dimension 4"), "{f}");

    // Outside the delta controller's input range: a warning, an error only with --strict.
    let range = mutated(dir.path(), "range.hdf5", "a = f['data/demo_0/actions']\na[0, 0] = 1.5");
    let d = diagnose(&range, &[]);
    assert_eq!((d.status, d.codes()), (0, vec!["RM022".to_string()]));
    assert_eq!(d.finding("RM022")["severity"], "warning");
    assert_eq!(diagnose(&range, &["--strict"]).status, 1);

    let width = mutated(
        dir.path(),
        "width.hdf5",
        "a = f['data/demo_3/actions'][()]\ndel f['data/demo_3/actions']\nf['data/demo_3/actions'] = a[:, :6]",
    );
    let f = diagnose(&width, &[]).finding("RM023");
    assert_eq!(f["episode"], "demo_3");
    assert!(f["message"].as_str().unwrap().contains("action dimension 6"), "{f}");
}

#[test]
fn the_text_report_names_code_place_and_hint() {
    let dir = tempfile::tempdir().unwrap();
    let path = mutated(dir.path(), "text.hdf5", "f['data'].attrs['total'] = 5");
    let run = cli(&["validate", s(&path)]);
    assert_eq!(run.status, 1);
    assert!(run.stdout.contains("1 error(s), 0 warning(s)"), "{}", run.stdout);
    assert!(run.stdout.contains("error RM010") && run.stdout.contains("key data/total"), "{}", run.stdout);
    assert!(run.stdout.contains("hint: `validate --fix` rewrites total"), "{}", run.stdout);
}

#[test]
fn a_file_that_is_not_hdf5_is_a_finding_naming_it_and_is_not_fixed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.hdf5");
    let bytes = std::fs::read(testdata("robomimic_small.hdf5")).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 3]).unwrap();
    let d = diagnose(&path, &[]);
    assert_eq!((d.status, d.codes()), (1, vec!["RM001".to_string()]));
    assert!(d.finding("RM001")["file"].as_str().unwrap().ends_with("cut.hdf5"));
    let run = cli(&["validate", s(&path), "--fix", s(&dir.path().join("fixed.hdf5"))]);
    assert_eq!(run.status, 1);
    assert!(run.stderr.contains("cannot be fixed (RM001)"), "{}", run.stderr);
    assert_eq!(common::listing(dir.path()), ["cut.hdf5"], "nothing left beside the target");
}

#[test]
fn a_demo_without_actions_or_num_samples_and_overlapping_splits_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let path = mutated(
        dir.path(),
        "demos.hdf5",
        "del f['data/demo_1/actions']\ndel f['data/demo_2'].attrs['num_samples']\n\
         del f['mask/valid']\nf['mask/valid'] = np.array([b'demo_0'], dtype='S6')",
    );
    let d = diagnose(&path, &[]);
    assert_eq!(d.status, 1);
    assert_eq!(d.finding("RM006")["episode"], "demo_1");
    assert_eq!(d.finding("RM003")["episode"], "demo_2");
    let overlap = d.finding("RM016");
    assert_eq!((overlap["episode"].as_str(), overlap["key"].as_str()), (Some("demo_0"), Some("mask/valid")));
}
