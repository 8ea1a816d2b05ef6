//! JSON we write keeps the key order it is written in, whatever crates a build includes
//! (serde_json's `preserve_order` is declared once for the workspace; it used to be turned on
//! by the LeRobot crate alone, so a crate built without it wrote its JSON sorted, see
//! `env_args_keep_robomimics_key_order_in_any_build` in the robomimic crate, which fails when
//! that crate is tested alone without the workspace declaration). On the real fixtures:

mod common;

use common::{cli, fixture, python_snippet, s};

#[test]
fn robomimic_env_args_from_rlds_keep_robomimics_key_order() {
    let input = fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bridge.hdf5");
    cli(&["convert", s(&input), s(&out), "--quiet"]).ok();
    let run =
        python_snippet("import sys, h5py; print(h5py.File(sys.argv[1])['data'].attrs['env_args'])", &[s(&out)]).ok();
    // robomimic's own `json.dumps` order: env_name, type, env_kwargs.
    assert_eq!(run.stdout.trim(), r#"{"env_name":"bridge_dataset","type":2,"env_kwargs":{"control_freq":5.0}}"#);
}

#[test]
fn lerobot_info_json_keeps_the_source_key_order() {
    let input = fixture("lerobot/v21_g1");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("v21");
    cli(&["convert", s(&input), s(&out), "--lerobot-version", "v2.1", "--skip-corrupt", "--quiet"]).ok();
    let keys = |path: &std::path::Path| -> Vec<String> {
        let run = python_snippet("import sys, json; print('\\n'.join(json.load(open(sys.argv[1]))))", &[s(path)]).ok();
        run.stdout.lines().map(str::to_string).collect()
    };
    let source = keys(&input.join("meta/info.json"));
    let written = keys(&out.join("meta/info.json"));
    assert_eq!(&written[..source.len()], &source[..], "the source's keys, in the source's order, come first");
    assert_eq!(source[0], "codebase_version", "the fixture's info.json is not sorted");
}
