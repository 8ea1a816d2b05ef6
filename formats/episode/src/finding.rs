//! What `validate` reports: findings with a stable code, a severity, a place and a hint.
//!
//! Codes are per format (`LR…` LeRobot, `RM…` robomimic, `RL…` RLDS, `MC…` MCAP) and never
//! change meaning once published: scripts filter on them, and docs/validate.md lists every
//! one. A driver declares its codes as [`Check`] constants and builds each [`Finding`] from
//! one, so a code cannot be used with two meanings or without its hint.

use std::path::{Path, PathBuf};

/// Whether a finding makes the dataset unfit for its own format's loader.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// Readable by the format's loaders, but something a user should know (and `--strict`
    /// treats as an error): stale statistics, an unused task, a missing summary section.
    Warning,
    /// The format's invariants are broken: a loader fails or silently reads wrong data.
    Error,
}

impl std::fmt::Display for Severity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Severity::Warning => "warning",
            Severity::Error => "error",
        })
    }
}

/// One kind of finding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Check {
    pub code: &'static str,
    pub severity: Severity,
    /// One line: what the check looks at.
    pub title: &'static str,
    /// How to fix what it finds.
    pub hint: &'static str,
    /// Whether `validate --fix` repairs it (losslessly).
    pub fixable: bool,
}

impl Check {
    /// A kind of finding that breaks the format's invariants.
    pub const fn error(code: &'static str, title: &'static str, hint: &'static str) -> Check {
        Check { code, severity: Severity::Error, title, hint, fixable: false }
    }

    /// A kind of finding the format's loaders read past.
    pub const fn warning(code: &'static str, title: &'static str, hint: &'static str) -> Check {
        Check { code, severity: Severity::Warning, title, hint, fixable: false }
    }

    /// The same kind, which `validate --fix` repairs.
    pub const fn fixable(self) -> Check {
        Check { fixable: true, ..self }
    }

    /// A finding of this kind from a reader's error, placed where the error says (its file,
    /// episode and key).
    pub fn at(&self, error: crate::DriverError) -> Finding {
        let location = error.location;
        let finding = self.found(error.message).file(location.file);
        finding.maybe_episode(location.episode).maybe_key(location.key)
    }

    /// A finding of this kind; place it with the builder methods of [`Finding`].
    pub fn found(&self, message: impl Into<String>) -> Finding {
        Finding {
            code: self.code,
            severity: self.severity,
            file: None,
            episode: None,
            key: None,
            offset: None,
            message: message.into(),
            hint: self.hint,
            fixable: self.fixable,
        }
    }
}

/// One problem found by `validate`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Finding {
    pub code: &'static str,
    pub severity: Severity,
    /// The file inside the dataset the finding is about, when it is one file.
    pub file: Option<PathBuf>,
    pub episode: Option<String>,
    pub key: Option<String>,
    /// Byte offset in `file` (MCAP records, TFRecord records).
    pub offset: Option<u64>,
    pub message: String,
    pub hint: &'static str,
    pub fixable: bool,
}

impl Finding {
    pub fn file(mut self, file: impl AsRef<Path>) -> Self {
        self.file = Some(file.as_ref().to_path_buf());
        self
    }
    pub fn episode(mut self, episode: impl ToString) -> Self {
        self.episode = Some(episode.to_string());
        self
    }
    pub fn maybe_episode(mut self, episode: Option<impl ToString>) -> Self {
        self.episode = episode.map(|e| e.to_string());
        self
    }
    pub fn key(mut self, key: impl Into<String>) -> Self {
        self.key = Some(key.into());
        self
    }
    pub fn maybe_key(mut self, key: Option<impl Into<String>>) -> Self {
        self.key = key.map(Into::into);
        self
    }
    pub fn offset(mut self, offset: u64) -> Self {
        self.offset = Some(offset);
        self
    }
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

impl std::fmt::Display for Finding {
    /// `error LR011 data/chunk-000/file-000.parquet episode 3 key timestamp @ 1024: message`
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}", self.severity, self.code)?;
        if let Some(file) = &self.file {
            write!(f, " {}", file.display())?;
        }
        if let Some(ep) = &self.episode {
            write!(f, " episode {ep}")?;
        }
        if let Some(key) = &self.key {
            write!(f, " key {key}")?;
        }
        if let Some(offset) = self.offset {
            write!(f, " at byte {offset}")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// What `validate --fix` changed in the copy it wrote.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct FixReport {
    /// The codes repaired, with one line each saying what was rewritten.
    pub fixed: Vec<(String, String)>,
}

impl FixReport {
    pub fn add(&mut self, check: &Check, what: impl Into<String>) {
        self.fixed.push((check.code.to_string(), what.into()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SAMPLE: Check = Check::error("XX001", "t", "do this");

    #[test]
    fn display_names_code_place_and_message() {
        let f = SAMPLE.found("broken").file("meta/info.json").episode(3).key("timestamp").offset(12);
        assert_eq!(f.to_string(), "error XX001 meta/info.json episode 3 key timestamp at byte 12: broken");
        assert_eq!(f.hint, "do this");
        assert!(f.is_error());
        let json = serde_json::to_value(&f).unwrap();
        assert_eq!(json["severity"], "error");
        assert_eq!(json["offset"], 12);
    }
}
