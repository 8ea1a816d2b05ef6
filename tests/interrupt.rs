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

/// Starts the slow conversion and waits (at most 60 s) until its temporary output exists and
/// the work is under way.
fn start_slow_convert(dir: &Path) -> std::process::Child {
    let input = fixture(SLOW_INPUT);
    let out = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_scizor-convert"))
        .args(["convert", s(&input), s(&out), "--to", "rlds", "--skip-corrupt", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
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
    child
}

/// Waits (at most 30 s) for `child` to exit; its exit code and stderr.
fn exit_of(mut child: std::process::Child) -> (i32, String) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut stderr = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut stderr).unwrap();
            let code = status.code().unwrap_or_else(|| panic!("killed by the signal instead of exiting: {status:?}"));
            return (code, stderr);
        }
        assert!(Instant::now() < deadline, "the interrupted conversion did not exit within 30 s");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Starts the slow conversion, sends `signal` once it is under way, and returns the exit code.
fn interrupted_convert(dir: &Path, signal: libc::c_int) -> i32 {
    let child = start_slow_convert(dir);
    // SAFETY: the pid is our own child's, which has not been reaped yet.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, signal) }, 0);
    exit_of(child).0
}

/// The work process the command's supervisor started (the command's only child).
fn work_process(supervisor: u32) -> libc::pid_t {
    let children = std::fs::read_to_string(format!("/proc/{supervisor}/task/{supervisor}/children")).unwrap();
    let pids: Vec<libc::pid_t> = children.split_whitespace().map(|p| p.parse().unwrap()).collect();
    assert_eq!(pids.len(), 1, "the supervisor should have one work process, has {pids:?}");
    pids[0]
}

#[test]
fn native_code_dying_mid_write_leaves_nothing_and_a_clear_error() {
    // What libhdf5's "double free or corruption" or a segfault in a decoder does to the
    // process that reads: the signal, delivered to the work process as the library would raise it.
    // (Not SIGSEGV sent by kill: Rust's stack-overflow handler returns from a SIGSEGV that no
    // instruction raised, and the process runs on; a real fault faults again and dies.)
    for (signal, said) in [(libc::SIGABRT, "aborted"), (libc::SIGILL, "illegal instruction")] {
        let dir = tempfile::tempdir().unwrap();
        let child = start_slow_convert(dir.path());
        let worker = work_process(child.id());
        // SAFETY: signalling the work process of our own child, which is running.
        assert_eq!(unsafe { libc::kill(worker, signal) }, 0);
        let (code, stderr) = exit_of(child);
        assert_eq!(code, 1, "{stderr}");
        let input = fixture(SLOW_INPUT);
        assert!(stderr.contains(&format!("error: {}: ", input.display())), "{stderr}");
        assert!(stderr.contains(said) && stderr.contains("while reading episode "), "{stderr}");
        assert!(stderr.trim_end().ends_with("nothing was written"), "{stderr}");
        assert_eq!(listing(dir.path()), Vec::<String>::new(), "the dead work process's output was left behind");
    }
}

#[test]
fn a_supervisor_killed_outright_takes_its_work_process_and_output_with_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = start_slow_convert(dir.path());
    let worker = work_process(child.id());
    child.kill().unwrap();
    child.wait().unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    // Running, or dead but not yet reaped by whoever inherited it (a zombie holds nothing).
    let running = |pid: libc::pid_t| {
        std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|stat| stat.rsplit_once(") ").is_some_and(|(_, rest)| !rest.starts_with('Z')))
    };
    while running(worker) {
        assert!(Instant::now() < deadline, "the work process outlived its supervisor by 30 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(listing(dir.path()), Vec::<String>::new(), "the orphaned work left its output behind");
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
