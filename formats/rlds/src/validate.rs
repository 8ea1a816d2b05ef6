//! `validate` for RLDS: everything TFDS, Octo and OpenVLA would trip over, listed.

use std::path::Path;

use scizor_episode::{DriverError, OpenOptions, Source, Violation};

use crate::source::RldsSource;

fn violation(episode: Option<String>, key: Option<String>, message: impl Into<String>) -> Violation {
    Violation { episode, key, message: message.into() }
}

pub fn validate(path: &Path) -> Result<Vec<Violation>, DriverError> {
    let source = match RldsSource::open(path, &OpenOptions::default()) {
        Ok(source) => source,
        Err(e) => {
            return Ok(vec![violation(
                e.location.episode,
                e.location.key,
                format!("{}: {}", e.location.file.display(), e.message),
            )])
        }
    };
    let mut found = Vec::new();
    let folder = source.root.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned());
    if folder.as_deref() != Some(source.dataset_info.name.as_str()) {
        found.push(violation(None, Some("name".into()), format!(
            "the dataset folder is {:?} but dataset_info.json names {:?}: tfds.builder(name, data_dir) (Octo, OpenVLA) looks for <data_dir>/<name>/<version>",
            folder.unwrap_or_default(), source.dataset_info.name)));
    }
    for (split_index, split) in source.dataset_info.splits.iter().enumerate() {
        let stored: u64 = source.splits[split_index].shards.iter().flat_map(|s| &s.records).map(|r| r.len).sum();
        if let Some(declared) = split.num_bytes {
            if declared != stored {
                found.push(violation(
                    None,
                    Some(format!("splits[{}].numBytes", split.name)),
                    format!("dataset_info.json says {declared} bytes, the records hold {stored} bytes of payload"),
                ));
            }
        }
    }
    for (index, entry) in source.episodes().iter().enumerate() {
        if let Err(e) = source.read_episode(index) {
            found.push(violation(Some(entry.key.clone()), e.location.key.clone(), e.message));
        }
    }
    Ok(found)
}
