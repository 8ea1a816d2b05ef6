//! The pip package: scripts/build-wheel.sh builds the wheel (here from the test profile's
//! binary), a fresh venv installs it, and the CLI on PATH and `import scizor_convert` run on
//! fixtures. Every library the installed binary loads comes from the wheel but glibc's own and
//! the compiler runtime, so no dev package (nor X11 or GLib, which Debian's FFmpeg links) is
//! needed where it is installed.

mod common;

use std::path::Path;
use std::process::Command;

use common::{fixture, s, testdata};

fn run(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{cmd:?}:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn the_wheel_installs_in_a_fresh_venv_and_runs_the_cli_and_the_module_on_its_bundled_libraries() {
    let root = common::root();
    let built = run(Command::new("bash")
        .arg(root.join("scripts/build-wheel.sh"))
        .env("WHEEL_PROFILE", "dev")
        .current_dir(&root));
    let wheel = built.lines().last().unwrap().trim().to_string();
    assert!(wheel.ends_with(".whl"), "{built}");
    // Again: maturin patches the binary it packages in place, and a second build once found it
    // patched and failed ("required library libavformat-....so.59 could not be located").
    let again = run(Command::new("bash")
        .arg(root.join("scripts/build-wheel.sh"))
        .env("WHEEL_PROFILE", "dev")
        .current_dir(&root));
    assert_eq!(again.lines().last().unwrap().trim(), wheel);
    let dir = tempfile::tempdir().unwrap();
    let venv = dir.path().join("venv");
    run(Command::new("python3").args(["-m", "venv", s(&venv)]));
    run(Command::new(venv.join("bin/pip"))
        .args(["install", "-q", "--disable-pip-version-check"])
        .arg(root.join(&wheel)));

    // The binary's libraries: from the wheel, or glibc's and the compiler runtime's.
    let site =
        run(Command::new(venv.join("bin/python"))
            .args(["-c", "import sysconfig; print(sysconfig.get_path('platlib'))"]));
    let binary = Path::new(site.trim()).join("scizor_convert.scripts/scizor-convert");
    let ldd = run(Command::new("ldd").arg(&binary));
    let system = [
        "linux-vdso",
        "ld-linux",
        "libc.so",
        "libm.so",
        "libdl.so",
        "librt.so",
        "libpthread.so",
        "libresolv.so",
        "libgcc_s.so",
        "libstdc++.so",
        "libmvec.so",
    ];
    for line in ldd.lines().map(str::trim) {
        assert!(!line.contains("not found"), "{line}");
        let name = line.split_whitespace().next().unwrap_or_default();
        assert!(
            line.contains("scizor_convert.libs") || system.iter().any(|p| name.starts_with(p)) || name.starts_with('/'),
            "{name} comes from the system, not the wheel: {line}"
        );
    }
    for lib in ["libhdf5", "libavcodec", "libX11"] {
        assert!(ldd.contains(lib), "{lib} should be bundled:\n{ldd}");
    }

    // The CLI on PATH, on a LeRobot fixture with AV1 video (FFmpeg from the wheel) and on HDF5.
    let cli = venv.join("bin/scizor-convert");
    let info = run(Command::new(&cli).args(["info", s(&fixture("lerobot/v21_g1")), "--skip-corrupt", "--json"]));
    let info: serde_json::Value = serde_json::from_str(&info).unwrap();
    assert_eq!(info["episodes"], 3);
    let out = dir.path().join("g1_v30");
    run(Command::new(&cli).args(["convert", s(&fixture("lerobot/v21_g1")), s(&out), "--skip-corrupt", "--quiet"]));
    assert!(out.join("meta/info.json").is_file());

    // The module: every function returns what --json prints; read_scores a pyarrow Table.
    let script = r#"
import sys, os, scizor_convert as sc
data, tmp = sys.argv[1], sys.argv[2]
assert sc.binary().endswith("scizor-convert")
info = sc.info(data)
assert info["episodes"] == 12 and info["format"] == "robomimic", info
assert sc.validate(data)["valid"] is True
conv = sc.convert(data, os.path.join(tmp, "valid.hdf5"), filter_key="valid")
assert conv["episodes_selected"] == 1, conv
pruned = sc.prune(data, os.path.join(tmp, "pruned.hdf5"), subop_remove=0.2)
assert pruned["transitions_kept"] < pruned["transitions_in"] == 557, pruned
split = sc.split(data, os.path.join(tmp, "split.hdf5"), val=0.25, seed=1)
assert (split["train_episodes"], split["val_episodes"]) == (9, 3), split
scored = sc.score(data, out=os.path.join(tmp, "scores.parquet"))
table = sc.read_scores(os.path.join(tmp, "scores.parquet"))
assert table.num_rows == 557 and "subop_score" in table.column_names, table.schema
try:
    sc.convert(data, os.path.join(tmp, "x.hdf5"), episodes="demo_99")
    raise SystemExit("no error for a missing episode")
except sc.ScizorError as e:
    assert e.status == 1 and "demo_99" in str(e), e
print("ok")
"#;
    let done = run(Command::new(venv.join("bin/python")).args([
        "-c",
        script,
        s(&testdata("robomimic_small.hdf5")),
        s(dir.path()),
    ]));
    assert!(done.trim().ends_with("ok"), "{done}");
}
