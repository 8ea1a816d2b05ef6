//! `validate` for RLDS: everything TFDS, Octo and OpenVLA would trip over, each finding with a
//! code of [`CHECKS`]. The TFRecord framing and dataset_info.json's counts are checked from
//! the shard files directly (so one bad shard does not hide the others), then every episode
//! is decoded against features.json. `validate --fix` rewrites dataset_info.json's shard
//! lengths and byte counts from the records.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use scizor_episode::{Check, DriverError, Finding, FixReport, OpenOptions, Source};

use crate::dataset_info::{shard_file_name, DatasetInfoFile};
use crate::features::FeatureTree;
use crate::source::{resolve_version_dir, RldsSource, DATASET_INFO_FILE, FEATURES_FILE};
use crate::tfrecord::{self, RecordSpan};
use crate::RldsError;

pub const DATASET_INFO: Check = Check::error(
    "RL001",
    "dataset_info.json is readable and names, versions and splits the dataset",
    "TFDS cannot build the dataset without it; regenerate it with the builder that wrote the shards",
);
pub const FEATURES: Check = Check::error(
    "RL002",
    "features.json describes an RLDS episode dataset",
    "regenerate features.json with the builder that wrote the shards",
);
pub const FOLDER_NAME: Check = Check::warning(
    "RL003",
    "the dataset folder is named after dataset_info.json's name",
    "tfds.builder(name, data_dir) (Octo, OpenVLA) looks for <data_dir>/<name>/<version>: rename the folder",
);
pub const SHARD_MISSING: Check = Check::error(
    "RL010",
    "every shard dataset_info.json lists exists",
    "shard files are named from filepathTemplate; restore the missing file (a partial download?)",
);
pub const FRAMING: Check = Check::error(
    "RL011",
    "every shard is a sequence of whole TFRecord records with good length CRCs",
    "the shard is truncated or damaged; download it again",
);
pub const SHARD_LENGTHS: Check = Check::error(
    "RL012",
    "each shard holds the record count shardLengths says",
    "TFDS reads shardLengths to plan its reads; `validate --fix` rewrites them from the records",
)
.fixable();
pub const NUM_BYTES: Check = Check::warning(
    "RL013",
    "numBytes is the split's payload size",
    "`validate --fix` rewrites numBytes from the records",
)
.fixable();
pub const PAYLOAD_CRC: Check = Check::error(
    "RL014",
    "every record's payload CRC matches",
    "the record is damaged (TFDS raises DataLossError); download the shard again or convert with --skip-corrupt",
);
pub const EPISODE: Check = Check::error(
    "RL020",
    "every record decodes as a tf.Example matching features.json",
    "the record does not hold what features.json declares; regenerate the shard or features.json",
);
pub const UNDECLARED: Check = Check::warning(
    "RL021",
    "records hold only features declared in features.json",
    "TFDS ignores undeclared keys, so their data is invisible to loaders; declare them in features.json",
);
pub const DECLARED_MISSING: Check = Check::error(
    "RL022",
    "every feature of features.json is in every record",
    "tf.io.parse_example fails on a missing declared feature; regenerate the record or drop the declaration",
);

/// Every code RLDS's validate reports.
pub static CHECKS: &[Check] = &[
    DATASET_INFO,
    FEATURES,
    FOLDER_NAME,
    SHARD_MISSING,
    FRAMING,
    SHARD_LENGTHS,
    NUM_BYTES,
    PAYLOAD_CRC,
    EPISODE,
    UNDECLARED,
    DECLARED_MISSING,
];

/// One shard as found on disk.
struct ShardScan {
    path: PathBuf,
    /// `None` when missing or its framing is broken (reported).
    records: Option<Vec<RecordSpan>>,
}

/// The counts the records give, per split (None where a shard could not be scanned).
struct Counted {
    info: DatasetInfoFile,
    /// Per split, per shard: records and payload bytes.
    shards: Vec<Vec<Option<(u64, u64)>>>,
}

pub fn validate(path: &Path) -> Result<Vec<Finding>, DriverError> {
    Ok(inspect(path)?.0)
}

fn inspect(path: &Path) -> Result<(Vec<Finding>, Option<Counted>), DriverError> {
    let root = resolve_version_dir(path)?;
    let mut found = Vec::new();
    let info_path = root.join(DATASET_INFO_FILE);
    let info =
        match std::fs::read_to_string(&info_path).map_err(|e| e.to_string()).and_then(|t| DatasetInfoFile::parse(&t)) {
            Ok(info) => info,
            Err(message) => return Ok((vec![DATASET_INFO.found(message).file(&info_path)], None)),
        };
    let features_path = root.join(FEATURES_FILE);
    let features = match std::fs::read_to_string(&features_path)
        .map_err(|e| e.to_string())
        .and_then(|t| FeatureTree::parse(&t).map_err(|e| e.to_string()))
    {
        Ok(f) => Some(f),
        Err(message) => {
            found.push(FEATURES.found(message).file(&features_path));
            None
        }
    };
    let folder = root.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned());
    if folder.as_deref() != Some(info.name.as_str()) {
        found.push(
            FOLDER_NAME
                .found(format!(
                    "the dataset folder is {:?} but dataset_info.json names {:?}",
                    folder.unwrap_or_default(),
                    info.name
                ))
                .file(&root),
        );
    }
    let mut counted = Vec::new();
    let mut framing_ok = true;
    for split in &info.splits {
        let count = split.shard_lengths.len();
        let mut per_shard = Vec::new();
        let mut split_bytes = Some(0u64);
        for (index, &declared) in split.shard_lengths.iter().enumerate() {
            let name = shard_file_name(&split.template, &info.name, &split.name, &info.file_format, index, count);
            let scan = scan_shard(&root.join(&name), &mut found);
            let Some(records) = &scan.records else {
                framing_ok = false;
                per_shard.push(None);
                split_bytes = None;
                continue;
            };
            let bytes: u64 = records.iter().map(|r| r.len).sum();
            if records.len() as u64 != declared {
                found.push(
                    SHARD_LENGTHS
                        .found(format!(
                    "holds {} records, dataset_info.json's shardLengths says {declared} (split {}, shard {index})",
                    records.len(), split.name
                ))
                        .file(&scan.path)
                        .key(format!("splits[{}].shardLengths[{index}]", split.name)),
                );
                framing_ok = false;
            }
            split_bytes = split_bytes.map(|b| b + bytes);
            per_shard.push(Some((records.len() as u64, bytes)));
        }
        if let (Some(declared), Some(stored)) = (split.num_bytes, split_bytes) {
            if declared != stored {
                found.push(
                    NUM_BYTES
                        .found(format!(
                            "dataset_info.json says {declared} bytes, the records hold {stored} bytes of payload"
                        ))
                        .file(&info_path)
                        .key(format!("splits[{}].numBytes", split.name)),
                );
            }
        }
        counted.push(per_shard);
    }
    // Episodes are decoded only through sound framing: RldsSource refuses a shard whose
    // record count disagrees, and that is already reported above.
    if framing_ok {
        if let Some(features) = &features {
            check_episodes(path, features, &mut found);
        }
    }
    Ok((found, Some(Counted { info, shards: counted })))
}

/// Lists a shard's records and checks every payload CRC.
fn scan_shard(path: &Path, found: &mut Vec<Finding>) -> ShardScan {
    let missing = |found: &mut Vec<Finding>, e: std::io::Error| {
        found.push(SHARD_MISSING.found(format!("cannot open the shard: {e}")).file(path));
        ShardScan { path: path.to_path_buf(), records: None }
    };
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) => return missing(found, e),
    };
    // SAFETY: read-only map of a shard that is only read; a concurrent writer truncating
    // it is outside what any TFRecord reader can defend against.
    let map = match unsafe { memmap2::Mmap::map(&file) } {
        Ok(m) => m,
        Err(e) => return missing(found, e),
    };
    let records = match tfrecord::scan(&map) {
        Ok(r) => r,
        Err(e) => {
            let offset = match &e {
                RldsError::Truncated { offset, .. } | RldsError::LengthCrc { offset, .. } => Some(*offset),
                _ => None,
            };
            let mut finding = FRAMING.found(e.to_string()).file(path);
            finding.offset = offset;
            found.push(finding);
            return ShardScan { path: path.to_path_buf(), records: None };
        }
    };
    for (index, span) in records.iter().enumerate() {
        if let Err(e) = tfrecord::payload(&map, index, *span) {
            found.push(
                PAYLOAD_CRC
                    .found(e.to_string())
                    .file(path)
                    .episode(format!("{}__{index}", file_name(path)))
                    .offset(span.offset),
            );
        }
    }
    ShardScan { path: path.to_path_buf(), records: Some(records) }
}

fn file_name(path: &Path) -> String {
    path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}

/// Decodes every episode and compares its keys with features.json's.
fn check_episodes(path: &Path, features: &FeatureTree, found: &mut Vec<Finding>) {
    let source = match RldsSource::open(path, &OpenOptions { skip_corrupt: true, ..Default::default() }) {
        Ok(source) => source,
        Err(e) => {
            found.push(EPISODE.at(e));
            return;
        }
    };
    // A skipped record whose payload CRC failed is already reported (RL014).
    let crc_failed: BTreeSet<&str> =
        found.iter().filter(|f| f.code == PAYLOAD_CRC.code).filter_map(|f| f.episode.as_deref()).collect();
    let undecodable: Vec<Finding> = source
        .skipped()
        .iter()
        .filter(|s| !crc_failed.contains(s.key.as_str()))
        .map(|s| EPISODE.found(s.reason.clone()).episode(&s.key))
        .collect();
    found.extend(undecodable);
    let declared: BTreeSet<&str> = features.leaves.iter().map(|l| l.key.as_str()).collect();
    let mut undeclared: BTreeSet<String> = BTreeSet::new();
    // Per declared key missing from records: how many records lack it, and the first.
    let mut missing: std::collections::BTreeMap<&str, (usize, String)> = Default::default();
    let episodes = source.episodes();
    for (index, entry) in episodes.iter().enumerate() {
        let Ok(example) = source.example(index) else { continue };
        let keys: BTreeSet<&str> = example.entries().iter().map(|e| e.key.as_str()).collect();
        let absent: Vec<&str> = declared.iter().filter(|k| !keys.contains(*k)).copied().collect();
        for key in &absent {
            missing.entry(key).or_insert((0, entry.key.clone())).0 += 1;
        }
        undeclared.extend(keys.difference(&declared).map(|k| k.to_string()));
        if absent.is_empty() {
            if let Err(e) = source.read_episode(index) {
                found.push(
                    EPISODE.found(e.message).file(&e.location.file).episode(&entry.key).maybe_key(e.location.key),
                );
            }
        }
    }
    let features_file = source.root.join(FEATURES_FILE);
    for (key, (count, first)) in missing {
        found.push(
            DECLARED_MISSING
                .found(format!("declared in features.json, absent from {count} of {} records", episodes.len()))
                .file(&features_file)
                .episode(first)
                .key(key),
        );
    }
    for key in undeclared {
        found.push(
            UNDECLARED.found("stored in records but not declared in features.json").file(&features_file).key(key),
        );
    }
}

/// Copies the dataset folder to `output` and rewrites there dataset_info.json's shardLengths
/// and numBytes from the records; shards and features.json are copied byte for byte.
pub fn fix(path: &Path, output: &Path) -> Result<FixReport, DriverError> {
    let root = resolve_version_dir(path)?;
    let (found, counted) = inspect(path)?;
    let Some(Counted { mut info, shards }) = counted else {
        return Err(DriverError::new(root.join(DATASET_INFO_FILE), "unreadable, so there is nothing to fix from"));
    };
    if let Some(broken) = found.iter().find(|f| f.code == FRAMING.code || f.code == SHARD_MISSING.code) {
        return Err(DriverError::new(
            broken.file.clone().unwrap_or(root.clone()),
            format!("cannot be fixed losslessly: {}", broken.message),
        ));
    }
    std::fs::create_dir_all(output).map_err(|e| DriverError::new(output, format!("cannot create: {e}")))?;
    let entries = std::fs::read_dir(&root).map_err(|e| DriverError::new(&root, format!("cannot list: {e}")))?;
    for entry in entries.flatten() {
        let to = output.join(entry.file_name());
        if entry.path().is_file() {
            std::fs::copy(entry.path(), &to).map_err(|e| DriverError::new(&to, format!("cannot copy: {e}")))?;
        }
    }
    let mut report = FixReport::default();
    for (split, per_shard) in info.splits.iter_mut().zip(&shards) {
        let lengths: Vec<u64> = per_shard.iter().map(|s| s.map_or(0, |(n, _)| n)).collect();
        if lengths != split.shard_lengths {
            report.add(
                &SHARD_LENGTHS,
                format!("split {}: shardLengths {:?} -> {lengths:?}", split.name, split.shard_lengths),
            );
            split.shard_lengths = lengths;
        }
        let bytes: u64 = per_shard.iter().map(|s| s.map_or(0, |(_, b)| b)).sum();
        if split.num_bytes.is_some_and(|n| n != bytes) {
            report
                .add(&NUM_BYTES, format!("split {}: numBytes {} -> {bytes}", split.name, split.num_bytes.unwrap_or(0)));
            split.num_bytes = Some(bytes);
        }
    }
    if !report.fixed.is_empty() {
        let target = output.join(DATASET_INFO_FILE);
        std::fs::write(&target, info.to_json_text())
            .map_err(|e| DriverError::new(&target, format!("cannot write: {e}")))?;
    }
    Ok(report)
}
