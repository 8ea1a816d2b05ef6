//! The error every driver returns: what went wrong and exactly where.

use std::fmt;
use std::path::{Path, PathBuf};

/// File, episode and key of a problem, so a user can find it with the format's own tools.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Location {
    pub file: PathBuf,
    pub episode: Option<String>,
    pub key: Option<String>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(ep) = &self.episode {
            write!(f, ": episode {ep}")?;
        }
        if let Some(key) = &self.key {
            write!(f, ": key {key}")?;
        }
        Ok(())
    }
}

/// A driver error: a location plus the driver's own description of the problem.
#[derive(Debug)]
pub struct DriverError {
    pub location: Location,
    pub message: String,
    pub source: Option<Box<dyn std::error::Error + Send + Sync>>,
}

impl DriverError {
    pub fn new(file: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self {
            location: Location { file: file.as_ref().to_path_buf(), ..Default::default() },
            message: message.into(),
            source: None,
        }
    }

    pub fn episode(mut self, episode: impl Into<String>) -> Self {
        self.location.episode = Some(episode.into());
        self
    }

    pub fn key(mut self, key: impl Into<String>) -> Self {
        self.location.key = Some(key.into());
        self
    }

    pub fn caused_by(mut self, cause: impl std::error::Error + Send + Sync + 'static) -> Self {
        self.source = Some(Box::new(cause));
        self
    }
}

impl fmt::Display for DriverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.location, self.message)?;
        if let Some(cause) = &self.source {
            write!(f, " ({cause})")?;
        }
        Ok(())
    }
}

impl std::error::Error for DriverError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        self.source.as_deref().map(|e| e as _)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_names_file_episode_and_key() {
        let err = DriverError::new("in.hdf5", "expected 10 rows, found 9").episode("demo_3").key("obs/agentview_image");
        assert_eq!(err.to_string(), "in.hdf5: episode demo_3: key obs/agentview_image: expected 10 rows, found 9");
    }
}
