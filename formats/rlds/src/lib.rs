//! The RLDS driver: TFDS dataset directories (`<root>/<name>/<version>/` with features.json,
//! dataset_info.json and TFRecord shards of one `tf.train.Example` per episode), as written by
//! TFDS and read by Octo and OpenVLA. No TensorFlow: the record framing, the Example messages
//! and the feature specs are implemented here from their definitions.

pub mod dataset_info;
pub mod error;
pub mod example;
pub mod features;
pub mod options;
pub mod oxe;
pub mod reference_scores;
mod sink;
mod source;
pub mod tfrecord;
mod validate;

use std::path::Path;

use scizor_episode::{Check, Finding, FixReport};
use scizor_episode::{DatasetInfo, Driver, DriverError, FeatureEdits, OpenOptions, Probe, Sink, SinkOptions, Source};

pub use error::RldsError;
pub use options::RldsWriteOptions;
pub use sink::{
    rlds_step_name, RldsSink, DEFAULT_SHARD_BYTES, IS_SAMPLE, RUN_SETTINGS_FILE, SOURCE_END, SOURCE_ID, SOURCE_START,
};
pub use source::{resolve_version_dir, EpisodeLocation, RldsSource, DATASET_INFO_FILE, FEATURES_FILE, UNIFIED_ACTION};

pub struct RldsDriver;

impl Driver for RldsDriver {
    fn name(&self) -> &'static str {
        "rlds"
    }

    fn description(&self) -> &'static str {
        "RLDS / TFDS dataset folder (<name>/<version>/ with features.json and TFRecord shards; Open-X-Embodiment)"
    }

    fn probe(&self, path: &Path) -> Probe {
        if !path.is_dir() {
            return Probe::No;
        }
        let looks_like_version =
            |dir: &Path| dir.join(FEATURES_FILE).is_file() || dir.join(DATASET_INFO_FILE).is_file();
        let holds_versions = |dir: &Path| source::version_dirs(dir).iter().any(|d| looks_like_version(d));
        if looks_like_version(path) || holds_versions(path) || source::single_dataset_dir(path).is_some() {
            Probe::Yes
        } else {
            Probe::No
        }
    }

    fn open(&self, path: &Path) -> Result<Box<dyn Source>, DriverError> {
        self.open_with(path, &OpenOptions::default())
    }

    fn open_with(&self, path: &Path, options: &OpenOptions) -> Result<Box<dyn Source>, DriverError> {
        Ok(Box::new(RldsSource::open(path, options)?))
    }

    fn create(&self, path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Box<dyn Sink>, DriverError> {
        Ok(Box::new(RldsSink::create(path, source, options)?))
    }

    /// Leaves out episodes whose record has a bad CRC or does not parse.
    fn skips_corrupt(&self) -> bool {
        true
    }

    /// RLDS's step flags (`is_first`, `is_last`, `is_terminal`) stay; a renamed step feature
    /// stays in its dict (`observation/x` -> `observation/y`) with a TFDS name (lower-case
    /// letters, digits, `_`), on no other feature's name.
    fn check_feature_edits(&self, info: &DatasetInfo, edits: &FeatureEdits) -> Result<(), String> {
        const REQUIRED: [&str; 3] = ["is_first", "is_last", "is_terminal"];
        for key in edits.drop.iter().chain(edits.rename.iter().map(|(old, _)| old)) {
            if REQUIRED.contains(&key.as_str()) {
                return Err(format!("{key}: RLDS requires it (every step's flags); it cannot be dropped or renamed"));
            }
        }
        for (old, new) in &edits.rename {
            let parent = |k: &str| k.rsplit_once('/').map(|(p, _)| p.to_string()).unwrap_or_default();
            let leaf = new.rsplit('/').next().unwrap_or(new);
            if parent(old) != parent(new) {
                return Err(format!("{old} -> {new}: an RLDS step feature keeps its dict ({}/)", parent(old)));
            }
            if leaf.is_empty() || !leaf.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_') {
                return Err(format!("{old} -> {new}: a TFDS feature name is lower-case letters, digits and _"));
            }
        }
        let names: Vec<String> = info.features.iter().filter_map(|f| edits.output_name(&f.key, &f.key)).collect();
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

    /// Rewrites dataset_info.json's shard lengths and byte counts from the records.
    fn fix(&self, path: &Path, output: &Path) -> Result<FixReport, DriverError> {
        validate::fix(path, output)
    }
}
