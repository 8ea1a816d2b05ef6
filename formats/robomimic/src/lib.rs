//! The robomimic HDF5 driver: robomimic, robosuite, LIBERO, MimicGen and SCIZOR-scored files
//! (`/data/demo_<i>` groups, `/mask` filter keys), read and written through libhdf5.
//!
//! Fidelity first: every dataset, group and attribute travels in its stored datatype with
//! its chunking and filters, including ones this driver does not know.

mod chunks;
mod h5;
mod layout;
mod neutral;
mod rows;
mod sink;
mod source;
mod validate;

use std::io::Read;
use std::path::Path;

use scizor_episode::{Check, Finding, FixReport};
use scizor_episode::{DatasetInfo, Driver, DriverError, FeatureEdit, FeatureEdits, Probe, Sink, SinkOptions, Source};

pub use layout::{
    control_frequency, demo_number, must_be_per_step, PER_CHUNK_NAMES, PER_EPISODE_NAMES, REMOVAL_REASON, SAMPLE_MASK,
};
pub use neutral::{robomimic_key, robomimic_name, NeutralSink};
pub use sink::RobomimicSink;
pub use source::RobomimicSource;

/// The HDF5 signature; libhdf5 also looks for it after a user block at 512, 1024, 2048, ...
const HDF5_SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

pub struct RobomimicDriver;

impl Driver for RobomimicDriver {
    fn name(&self) -> &'static str {
        "robomimic"
    }

    /// `actions` stays; a renamed dataset stays in its group (`obs/x` -> `obs/y`, which also
    /// renames `next_obs/x`), with a name of letters, digits and underscores, on no other
    /// feature's name.
    fn check_feature_edits(&self, info: &DatasetInfo, edits: &FeatureEdits) -> Result<(), String> {
        const REQUIRED: [&str; 1] = ["actions"];
        for key in edits.drop.iter().chain(edits.rename.iter().map(|(old, _)| old)) {
            if REQUIRED.contains(&key.as_str()) {
                return Err(format!(
                    "{key}: robomimic requires it (a demo's actions); it cannot be dropped or renamed"
                ));
            }
        }
        let names: Vec<String> = info
            .features
            .iter()
            .filter_map(|f| {
                let obs_pair = f.key.strip_prefix("next_obs/").map(|leaf| format!("obs/{leaf}"));
                match obs_pair {
                    Some(obs) if edits.of(&f.key) == FeatureEdit::Keep && edits.of(&obs) != FeatureEdit::Keep => {
                        edits.output_name(&obs, &obs).map(|n| format!("next_obs/{}", n.trim_start_matches("obs/")))
                    }
                    _ => edits.output_name(&f.key, &f.key),
                }
            })
            .collect();
        for (old, new) in &edits.rename {
            let parent = |k: &str| k.rsplit_once('/').map(|(p, _)| p.to_string()).unwrap_or_default();
            let leaf = new.rsplit('/').next().unwrap_or(new);
            if parent(old) != parent(new) {
                let group = parent(old);
                let group = if group.is_empty() { "the demo".to_string() } else { format!("{group}/") };
                return Err(format!("{old} -> {new}: a robomimic dataset keeps its group ({group})"));
            }
            if leaf.is_empty() || !leaf.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                return Err(format!("{old} -> {new}: a robomimic name is letters, digits and underscores"));
            }
        }
        if let Some(name) = scizor_episode::first_clash(names) {
            return Err(format!("{name}: two features would have this name"));
        }
        Ok(())
    }

    fn description(&self) -> &'static str {
        "robomimic-layout HDF5 (robomimic, robosuite, LIBERO, MimicGen; .hdf5 / .h5)"
    }

    fn probe(&self, path: &Path) -> Probe {
        if path.is_file() {
            return if has_hdf5_signature(path) { Probe::Yes } else { Probe::No };
        }
        match path.extension().and_then(|e| e.to_str()) {
            Some("hdf5" | "h5" | "he5") => Probe::Maybe,
            _ => Probe::No,
        }
    }

    fn open(&self, path: &Path) -> Result<Box<dyn Source>, DriverError> {
        Ok(Box::new(RobomimicSource::open(path)?))
    }

    fn create(&self, path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Box<dyn Sink>, DriverError> {
        // A robomimic source is copied natively (stored bytes); any other goes through the
        // neutral model.
        if source.as_any().is::<RobomimicSource>() {
            Ok(Box::new(RobomimicSink::create(path, source, options)?))
        } else {
            Ok(Box::new(NeutralSink::create(path, source, options)?))
        }
    }

    fn validate(&self, path: &Path) -> Result<Vec<Finding>, DriverError> {
        validate::validate(path)
    }

    fn checks(&self) -> &'static [Check] {
        validate::CHECKS
    }

    /// Rewrites num_samples and total from the data.
    fn fix(&self, path: &Path, output: &Path) -> Result<FixReport, DriverError> {
        validate::fix(path, output)
    }
}

fn has_hdf5_signature(path: &Path) -> bool {
    let Ok(mut file) = std::fs::File::open(path) else { return false };
    let mut head = vec![0u8; 8];
    let mut offset = 0u64;
    while offset <= 1 << 20 {
        use std::io::Seek;
        if file.seek(std::io::SeekFrom::Start(offset)).is_err() || file.read_exact(&mut head).is_err() {
            return false;
        }
        if head == HDF5_SIGNATURE {
            return true;
        }
        offset = if offset == 0 { 512 } else { offset * 2 };
    }
    false
}
