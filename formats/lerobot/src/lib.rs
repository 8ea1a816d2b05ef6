//! The LeRobot driver: dataset roots (the folder holding `meta/`) of versions v2.0, v2.1 and
//! v3.0, read into neutral episodes, written as v3.0 (default) or v2.1, with pruning inside
//! episodes that keeps every kept frame's video without re-encoding (reference §13).

pub mod data;
pub mod meta;
pub mod options;
mod sink;
mod source;
pub mod stats;
mod validate;

use std::path::Path;

use scizor_episode::{Check, Finding, FixReport};
use scizor_episode::{DatasetInfo, Driver, DriverError, FeatureEdits, OpenOptions, Probe, Sink, SinkOptions, Source};

pub use meta::{Info, Version};
pub use options::LeRobotWriteOptions;
pub use sink::{lerobot_name, LeRobotSink, IS_SAMPLE, SOURCE_END, SOURCE_EPISODE, SOURCE_START};
pub use source::{neutral_key, LeRobotSource, LANGUAGE_COLUMN};

pub struct LeRobotDriver;

impl Driver for LeRobotDriver {
    fn name(&self) -> &'static str {
        "lerobot"
    }

    fn description(&self) -> &'static str {
        "LeRobot dataset root (meta/info.json, Parquet frames, MP4 video; v2.0, v2.1, v3.0)"
    }

    fn probe(&self, path: &Path) -> Probe {
        if path.join(meta::INFO_FILE).is_file() {
            Probe::Yes
        } else {
            Probe::No
        }
    }

    fn open(&self, path: &Path) -> Result<Box<dyn Source>, DriverError> {
        self.open_with(path, &OpenOptions::default())
    }

    fn open_with(&self, path: &Path, options: &OpenOptions) -> Result<Box<dyn Source>, DriverError> {
        Ok(Box::new(LeRobotSource::open(path, options)?))
    }

    fn create(&self, path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Box<dyn Sink>, DriverError> {
        Ok(Box::new(LeRobotSink::create(path, source, options)?))
    }

    /// Leaves out episodes whose data or video file is missing.
    fn skips_corrupt(&self) -> bool {
        true
    }

    /// lerobot's own columns (`timestamp`, `frame_index`, `episode_index`, `index`,
    /// `task_index`) stay; a new name has no `/` (LeRobot names with dots), is not one of
    /// lerobot's columns nor another feature's name, and a camera's starts with
    /// `observation.image` (where lerobot's policies look for cameras).
    fn check_feature_edits(&self, info: &DatasetInfo, edits: &FeatureEdits) -> Result<(), String> {
        for key in edits.drop.iter().chain(edits.rename.iter().map(|(old, _)| old)) {
            if meta::DEFAULT_FEATURES.iter().any(|d| key == d || neutral_key(d) == *key) {
                return Err(format!("{key}: lerobot writes and requires it; it cannot be dropped or renamed"));
            }
        }
        let native = meta::Info::read(&info.path).map_err(|e| e.to_string())?;
        let mut names: Vec<String> = meta::DEFAULT_FEATURES.iter().map(|d| d.to_string()).collect();
        for f in native.features.iter().filter(|f| !f.is_default()) {
            names.extend(edits.output_name(&neutral_key(&f.name), &f.name));
        }
        for (old, new) in &edits.rename {
            let camera = native.features.iter().any(|f| neutral_key(&f.name) == *old && (f.is_video() || f.is_image()));
            if new.is_empty() || new.contains('/') || new.chars().any(char::is_whitespace) {
                return Err(format!("{old} -> {new}: a LeRobot feature name has no '/' or spaces (levels are dots)"));
            }
            if camera && !new.starts_with("observation.image") {
                return Err(format!("{old} -> {new}: a LeRobot camera is named observation.images.<name>"));
            }
        }
        if let Some(name) = scizor_episode::first_clash(names) {
            return Err(format!("{name}: two features would have this name"));
        }
        Ok(())
    }

    fn validate(&self, path: &Path) -> Result<Vec<Finding>, DriverError> {
        validate::validate(path)
    }

    fn checks(&self) -> &'static [Check] {
        validate::CHECKS
    }

    /// Rewrites info.json's totals and stats.json's numeric entries from the data.
    fn fix(&self, path: &Path, output: &Path) -> Result<FixReport, DriverError> {
        validate::fix(path, output)
    }
}
