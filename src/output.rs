//! Outputs appear atomically: everything is written beside the target under a temporary
//! name and renamed at the end, so an interrupted or failed run never leaves a
//! complete-looking output, and an input is never overwritten.

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicPtr, Ordering};
use std::sync::Once;

/// The temporary output of the running command, for the signal handler: an interrupted run
/// (Ctrl-C, SIGTERM) removes it before exiting, so nothing is left behind.
static PENDING_TEMP: AtomicPtr<libc::c_char> = AtomicPtr::new(std::ptr::null_mut());
static HANDLERS: Once = Once::new();

extern "C" fn remove_pending_and_exit(signal: libc::c_int) {
    let path = PENDING_TEMP.swap(std::ptr::null_mut(), Ordering::SeqCst);
    // unlink and _exit are async-signal-safe; the path stays allocated for the process's life.
    unsafe {
        if !path.is_null() {
            libc::unlink(path);
        }
        libc::_exit(128 + signal);
    }
}

fn watch(temp: &Path) {
    HANDLERS.call_once(|| {
        let handler = remove_pending_and_exit as extern "C" fn(libc::c_int) as *const () as libc::sighandler_t;
        for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
            unsafe { libc::signal(signal, handler) };
        }
    });
    if let Ok(c) = CString::new(temp.as_os_str().as_bytes()) {
        let old = PENDING_TEMP.swap(c.into_raw(), Ordering::SeqCst);
        if !old.is_null() {
            drop(unsafe { CString::from_raw(old) });
        }
    }
}

fn unwatch() {
    let old = PENDING_TEMP.swap(std::ptr::null_mut(), Ordering::SeqCst);
    if !old.is_null() {
        drop(unsafe { CString::from_raw(old) });
    }
}

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{0}: the output is the input; write to another path")]
    IsInput(String),
    #[error("{0}: already exists; pass --force to replace it")]
    Exists(String),
    #[error("{0}: the output's folder does not exist")]
    NoParent(String),
    #[error("{path}: {message}")]
    Io { path: String, message: String },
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
    pub fn prepare(target: &Path, inputs: &[&Path], force: bool) -> Result<Self, OutputError> {
        let shown = target.display().to_string();
        if inputs.iter().any(|i| same_file(i, target)) {
            return Err(OutputError::IsInput(shown));
        }
        if target.exists() && !force {
            return Err(OutputError::Exists(shown));
        }
        let parent = match target.parent() {
            Some(p) if p.as_os_str().is_empty() => Path::new("."),
            Some(p) => p,
            None => Path::new("."),
        };
        if !parent.is_dir() {
            return Err(OutputError::NoParent(shown));
        }
        let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "output".into());
        let temp = parent.join(format!(".{name}.scizor-tmp-{}", std::process::id()));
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

    /// Moves the finished output into place.
    pub fn commit(mut self) -> Result<PathBuf, OutputError> {
        if self.target.is_dir() {
            std::fs::remove_dir_all(&self.target).map_err(|e| self.io_error(e))?;
        }
        std::fs::rename(&self.temp, &self.target).map_err(|e| self.io_error(e))?;
        unwatch();
        self.committed = true;
        Ok(self.target.clone())
    }

    fn io_error(&self, e: std::io::Error) -> OutputError {
        OutputError::Io {
            path: self.target.display().to_string(),
            message: format!("cannot move the output into place: {e}"),
        }
    }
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
            unwatch();
            remove_path(&self.temp);
        }
    }
}

/// Total size of a file or folder, for byte counts in summaries.
pub fn size_on_disk(path: &Path) -> u64 {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => m.len(),
        Ok(m) if m.is_dir() => {
            std::fs::read_dir(path).map(|entries| entries.flatten().map(|e| size_on_disk(&e.path())).sum()).unwrap_or(0)
        }
        _ => 0,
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
        assert!(matches!(PendingOutput::prepare(&input, &[&input], true), Err(OutputError::IsInput(_))));
        let other = dir.path().join("out.hdf5");
        std::fs::write(&other, b"y").unwrap();
        assert!(matches!(PendingOutput::prepare(&other, &[&input], false), Err(OutputError::Exists(_))));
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
}
