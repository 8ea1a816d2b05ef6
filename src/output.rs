//! Outputs appear atomically: everything is written beside the target under a temporary
//! name and renamed at the end, so an interrupted or failed run never leaves a
//! complete-looking output, and an input is never overwritten. A run stopped by a signal
//! removes its temporary output and exits 128 + signal; one killed outright leaves it, and the
//! next run writing the same target removes it once its process is gone.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, Once};

use crate::error::Error;
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// The marker between a target's name and the writing process's id in a temporary output's
/// name: `.OUT.scizor-tmp-PID`.
pub(crate) const TEMP_MARKER: &str = ".scizor-tmp-";

/// The temporary outputs of the running command, innermost last (`oxe` writes each dataset's
/// temporary folder inside its own), for the signal thread: an interrupted run (Ctrl-C,
/// SIGTERM, SIGHUP) removes them before it exits, so nothing is left behind.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
static SIGNAL_THREAD: Once = Once::new();

/// Starts, once per process, the thread that turns SIGINT / SIGTERM / SIGHUP into "remove the
/// temporary outputs, exit 128 + signal" (130, 143, 129, as shells report a signal).
///
/// signal-hook's handler only writes to a pipe; the removal runs on an ordinary thread, where
/// removing a whole folder is allowed (a signal handler may only make async-signal-safe calls,
/// and `unlink` alone left a folder output behind).
fn start_signal_thread() {
    SIGNAL_THREAD.call_once(|| {
        let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
            return; // Without the thread a signal ends the process as before; drop still cleans up on errors.
        };
        std::thread::spawn(move || {
            if let Some(signal) = signals.forever().next() {
                let pending = std::mem::take(&mut *PENDING.lock().unwrap_or_else(|e| e.into_inner()));
                for temp in pending.iter().rev() {
                    discard(temp);
                }
                std::process::exit(128 + signal);
            }
        });
    });
}

fn watch(temp: &Path) {
    start_signal_thread();
    PENDING.lock().unwrap_or_else(|e| e.into_inner()).push(temp.to_path_buf());
    crate::supervise::temp_created(temp);
}

fn unwatch(temp: &Path) {
    PENDING.lock().unwrap_or_else(|e| e.into_inner()).retain(|p| p != temp);
    crate::supervise::temp_gone(temp);
}

/// Removes a temporary output that other threads may still be writing into: it is first
/// renamed away, so files those threads create by path afterwards fail instead of
/// repopulating the folder being removed.
pub(crate) fn discard(temp: &Path) {
    let mut doomed = temp.as_os_str().to_owned();
    doomed.push(".removing");
    let doomed = PathBuf::from(doomed);
    let target = if std::fs::rename(temp, &doomed).is_ok() { doomed.as_path() } else { temp };
    remove_path(target);
}

/// Whether process `pid` still exists (`kill(pid, 0)`: sends nothing, only checks).
fn process_alive(pid: libc::pid_t) -> bool {
    // SAFETY: signal 0 performs only the existence and permission checks; no signal is sent.
    let result = unsafe { libc::kill(pid, 0) };
    result == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Removes what an earlier run writing `name` in `dir` left behind when it was killed outright
/// (SIGKILL, a power cut): `.NAME.scizor-tmp-PID...` of a process that no longer exists. A live
/// process's temporary output is never touched, whoever it belongs to.
fn remove_stale_temps(dir: &Path, name: &str) {
    let prefix = format!(".{name}{TEMP_MARKER}");
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let file_name = entry.file_name();
        let Some(rest) = file_name.to_str().and_then(|n| n.strip_prefix(&prefix)) else { continue };
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        let Ok(pid) = digits.parse::<libc::pid_t>() else { continue };
        if pid > 0 && pid as u32 != std::process::id() && !process_alive(pid) {
            remove_path(&entry.path());
        }
    }
}

/// The target a temporary output stands for, the inverse of the naming in `prepare`: `DIR/.NAME.scizor-tmp-PID` is `DIR/NAME`.
pub(crate) fn target_of(temp: &Path) -> PathBuf {
    let name = temp.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let name = name.strip_prefix('.').unwrap_or(&name);
    let name = name.split(TEMP_MARKER).next().unwrap_or(name);
    temp.with_file_name(name)
}

/// An output being written under a temporary name; removed on drop unless committed.
#[derive(Debug)]
pub struct PendingOutput {
    target: PathBuf,
    temp: PathBuf,
    committed: bool,
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

impl PendingOutput {
    /// Checks the target against the inputs and reserves a temporary name beside it.
    pub fn prepare(target: &Path, inputs: &[&Path], force: bool) -> Result<Self, Error> {
        let shown = target.display().to_string();
        if inputs.iter().any(|i| same_file(i, target)) {
            return Err(Error::IsInput(shown));
        }
        if target.exists() && !force {
            return Err(Error::Exists(shown));
        }
        let parent = match target.parent() {
            Some(p) if p.as_os_str().is_empty() => Path::new("."),
            Some(p) => p,
            None => Path::new("."),
        };
        if !parent.is_dir() {
            return Err(Error::NoParent(shown));
        }
        let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "output".into());
        remove_stale_temps(parent, &name);
        let temp = parent.join(format!(".{name}{TEMP_MARKER}{}", std::process::id()));
        remove_path(&temp);
        watch(&temp);
        Ok(Self { target: target.to_path_buf(), temp, committed: false })
    }

    /// Where the driver writes.
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }

    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Moves the finished output into place, once every byte of it is on disk: a full disk or
    /// a failing device shows up as this command's error (fsync reports what a buffered write
    /// could not), never as a complete-looking output that lacks its data.
    pub fn commit(mut self) -> Result<PathBuf, Error> {
        sync_tree(&self.temp).map_err(|e| Error::Io {
            path: self.target.display().to_string(),
            message: format!("cannot write the output to disk: {e}"),
        })?;
        if self.target.is_dir() {
            std::fs::remove_dir_all(&self.target).map_err(|e| self.io_error(e))?;
        }
        std::fs::rename(&self.temp, &self.target).map_err(|e| self.io_error(e))?;
        unwatch(&self.temp);
        // The rename itself lives in the folder's entry list.
        if let Some(parent) = self.target.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::File::open(parent).and_then(|d| d.sync_all()).map_err(|e| self.io_error(e))?;
        }
        self.committed = true;
        Ok(self.target.clone())
    }

    fn io_error(&self, e: std::io::Error) -> Error {
        Error::Io {
            path: self.target.display().to_string(),
            message: format!("cannot move the output into place: {e}"),
        }
    }
}

/// fsync of every file and folder under `path` (a file alone, or a folder output).
fn sync_tree(path: &Path) -> std::io::Result<()> {
    let meta = std::fs::symlink_metadata(path)?;
    if meta.is_dir() {
        for entry in std::fs::read_dir(path)? {
            sync_tree(&entry?.path())?;
        }
    } else if !meta.is_file() {
        return Ok(()); // A link (LeRobot's reused videos may be hard links; a symlink has no data here).
    }
    std::fs::File::open(path)?.sync_all()
}

fn remove_path(path: &Path) {
    if path.is_dir() {
        let _ = std::fs::remove_dir_all(path);
    } else {
        let _ = std::fs::remove_file(path);
    }
}

impl Drop for PendingOutput {
    fn drop(&mut self) {
        if !self.committed {
            unwatch(&self.temp);
            remove_path(&self.temp);
        }
    }
}

/// Total size of a file or folder, for byte counts in summaries.
pub fn size_on_disk(path: &Path) -> u64 {
    file_sizes(path).iter().sum()
}

/// The size of each file in a file or folder output.
pub(crate) fn file_sizes(path: &Path) -> Vec<u64> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => vec![m.len()],
        Ok(m) if m.is_dir() => std::fs::read_dir(path)
            .map(|entries| entries.flatten().flat_map(|e| file_sizes(&e.path())).collect())
            .unwrap_or_default(),
        _ => vec![],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_the_input_and_existing_targets() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.hdf5");
        std::fs::write(&input, b"x").unwrap();
        assert!(matches!(PendingOutput::prepare(&input, &[&input], true), Err(Error::IsInput(_))));
        let other = dir.path().join("out.hdf5");
        std::fs::write(&other, b"y").unwrap();
        assert!(matches!(PendingOutput::prepare(&other, &[&input], false), Err(Error::Exists(_))));
        assert!(PendingOutput::prepare(&other, &[&input], true).is_ok());
    }

    #[test]
    fn uncommitted_outputs_leave_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.hdf5");
        let pending = PendingOutput::prepare(&target, &[], false).unwrap();
        std::fs::write(pending.temp_path(), b"partial").unwrap();
        let temp = pending.temp_path().to_path_buf();
        drop(pending);
        assert!(!temp.exists() && !target.exists());
        let pending = PendingOutput::prepare(&target, &[], false).unwrap();
        std::fs::write(pending.temp_path(), b"done").unwrap();
        pending.commit().unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"done");
    }

    #[test]
    fn stale_temps_of_dead_processes_go_live_ones_stay() {
        let dir = tempfile::tempdir().unwrap();
        // A process that has exited: its id is free (reuse within the test is not a concern
        // for the live check below, which uses this process's parent).
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let live = std::os::unix::process::parent_id();
        let stale = dir.path().join(format!(".out{TEMP_MARKER}{dead}"));
        let stale_removing = dir.path().join(format!(".out{TEMP_MARKER}{dead}.removing"));
        let running = dir.path().join(format!(".out{TEMP_MARKER}{live}"));
        let other_target = dir.path().join(format!(".other{TEMP_MARKER}{dead}"));
        for path in [&stale, &stale_removing, &running, &other_target] {
            std::fs::create_dir(path).unwrap();
            std::fs::write(path.join("part"), b"x").unwrap();
        }
        let target = dir.path().join("out");
        let pending = PendingOutput::prepare(&target, &[], false).unwrap();
        assert!(!stale.exists() && !stale_removing.exists());
        assert!(running.join("part").exists(), "a live process's temporary output was removed");
        assert!(other_target.exists(), "another target's temporary output was removed");
        drop(pending);
    }
}
