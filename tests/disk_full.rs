//! Out of space and out of quota: a write that fails (ENOSPC on a full filesystem, EFBIG past
//! `ulimit -f`) is this command's error, naming the output, with exit 1, nothing left beside
//! the target and the input unchanged. Never a swallowed error and a short output.
//!
//! ENOSPC needs a small filesystem: a tmpfs mounted for the test, which needs root (CI runs as
//! root). Where the mount is refused the test fails and says so.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{fixture, listing, s, testdata};

/// A tmpfs of `kib` KiB mounted on a fresh folder, unmounted on drop.
struct SmallDisk {
    _dir: tempfile::TempDir,
    mount: PathBuf,
}

impl SmallDisk {
    fn new(kib: u64) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let mount = dir.path().join("disk");
        std::fs::create_dir(&mount).unwrap();
        let done = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs", s(&mount)])
            .output()
            .expect("run mount");
        assert!(
            done.status.success(),
            "the ENOSPC tests mount a small tmpfs and need root for it (CI runs as root): {}",
            String::from_utf8_lossy(&done.stderr)
        );
        SmallDisk { _dir: dir, mount }
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.mount).status();
    }
}

fn digest(path: &Path) -> Vec<u8> {
    use sha2::{Digest, Sha256};
    let files = if path.is_dir() { common::files_under(path) } else { vec![(path.to_path_buf(), String::new())] };
    let mut hasher = Sha256::new();
    for (file, relative) in files {
        hasher.update(relative.as_bytes());
        hasher.update(std::fs::read(&file).unwrap());
    }
    hasher.finalize().to_vec()
}

/// The inputs of every format, each with the flags it needs and its output's name.
fn inputs() -> Vec<(PathBuf, &'static str, Vec<String>)> {
    vec![
        (testdata("robomimic_small.hdf5"), "out.hdf5", vec![]),
        (fixture("rlds/octo_bridge_debug/bridge_dataset/1.0.0"), "out", vec![]),
        (fixture("lerobot/v21_g1"), "out", vec!["--skip-corrupt".into()]),
        (fixture("mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap"), "out.mcap", vec![]),
    ]
}

fn convert_into(input: &Path, target: &Path, flags: &[String], shell_prefix: &str) -> (i32, String) {
    let mut line = format!(
        "{shell_prefix} exec '{}' convert '{}' '{}' --quiet",
        env!("CARGO_BIN_EXE_scizor-convert"),
        input.display(),
        target.display()
    );
    for flag in flags {
        line.push_str(&format!(" '{flag}'"));
    }
    let out = Command::new("bash").args(["-c", &line]).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn a_full_disk_is_an_error_naming_the_output_and_leaves_nothing() {
    for (input, name, flags) in inputs() {
        let before = digest(&input);
        // Room for a small part of the output only.
        let disk = SmallDisk::new(96);
        let target = disk.mount.join(name);
        let (code, stderr) = convert_into(&input, &target, &flags, "");
        assert_eq!(code, 1, "{}: {stderr}", input.display());
        let last = stderr.trim_end().lines().last().unwrap_or("");
        assert!(last.starts_with("error: "), "{}: {stderr}", input.display());
        assert!(last.contains("No space left on device"), "{}: {stderr}", input.display());
        assert!(last.contains(s(&target)) || last.contains(s(&disk.mount)), "names no output: {stderr}");
        assert_eq!(listing(&disk.mount), Vec::<String>::new(), "{}: left on the full disk", input.display());
        assert_eq!(digest(&input), before, "{} changed", input.display());
    }
}

#[test]
fn past_the_file_size_limit_is_an_error_or_a_clean_stop() {
    for (input, name, flags) in inputs() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join(name);
        // SIGXFSZ ignored: the write fails with EFBIG, which must be reported.
        let (code, stderr) = convert_into(&input, &target, &flags, "trap '' XFSZ; ulimit -f 64;");
        assert_eq!(code, 1, "{}: {stderr}", input.display());
        assert!(stderr.contains("File too large"), "{}: {stderr}", input.display());
        assert_eq!(listing(dir.path()), Vec::<String>::new(), "{}: output left behind", input.display());
        // SIGXFSZ at its default kills the writer; the supervisor cleans up and says why.
        let (code, stderr) = convert_into(&input, &target, &flags, "ulimit -f 64;");
        assert_eq!(code, 1, "{}: {stderr}", input.display());
        assert!(stderr.contains("file size limit"), "{}: {stderr}", input.display());
        assert_eq!(listing(dir.path()), Vec::<String>::new(), "{}: output left behind", input.display());
    }
}
