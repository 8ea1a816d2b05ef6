//! Crash-safe runs even when native code dies. libhdf5 and FFmpeg can abort the process on
//! hostile input ("double free or corruption", a segfault), and no Rust code runs after that in
//! the process that aborted. So every command runs in a child process of its own binary; the
//! parent only waits. When the child dies by a signal, the parent removes the temporary outputs
//! the child had reported, says which input (and episode) was being read and exits 1.
//!
//! The child reports through a small status file the parent names (`SCIZOR_SUPERVISOR_STATUS`):
//! the input, the format, the episode being read and the temporary outputs, rewritten whole at
//! each change (a few hundred bytes, once per episode). The child dies with its parent
//! (`PR_SET_PDEATHSIG`), so a parent killed outright leaves no orphan writing on. Signals sent to
//! the parent (`timeout`, Slurm's `scancel`) are passed on to the child, which cleans up as it
//! always does. `SCIZOR_IN_PROCESS=1` runs the command in one process (under a debugger, say).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;

use signal_hook::consts::{SIGHUP, SIGINT, SIGQUIT, SIGTERM};

/// The status file's path, set by the parent for its child.
const STATUS_ENV: &str = "SCIZOR_SUPERVISOR_STATUS";
/// The parent's pid, so a child whose parent died before `PR_SET_PDEATHSIG` took hold stops.
const PARENT_ENV: &str = "SCIZOR_SUPERVISOR_PID";
/// Run in one process, without a supervisor.
const IN_PROCESS_ENV: &str = "SCIZOR_IN_PROCESS";

/// What the child reports.
#[derive(Default)]
struct Status {
    file: Option<PathBuf>,
    input: Option<PathBuf>,
    format: Option<String>,
    episode: Option<String>,
    temps: Vec<PathBuf>,
}

static STATUS: Mutex<Status> =
    Mutex::new(Status { file: None, input: None, format: None, episode: None, temps: Vec::new() });

fn update(change: impl FnOnce(&mut Status)) {
    let mut status = STATUS.lock().unwrap_or_else(|e| e.into_inner());
    change(&mut status);
    // In one process (`SCIZOR_IN_PROCESS`) the status serves only `panic_message`.
    let Some(file) = status.file.clone() else { return };
    let mut text = String::new();
    let line = |text: &mut String, key: &str, value: &str| {
        // One record per line; a newline inside a path or key would split it, so it is escaped.
        text.push_str(key);
        text.push('\t');
        text.push_str(&value.replace('\\', "\\\\").replace('\n', "\\n"));
        text.push('\n');
    };
    if let Some(input) = &status.input {
        line(&mut text, "input", &input.to_string_lossy());
    }
    if let Some(format) = &status.format {
        line(&mut text, "format", format);
    }
    if let Some(episode) = &status.episode {
        line(&mut text, "episode", episode);
    }
    for temp in &status.temps {
        line(&mut text, "temp", &temp.to_string_lossy());
    }
    // Best effort: without the file the parent can still remove the temporary outputs by name.
    let _ = std::fs::write(&file, text);
}

/// The child is reading `input`, a dataset of `format`.
pub fn reading_input(input: &Path, format: &str) {
    update(|s| {
        s.input = Some(input.to_path_buf());
        s.format = Some(format.to_string());
        s.episode = None;
    });
}

/// The child is reading (or writing from) episode `key`.
pub fn reading_episode(key: &str) {
    update(|s| s.episode = Some(key.to_string()));
}

/// A temporary output exists: the parent removes it if the child dies.
pub fn temp_created(temp: &Path) {
    update(|s| s.temps.push(temp.to_path_buf()));
}

/// A temporary output was renamed into place or removed.
pub fn temp_gone(temp: &Path) {
    update(|s| s.temps.retain(|t| t != temp));
}

/// Runs `work` under a supervisor process, or runs it here when this is the supervised child
/// (or `SCIZOR_IN_PROCESS` is set, or no child can be started).
pub fn run(work: impl FnOnce() -> ExitCode) -> ExitCode {
    if let Some(status) = std::env::var_os(STATUS_ENV) {
        become_child(PathBuf::from(status));
        return work();
    }
    if std::env::var_os(IN_PROCESS_ENV).is_some() {
        return work();
    }
    match supervise() {
        Ok(code) => code,
        Err(_) => work(),
    }
}

fn become_child(status: PathBuf) {
    let parent: Option<u32> = std::env::var(PARENT_ENV).ok().and_then(|p| p.parse().ok());
    // What this process starts (a Python helper, say) is not supervised by this parent.
    std::env::remove_var(STATUS_ENV);
    std::env::remove_var(PARENT_ENV);
    // SAFETY: prctl(PR_SET_PDEATHSIG) only sets this process's own death signal.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong);
    }
    if parent.is_some_and(|p| p != std::os::unix::process::parent_id()) {
        // The parent died before the death signal was armed.
        std::process::exit(1);
    }
    STATUS.lock().unwrap_or_else(|e| e.into_inner()).file = Some(status);
}

fn supervise() -> std::io::Result<ExitCode> {
    let exe = std::env::current_exe()?;
    let status = tempfile::Builder::new().prefix("scizor-status-").tempfile()?;
    // Signals meant for the command reach the child; the parent outlives it to clean up.
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP, SIGQUIT])?;
    let mut child = std::process::Command::new(exe)
        .args(std::env::args_os().skip(1))
        .env(STATUS_ENV, status.path())
        .env(PARENT_ENV, std::process::id().to_string())
        .spawn()?;
    let child_pid = child.id() as libc::pid_t;
    let handle = signals.handle();
    let forwarder = std::thread::spawn(move || {
        for signal in signals.forever() {
            // SAFETY: kill() sends a signal to our own child, which is not reaped until the
            // main thread's wait() returns (and this thread is stopped right after).
            unsafe {
                libc::kill(child_pid, signal);
            }
        }
    });
    let exit = child.wait()?;
    handle.close();
    let _ = forwarder.join();
    use std::os::unix::process::ExitStatusExt;
    if let Some(code) = exit.code() {
        return Ok(ExitCode::from(code.clamp(0, 255) as u8));
    }
    let signal = exit.signal().unwrap_or(0);
    let report = read_status(status.path());
    // Looked at before the outputs go: a full disk or the size limit shows in them.
    let write_failure = report.temps.iter().find_map(|temp| write_failure(temp, signal));
    for temp in report.temps.iter().rev() {
        crate::output::discard(temp);
    }
    if [SIGINT, SIGTERM, SIGHUP, SIGQUIT, libc::SIGPIPE].contains(&signal) {
        // Stopped as asked (or its reader went away: `info --json | head`), before its own
        // handler ran: exit as a shell reports a signal.
        return Ok(ExitCode::from((128 + signal) as u8));
    }
    match write_failure {
        Some(message) => eprintln!("error: {message}; nothing was written"),
        None => eprintln!("error: {}", death_message(&report, signal)),
    }
    Ok(ExitCode::FAILURE)
}

/// Why writing `temp` failed, when the cause is outside the input: the disk holding it is full,
/// or a file in it reached the file size limit (`ulimit -f`). libhdf5 crashes on some failed
/// writes instead of returning the error, so the parent finds the cause itself.
fn write_failure(temp: &Path, signal: i32) -> Option<String> {
    let target = crate::output::target_of(temp);
    let folder = temp.parent()?;
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the limit into the struct it is given.
    let have_limit = unsafe { libc::getrlimit(libc::RLIMIT_FSIZE, &mut limit) } == 0;
    if have_limit && limit.rlim_cur != libc::RLIM_INFINITY {
        // A failed write leaves the file short of the limit by up to one write (the chunk
        // engine writes blocks of up to 32 MB).
        let at_limit =
            crate::output::file_sizes(temp).into_iter().max().unwrap_or(0).saturating_add(64 << 20) >= limit.rlim_cur;
        if at_limit || signal == libc::SIGXFSZ {
            return Some(format!(
                "{}: File too large: the output reached the file size limit (`ulimit -f` {} KiB)",
                target.display(),
                limit.rlim_cur / 1024
            ));
        }
    }
    let path = std::ffi::CString::new(folder.as_os_str().as_encoded_bytes()).ok()?;
    // SAFETY: statvfs fills the zeroed struct for a NUL-terminated path.
    let mut stats: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(path.as_ptr(), &mut stats) } == 0 {
        let free = stats.f_bavail as u64 * stats.f_frsize as u64;
        if free < 1 << 20 {
            return Some(format!(
                "{}: No space left on device: the disk holding it is full ({} KiB free), and the writer crashed on the failed write",
                target.display(),
                free / 1024
            ));
        }
    }
    None
}

/// A panic that no episode boundary caught, told with what was being read.
pub fn panic_message(message: &str) -> String {
    let status = STATUS.lock().unwrap_or_else(|e| e.into_inner());
    let input = status.input.as_ref().map(|i| format!("{}: ", i.display())).unwrap_or_default();
    let episode = status.episode.as_ref().map(|e| format!("episode {e}: ")).unwrap_or_default();
    format!(
        "{input}{episode}internal error ({message}); the input may be damaged, and this is a bug in scizor-convert: please report it"
    )
}

fn read_status(path: &Path) -> Status {
    let mut status = Status::default();
    let text = std::fs::read_to_string(path).unwrap_or_default();
    for line in text.lines() {
        let Some((key, value)) = line.split_once('\t') else { continue };
        let value = value.replace("\\n", "\n").replace("\\\\", "\\");
        match key {
            "input" => status.input = Some(PathBuf::from(value)),
            "format" => status.format = Some(value),
            "episode" => status.episode = Some(value),
            "temp" => status.temps.push(PathBuf::from(value)),
            _ => {}
        }
    }
    status
}

/// "FILE: the HDF5 library aborted while reading episode E (the file is likely corrupt);
/// nothing was written".
fn death_message(status: &Status, signal: i32) -> String {
    let how = match signal {
        libc::SIGABRT => "aborted".to_string(),
        libc::SIGSEGV => "crashed (segmentation fault)".to_string(),
        libc::SIGBUS => "crashed (bus error: a mapped file shrank or the disk failed)".to_string(),
        libc::SIGFPE => "crashed (arithmetic fault)".to_string(),
        libc::SIGILL => "crashed (illegal instruction)".to_string(),
        libc::SIGKILL => "was killed (SIGKILL: out of memory, or killed by hand)".to_string(),
        libc::SIGXFSZ => "stopped at the file size limit (SIGXFSZ, see `ulimit -f`)".to_string(),
        other => format!("was killed by signal {other}"),
    };
    let library = match status.format.as_deref() {
        Some("robomimic") => "the HDF5 library",
        Some("lerobot") => "a native library (FFmpeg, Parquet)",
        Some(_) => "a native library",
        None => "the work process",
    };
    let episode = status.episode.as_ref().map(|e| format!(" while reading episode {e}")).unwrap_or_default();
    let likely = if matches!(signal, libc::SIGABRT | libc::SIGSEGV | libc::SIGBUS | libc::SIGFPE | libc::SIGILL) {
        " (the file is likely corrupt)"
    } else {
        ""
    };
    match &status.input {
        Some(input) => format!("{}: {library} {how}{episode}{likely}; nothing was written", input.display()),
        None => format!("{library} {how}{likely}; nothing was written"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_file_round_trips_odd_paths() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("status");
        {
            let mut s = STATUS.lock().unwrap();
            s.file = Some(file.clone());
        }
        reading_input(Path::new("/data/a\nb\\c.hdf5"), "robomimic");
        reading_episode("demo_7");
        temp_created(Path::new("/out/.x.scizor-tmp-1"));
        temp_created(Path::new("/out/.y.scizor-tmp-1"));
        temp_gone(Path::new("/out/.x.scizor-tmp-1"));
        STATUS.lock().unwrap().file = None;
        let read = read_status(&file);
        assert_eq!(read.input.as_deref(), Some(Path::new("/data/a\nb\\c.hdf5")));
        assert_eq!(read.episode.as_deref(), Some("demo_7"));
        // Other tests of this binary may have reported their own temporary outputs meanwhile.
        let ours: Vec<&PathBuf> = read.temps.iter().filter(|t| t.starts_with("/out")).collect();
        assert_eq!(ours, vec![&PathBuf::from("/out/.y.scizor-tmp-1")]);
        let message = death_message(&read, libc::SIGABRT);
        assert!(message.contains("the HDF5 library aborted while reading episode demo_7 (the file is likely corrupt)"));
        assert!(message.ends_with("nothing was written"), "{message}");
    }
}
