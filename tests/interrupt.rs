//! Outputs appear atomically even when a run is stopped: on SIGINT / SIGTERM the command
//! removes its temporary output and exits 130 / 143; a temporary output left by a process that
//! was killed outright is removed by the next run writing the same target.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{cli, fixture, listing, s};

/// A conversion that runs for seconds: the AV1 camera of the LeRobot fixture decoded and
/// written as PNG frames into an RLDS folder.
const SLOW_INPUT: &str = "lerobot/v21_g1";

fn temp_entries(dir: &Path) -> Vec<String> {
    listing(dir).into_iter().filter(|n| n.contains(".scizor-tmp-")).collect()
}

/// Starts the slow conversion, waits (at most 60 s) until its temporary output exists, sends
/// `signal`, and returns the exit code.
fn interrupted_convert(dir: &Path, signal: libc::c_int) -> i32 {
    let input = fixture(SLOW_INPUT);
    let out = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_scizor-convert"))
        .args(["convert", s(&input), s(&out), "--to", "rlds", "--skip-corrupt", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    // The folder appears before the first episode is written; wait a little into the work so
    // the signal lands while files are being written inside it.
    while temp_entries(dir).is_empty() {
        assert!(started.elapsed() < Duration::from_secs(60), "no temporary output appeared within 60 s");
        assert!(child.try_wait().unwrap().is_none(), "the conversion ended before it could be interrupted");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(child.try_wait().unwrap().is_none(), "the conversion ended before it could be interrupted");
    // SAFETY: the pid is our own child's, which has not been reaped yet.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, signal) }, 0);
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status.code().unwrap_or_else(|| panic!("killed by the signal instead of exiting: {status:?}"));
        }
        assert!(Instant::now() < deadline, "the interrupted conversion did not exit within 30 s");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn sigint_removes_the_temporary_folder_and_exits_130() {
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(interrupted_convert(dir.path(), libc::SIGINT), 130);
    assert_eq!(listing(dir.path()), Vec::<String>::new(), "the interrupted run left files behind");
}

#[test]
fn sigterm_removes_the_temporary_folder_and_exits_143() {
    let dir = tempfile::tempdir().unwrap();
    assert_eq!(interrupted_convert(dir.path(), libc::SIGTERM), 143);
    assert_eq!(listing(dir.path()), Vec::<String>::new(), "the interrupted run left files behind");
}

#[test]
fn a_dead_processs_temporary_output_is_removed_a_live_ones_kept() {
    let dir = tempfile::tempdir().unwrap();
    let mut gone = Command::new("true").spawn().unwrap();
    let dead_pid = gone.id();
    gone.wait().unwrap();
    let stale = dir.path().join(format!(".out.hdf5.scizor-tmp-{dead_pid}"));
    std::fs::create_dir(&stale).unwrap();
    std::fs::write(stale.join("partial"), b"half").unwrap();
    // This test process is alive: its temporary output must survive.
    let live = dir.path().join(format!(".out.hdf5.scizor-tmp-{}", std::process::id()));
    std::fs::create_dir(&live).unwrap();
    let input = common::testdata("robomimic_small.hdf5");
    cli(&["convert", s(&input), s(&dir.path().join("out.hdf5")), "--quiet"]).ok();
    assert!(!stale.exists(), "the dead process's temporary output is still there");
    assert!(live.exists(), "a live process's temporary output was removed");
    assert!(dir.path().join("out.hdf5").is_file());
}
