//! A panic that escapes a format driver is a bug (a length read from a file trusted too far, an
//! index not checked), but the user holding the damaged file should get an error naming the
//! file and episode, exit 1 and no output, not a thread dump and exit 101. The hook records the
//! message and where it was raised; the episode boundary (`pipeline`) and the command as a
//! whole (`cli::main`) turn a caught panic into an ordinary error. `RUST_BACKTRACE` set keeps
//! the default report as well, for whoever debugs it.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;

/// The last panic's message and location (panics on rayon's threads resume on the caller's,
/// so a thread-local would miss them).
static LAST: Mutex<Option<String>> = Mutex::new(None);

/// Installs the recording hook, once, before any work starts.
pub fn install_hook() {
    let default = std::panic::take_hook();
    let verbose = std::env::var_os("RUST_BACKTRACE").is_some_and(|v| v != "0");
    std::panic::set_hook(Box::new(move |info| {
        let message = payload_text(info.payload());
        let place = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        *LAST.lock().unwrap_or_else(|e| e.into_inner()) = Some(format!("{message}{place}"));
        if verbose {
            default(info);
        }
    }));
}

fn payload_text(payload: &dyn std::any::Any) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

/// Runs `work`; a panic inside it comes back as `Err(description)`.
pub fn catch<T>(work: impl FnOnce() -> T) -> Result<T, String> {
    catch_unwind(AssertUnwindSafe(work)).map_err(|payload| {
        LAST.lock().unwrap_or_else(|e| e.into_inner()).take().unwrap_or_else(|| payload_text(payload.as_ref()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_caught_panic_gives_its_message_and_place() {
        install_hook();
        let caught = catch(|| -> u32 {
            let lengths: Vec<usize> = vec![];
            lengths[3] as u32
        })
        .unwrap_err();
        assert!(caught.contains("index out of bounds"), "{caught}");
        assert!(caught.contains("panic_boundary.rs"), "{caught}");
        assert_eq!(catch(|| 7).unwrap(), 7);
    }
}
