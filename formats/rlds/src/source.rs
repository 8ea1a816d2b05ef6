//! Reading a TFDS dataset directory: the version folder, its two JSON files, the shards of
//! every split (memory-mapped), and episodes decoded into the neutral model on demand.

use std::any::Any;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bytes::Bytes;
use prost::Message;
use scizor_episode::{
    ActionConvention, ActionInfo, AttrValue, Column, DType, DatasetInfo, DriverError, Episode, EpisodeEntry,
    EpisodeScores, FeatureInfo, FeatureKind, FeatureRoles, NumericColumn, OpenOptions, Provenance, SkippedEpisode,
    Source,
};

use crate::dataset_info::{is_valid_version, shard_file_name, DatasetInfoFile};
use crate::error::RldsError;
use crate::example::{count_elements, Example, Kind};
use crate::features::{Encoding, FeatureTree, Leaf, LeafKind, TfType, STEPS};
use crate::oxe::{self, OxeProfile};
use crate::reference_scores::{self, ReferenceScores};
use crate::tfrecord::{self, RecordSpan};

pub const FEATURES_FILE: &str = "features.json";
pub const DATASET_INFO_FILE: &str = "dataset_info.json";
/// The 7-DoF delta end-effector action formed by the dataset's OXE profile: a column
/// `read_columns` can compute, never stored.
pub const UNIFIED_ACTION: &str = "scizor/eef_action_7dof";

/// One shard file, mapped, with its records listed.
pub struct Shard {
    pub path: PathBuf,
    pub file_name: String,
    pub(crate) bytes: Bytes,
    map: Arc<memmap2::Mmap>,
    pub records: Vec<RecordSpan>,
}

pub struct Split {
    pub name: String,
    pub shards: Vec<Shard>,
}

/// Where episode `i` of the flat list lives.
#[derive(Clone, Copy, Debug)]
pub struct EpisodeLocation {
    pub split: usize,
    pub shard: usize,
    pub record: usize,
}

pub struct RldsSource {
    pub root: PathBuf,
    /// The OXE profile of this dataset's name, when there is one.
    pub profile: Option<&'static OxeProfile>,
    pub features: FeatureTree,
    /// features.json as stored, copied byte for byte by an unchanged rewrite.
    pub features_text: String,
    pub dataset_info: DatasetInfoFile,
    pub splits: Vec<Split>,
    pub locations: Vec<EpisodeLocation>,
    /// SCIZOR's OXE suboptimality files found in the name folder (score_dir = data_dir).
    reference: Option<ReferenceScores>,
    entries: Vec<EpisodeEntry>,
    skipped: Vec<SkippedEpisode>,
    info: DatasetInfo,
}

impl Shard {
    /// Returns a record's whole pages to the kernel. They are file-backed and read-only, so a
    /// later read faults the same bytes back in; without this every page a pass touched would
    /// stay in the process's resident set until the shard is closed.
    pub(crate) fn release(&self, span: RecordSpan) {
        const PAGE: usize = 4096;
        let start = (span.offset as usize).next_multiple_of(PAGE);
        let end = (span.end() as usize) / PAGE * PAGE;
        if end > start {
            // SAFETY: DONTNEED on a read-only file mapping drops only cached pages of it;
            // nothing was written through the mapping, so nothing is lost.
            let _ = unsafe { self.map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start, end - start) };
        }
    }
}

/// Owner of a mapped shard for `Bytes::from_owner`: payload slices share the mapping
/// instead of copying images out of it.
struct MappedShard(Arc<memmap2::Mmap>);

impl AsRef<[u8]> for MappedShard {
    fn as_ref(&self) -> &[u8] {
        &self.0
    }
}

/// The version folder a path names: itself when it holds features.json, else its newest
/// version subfolder that does (TFDS's rule), else an error that says what is missing.
pub fn resolve_version_dir(path: &Path) -> Result<PathBuf, DriverError> {
    if path.join(FEATURES_FILE).is_file() {
        return Ok(path.to_path_buf());
    }
    if path.join(DATASET_INFO_FILE).is_file() {
        return Err(DriverError::new(
            path.join(FEATURES_FILE),
            "features.json is missing: it says how to decode every feature (TFDS cannot restore \
             such a dataset either; it was likely generated with TFDS <= 3.2.1)",
        ));
    }
    let mut versions: Vec<(Vec<u64>, PathBuf)> = std::fs::read_dir(path)
        .map_err(|e| DriverError::new(path, format!("cannot list: {e}")))?
        .filter_map(Result::ok)
        .filter_map(|entry| {
            let name = entry.file_name().to_string_lossy().into_owned();
            let dir = entry.path();
            (is_valid_version(&name) && dir.join(FEATURES_FILE).is_file())
                .then(|| (name.split('.').map(|p| p.parse().unwrap_or(0)).collect(), dir))
        })
        .collect();
    versions.sort();
    if versions.is_empty() {
        // What scizor-convert writes: OUT/<name>/<version>, OUT holding one dataset.
        if let Some(dataset) = single_dataset_dir(path) {
            return resolve_version_dir(&dataset);
        }
        // A version folder with dataset_info.json but no features.json: say what is missing.
        if let Some(dir) = version_dirs(path).into_iter().find(|d| d.join(DATASET_INFO_FILE).is_file()) {
            return resolve_version_dir(&dir);
        }
    }
    versions.pop().map(|(_, dir)| dir).ok_or_else(|| {
        DriverError::new(path, "not a TFDS dataset: no features.json here and no version folder (x.y.z) holding one")
    })
}

/// The one dataset folder (`<name>` with version folders) inside `path`, when it holds exactly
/// one: the output root `convert OUT --to rlds` writes (OUT/<name>/<version>).
pub(crate) fn single_dataset_dir(path: &Path) -> Option<PathBuf> {
    let entries = std::fs::read_dir(path).ok()?;
    let found: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|d| d.is_dir() && version_dirs(d).iter().any(|v| v.join(FEATURES_FILE).is_file()))
        .collect();
    match found.as_slice() {
        [one] => Some(one.clone()),
        _ => None,
    }
}

/// Subfolders named like versions (x.y.z).
pub(crate) fn version_dirs(path: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(path) else { return Vec::new() };
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .filter(|e| is_valid_version(&e.file_name().to_string_lossy()) && e.path().is_dir())
        .map(|e| e.path())
        .collect();
    dirs.sort();
    dirs
}

fn read_text(path: &Path) -> Result<String, DriverError> {
    std::fs::read_to_string(path).map_err(|e| DriverError::new(path, format!("cannot read: {e}")))
}

impl RldsSource {
    pub fn open(path: &Path, options: &OpenOptions) -> Result<Self, DriverError> {
        let root = resolve_version_dir(path)?;
        let info_path = root.join(DATASET_INFO_FILE);
        let dataset_info =
            DatasetInfoFile::parse(&read_text(&info_path)?).map_err(|m| DriverError::new(&info_path, m))?;
        let features_path = root.join(FEATURES_FILE);
        let features_text = read_text(&features_path)?;
        let features = FeatureTree::parse(&features_text).map_err(|e| match e {
            RldsError::Spec { path, message } => DriverError::new(&features_path, message).key(path),
            other => DriverError::new(&features_path, other.to_string()),
        })?;
        let length_leaf = features
            .length_key()
            .ok_or_else(|| {
                DriverError::new(&features_path, "no fixed-shape step feature to count steps by").key("steps")
            })?
            .clone();

        let mut splits = Vec::new();
        let mut locations = Vec::new();
        let mut entries = Vec::new();
        let mut skipped = Vec::new();
        for (split_index, split) in dataset_info.splits.iter().enumerate() {
            let count = split.shard_lengths.len();
            let mut shards = Vec::new();
            for (shard_index, &expected) in split.shard_lengths.iter().enumerate() {
                let file_name = shard_file_name(
                    &split.template,
                    &dataset_info.name,
                    &split.name,
                    &dataset_info.file_format,
                    shard_index,
                    count,
                );
                let shard_path = root.join(&file_name);
                let shard = map_shard(&shard_path, file_name, &info_path, &dataset_info.name)?;
                if shard.records.len() as u64 != expected {
                    return Err(DriverError::new(
                        &shard_path,
                        format!(
                            "holds {} records but dataset_info.json shardLengths says {expected} for split {} shard {shard_index}",
                            shard.records.len(),
                            split.name
                        ),
                    ));
                }
                for (record, span) in shard.records.iter().enumerate() {
                    let key = format!("{}__{record}", shard.file_name);
                    let counted = episode_length(&shard, record, *span, &length_leaf, options.skip_corrupt);
                    shard.release(*span);
                    match counted {
                        Ok(len) => {
                            locations.push(EpisodeLocation { split: split_index, shard: shard_index, record });
                            entries.push(EpisodeEntry { key, len });
                        }
                        Err(e) if options.skip_corrupt => skipped.push(SkippedEpisode { key, reason: e.message }),
                        Err(e) => return Err(e.episode(key)),
                    }
                }
                shards.push(shard);
            }
            splits.push(Split { name: split.name.clone(), shards });
        }

        let profile = oxe::profile(&dataset_info.name);
        let (fps, fps_source) = match profile.and_then(|p| p.control_hz) {
            Some(hz) => (Some(hz), format!("OXE profile {} (SCIZOR's control-frequency table)", dataset_info.name)),
            None => (None, "unknown: RLDS stores no control frequency and no OXE profile names this dataset".into()),
        };
        let action = match profile {
            Some(p) if p.can_unify() => {
                Some(ActionInfo { key: UNIFIED_ACTION.into(), convention: ActionConvention::DeltaEef })
            }
            _ => features
                .leaf("steps/action")
                .filter(|l| matches!(&l.kind, LeafKind::Tensor { shape, .. } if shape == &[Some(7)]))
                .map(|_| ActionInfo { key: "action".into(), convention: ActionConvention::DeltaEef }),
        };
        let described = describe(&features);
        // RLDS's parts: the first camera under `observation/`, and `observation/state`; without
        // it, a dataset converted from robomimic keeps robomimic's parts.
        let camera = FeatureRoles::first_camera_under(&described, "observation/");
        let roles = match FeatureRoles::numeric(&described, "observation/state") {
            Some(state) => FeatureRoles { camera, state: vec![state], gripper: None },
            None => FeatureRoles::robosuite(&described, "observation/")
                .unwrap_or(FeatureRoles { camera, ..Default::default() }),
        };
        let info = DatasetInfo {
            format: "rlds".into(),
            path: root.clone(),
            name: dataset_info.name.clone(),
            fps,
            fps_source,
            features: described,
            attributes: vec![
                ("version".into(), AttrValue::Text(dataset_info.version.clone())),
                ("file_format".into(), AttrValue::Text(dataset_info.file_format.clone())),
            ],
            subsets: splits
                .iter()
                .enumerate()
                .map(|(i, s)| (s.name.clone(), locations.iter().filter(|l| l.split == i).count()))
                .collect(),
            size_bytes: splits.iter().flat_map(|s| &s.shards).map(|s| s.bytes.len() as u64).sum(),
            action,
            topics: Vec::new(),
            roles,
        };
        let reference = match root.parent() {
            Some(name_dir) => reference_scores::read(name_dir)?,
            None => None,
        };
        Ok(RldsSource {
            reference,
            profile,
            root,
            features,
            features_text,
            dataset_info,
            splits,
            locations,
            entries,
            skipped,
            info,
        })
    }

    fn location(&self, index: usize) -> Result<(EpisodeLocation, &Shard), DriverError> {
        let loc =
            *self.locations.get(index).ok_or_else(|| DriverError::new(&self.root, format!("no episode {index}")))?;
        Ok((loc, &self.splits[loc.split].shards[loc.shard]))
    }

    pub fn split_name(&self, index: usize) -> &str {
        &self.splits[self.locations[index].split].name
    }

    /// The stored payload of an episode, its CRC checked.
    pub fn payload(&self, index: usize) -> Result<Bytes, DriverError> {
        let (loc, shard) = self.location(index)?;
        let span = shard.records[loc.record];
        tfrecord::payload(&shard.bytes, loc.record, span)
            .map_err(|e| DriverError::new(&shard.path, e.to_string()).episode(self.entries[index].key.clone()))?;
        let start = span.payload_start() as usize;
        Ok(shard.bytes.slice(start..start + span.len as usize))
    }

    /// The decoded Example of an episode; image bytes share the mapped shard.
    pub fn example(&self, index: usize) -> Result<Example, DriverError> {
        let payload = self.payload(index)?;
        Example::decode(payload).map_err(|e| self.episode_error(index, format!("not a tf.train.Example: {e}")))
    }

    fn episode_error(&self, index: usize, message: impl Into<String>) -> DriverError {
        let (_, shard) = self.location(index).expect("index checked by the caller");
        DriverError::new(&shard.path, message).episode(self.entries[index].key.clone())
    }

    /// Decodes one episode, keeping only step features `keep` accepts.
    /// `with_derived` adds the computed columns (the unified action) `keep` asks for: only
    /// when named, so a whole-episode read stays what is stored.
    fn decode(&self, index: usize, keep: &dyn Fn(&str) -> bool, with_derived: bool) -> Result<Episode, DriverError> {
        let example = self.example(index)?;
        let entry = &self.entries[index];
        let by_key: HashMap<&str, &Kind> =
            example.entries().iter().filter_map(|e| e.kind().map(|k| (e.key.as_str(), k))).collect();
        let len = entry.len;
        let mut episode = Episode {
            key: entry.key.clone(),
            len,
            provenance: Provenance {
                source_file: self.location(index)?.1.path.clone(),
                source_key: entry.key.clone(),
                source_start: 0,
                source_end: len,
            },
            fps: self.info.fps,
            ..Default::default()
        };
        for leaf in &self.features.leaves {
            if leaf.extra_sequences > 0 || (leaf.per_step && !keep(leaf.name())) {
                continue; // Ragged features live only in RLDS-to-RLDS copies.
            }
            let fail = |m: String| self.episode_error(index, m).key(leaf.key.clone());
            let Some(kind) = by_key.get(leaf.key.as_str()) else {
                if leaf.per_step && len > 0 {
                    return Err(fail("declared in features.json but missing from the record".into()));
                }
                continue;
            };
            let rows = if leaf.per_step { len } else { 1 };
            let column = decode_leaf(leaf, kind, rows).map_err(fail)?;
            if leaf.per_step {
                episode.steps.insert(leaf.name().to_string(), column);
            } else {
                match column {
                    Column::Numeric(c) => {
                        episode.values.insert(leaf.key.clone(), c);
                    }
                    Column::Text(mut t) if t.len() == 1 => {
                        episode.attributes.insert(leaf.key.clone(), AttrValue::Text(t.remove(0)));
                    }
                    Column::Text(t) => {
                        episode.attributes.insert(leaf.key.clone(), AttrValue::TextArray(t));
                    }
                    _ => {}
                }
            }
        }
        if with_derived && keep(UNIFIED_ACTION) {
            let unified = self.unified_action(index, &by_key, len)?;
            episode.steps.insert(UNIFIED_ACTION.into(), Column::Numeric(unified));
        }
        Ok(episode)
    }

    /// The profile's 7-DoF action for a whole episode (binarising and relabelling look at
    /// neighbouring steps, so it is formed before any slicing).
    pub(crate) fn unified_action(
        &self,
        index: usize,
        by_key: &HashMap<&str, &Kind>,
        len: usize,
    ) -> Result<NumericColumn, DriverError> {
        let profile = self
            .profile
            .filter(|p| p.can_unify())
            .ok_or_else(|| self.episode_error(index, "no OXE profile forms a 7-DoF action for this dataset"))?;
        let column = |key: &str| -> Option<oxe::Column> {
            let full = format!("{STEPS}/{key}");
            let leaf = self.features.leaf(&full)?;
            match decode_leaf(leaf, by_key.get(full.as_str())?, len).ok()? {
                Column::Numeric(c) => Some((c.to_f64(), c.step_shape.iter().product::<usize>().max(1))),
                _ => None,
            }
        };
        let values = profile.eef_action(len, &column).map_err(|e| self.episode_error(index, e.to_string()))?;
        Ok(NumericColumn::from_f64(vec![oxe::EEF_WIDTH], &values))
    }

    /// [`Self::unified_action`] from an already decoded Example.
    pub(crate) fn unified_action_of(&self, index: usize, example: &Example) -> Result<NumericColumn, DriverError> {
        let by_key: HashMap<&str, &Kind> =
            example.entries().iter().filter_map(|e| e.kind().map(|k| (e.key.as_str(), k))).collect();
        self.unified_action(index, &by_key, self.entries[index].len)
    }
}

fn map_shard(path: &Path, file_name: String, info_path: &Path, name: &str) -> Result<Shard, DriverError> {
    let file = std::fs::File::open(path).map_err(|e| {
        DriverError::new(
            path,
            format!(
                "shard file not found ({e}); shard files are named after `name` ({name:?}) in {} and its filepathTemplate",
                info_path.display()
            ),
        )
    })?;
    // SAFETY: the shard is opened read-only and only read; a concurrent writer truncating
    // it is outside what any TFRecord reader can defend against.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| DriverError::new(path, format!("cannot map: {e}")))?;
    let map = Arc::new(map);
    let bytes = Bytes::from_owner(MappedShard(Arc::clone(&map)));
    let records = tfrecord::scan(&bytes).map_err(|e| DriverError::new(path, e.to_string()))?;
    Ok(Shard { path: path.to_path_buf(), file_name, bytes, map, records })
}

/// An episode's step count, read from one small feature without decoding the images; with
/// `verify`, the payload CRC is checked first (what skipping corrupt episodes needs).
fn episode_length(
    shard: &Shard,
    record: usize,
    span: RecordSpan,
    leaf: &Leaf,
    verify: bool,
) -> Result<usize, DriverError> {
    let error = |m: String| DriverError::new(&shard.path, m);
    let start = span.payload_start() as usize;
    let payload = if verify {
        tfrecord::payload(&shard.bytes, record, span).map_err(|e| error(e.to_string()))?
    } else {
        &shard.bytes[start..start + span.len as usize]
    };
    let count = count_elements(payload, &leaf.key)
        .map_err(|m| error(format!("record {record} at byte offset {}: malformed Example: {m}", span.offset)))?
        .ok_or_else(|| error("the record has no such feature".into()).key(leaf.key.clone()))?;
    let per_step = leaf.fixed_elements().unwrap_or(1).max(1);
    if count % per_step != 0 {
        return Err(error(format!("{count} values do not split into steps of {per_step}")).key(leaf.key.clone()));
    }
    Ok(count / per_step)
}

/// Features as `info` lists them: step features by their name below `steps/`.
fn describe(tree: &FeatureTree) -> Vec<FeatureInfo> {
    tree.leaves
        .iter()
        .filter(|l| l.per_step)
        .map(|leaf| {
            let known = |shape: &[Option<usize>]| shape.iter().map(|d| d.unwrap_or(0)).collect::<Vec<_>>();
            let (kind, dtype, step_shape, storage) = match &leaf.kind {
                LeafKind::Image { shape, format, .. } => (
                    FeatureKind::EncodedImage,
                    Some(DType::U8),
                    known(shape),
                    Some(format!("Image, {}", format.as_deref().unwrap_or("encoded"))),
                ),
                LeafKind::Text => (FeatureKind::Text, None, vec![], Some("Text".into())),
                LeafKind::Tensor { dtype: TfType::String, shape, .. } => {
                    (FeatureKind::Text, None, known(shape), Some("string Tensor".into()))
                }
                LeafKind::Tensor { dtype: TfType::Numeric(d), shape, encoding } => (
                    FeatureKind::Numeric,
                    Some(*d),
                    known(shape),
                    Some(match encoding {
                        Encoding::None => "Tensor".to_string(),
                        Encoding::Bytes => "Tensor, bytes encoding".into(),
                        Encoding::Zlib => "Tensor, zlib encoding".into(),
                    }),
                ),
            };
            let storage = if leaf.extra_sequences > 0 { storage.map(|s| format!("{s}, ragged")) } else { storage };
            FeatureInfo { key: leaf.name().to_string(), kind, dtype, step_shape, storage }
        })
        .collect()
}

/// The shape of one value: known dimensions as declared, a single unknown one inferred
/// from the element count.
fn resolve_shape(shape: &[Option<usize>], elements: usize) -> Result<Vec<usize>, String> {
    let known: usize = shape.iter().flatten().product();
    let unknown = shape.iter().filter(|d| d.is_none()).count();
    match unknown {
        0 if known == elements => Ok(shape.iter().flatten().copied().collect()),
        0 => Err(format!("{elements} values per step, the declared shape {shape:?} holds {known}")),
        1 if known > 0 && elements % known == 0 => Ok(shape.iter().map(|d| d.unwrap_or(elements / known)).collect()),
        1 if known == 0 && elements == 0 => Ok(shape.iter().map(|d| d.unwrap_or(0)).collect()),
        _ => Err(format!("{elements} values per step do not fit the shape {shape:?}")),
    }
}

fn decode_leaf(leaf: &Leaf, kind: &Kind, rows: usize) -> Result<Column, String> {
    let total = kind.len();
    let wrong_kind = |expected: &str| format!("stored as {} but features.json declares {expected}", kind.name());
    match (&leaf.kind, kind) {
        (LeafKind::Image { format, .. }, Kind::BytesList(list)) => {
            check_rows(total, rows)?;
            let format = format.clone().unwrap_or_else(|| sniff_image(list.value.first().map(|b| b.as_ref())));
            Ok(Column::EncodedImages { format, frames: list.value.iter().map(|b| b.to_vec()).collect() })
        }
        (LeafKind::Text | LeafKind::Tensor { dtype: TfType::String, .. }, Kind::BytesList(list)) => list
            .value
            .iter()
            .map(|b| String::from_utf8(b.to_vec()).map_err(|_| "holds a string that is not UTF-8".to_string()))
            .collect::<Result<Vec<_>, _>>()
            .map(Column::Text),
        (LeafKind::Tensor { dtype: TfType::Numeric(dtype), shape, encoding: Encoding::None }, _) => {
            if rows == 0 {
                let step_shape = shape.iter().map(|d| d.unwrap_or(0)).collect();
                return Ok(Column::Numeric(NumericColumn::new(*dtype, step_shape, Vec::new())));
            }
            if total % rows != 0 {
                return Err(format!("{total} values do not split into {rows} steps"));
            }
            let step_shape = resolve_shape(shape, total / rows)?;
            let data = match kind {
                Kind::FloatList(l) if dtype.is_float() => floats_to(*dtype, &l.value),
                Kind::Int64List(l) if !dtype.is_float() => ints_to(*dtype, &l.value),
                _ => return Err(wrong_kind(if dtype.is_float() { "floats" } else { "integers" })),
            };
            Ok(Column::Numeric(NumericColumn::new(*dtype, step_shape, data)))
        }
        (LeafKind::Tensor { dtype: TfType::Numeric(dtype), shape, encoding }, Kind::BytesList(list)) => {
            check_rows(total, rows)?;
            let step_shape: Vec<usize> = shape
                .iter()
                .map(|d| d.ok_or_else(|| format!("{encoding:?}-encoded tensor of dynamic shape {shape:?}")))
                .collect::<Result<_, _>>()?;
            let step_bytes = step_shape.iter().product::<usize>() * dtype.size();
            let mut data = Vec::with_capacity(step_bytes * rows);
            for value in &list.value {
                match encoding {
                    Encoding::Zlib => data.extend(inflate_zlib(value, step_bytes)?),
                    _ => data.extend_from_slice(value),
                }
                if data.len() % step_bytes.max(1) != 0 {
                    return Err(format!("a value decodes to a size other than {step_bytes} bytes"));
                }
            }
            Ok(Column::Numeric(NumericColumn::new(*dtype, step_shape, data)))
        }
        (LeafKind::Image { .. }, _) => Err(wrong_kind("encoded images (bytes)")),
        (LeafKind::Text | LeafKind::Tensor { .. }, _) => Err(wrong_kind("bytes")),
    }
}

fn check_rows(total: usize, rows: usize) -> Result<(), String> {
    if total != rows {
        return Err(format!("{total} values for {rows} steps"));
    }
    Ok(())
}

fn inflate_zlib(data: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    let mut out = vec![0u8; expected];
    let n = libdeflater::Decompressor::new()
        .zlib_decompress(data, &mut out)
        .map_err(|e| format!("zlib value does not inflate to {expected} bytes: {e}"))?;
    if n != expected {
        return Err(format!("zlib value inflates to {n} bytes, the shape needs {expected}"));
    }
    Ok(out)
}

fn sniff_image(first: Option<&[u8]>) -> String {
    match first {
        Some([0x89, b'P', b'N', b'G', ..]) => "png".into(),
        _ => "jpeg".into(),
    }
}

/// TFDS stores every float feature as float32: float64 reads back widened, float16 narrowed.
fn floats_to(dtype: DType, values: &[f32]) -> Vec<u8> {
    match dtype {
        DType::F64 => values.iter().flat_map(|v| (*v as f64).to_le_bytes()).collect(),
        DType::F16 => values.iter().flat_map(|v| f32_to_f16(*v).to_le_bytes()).collect(),
        _ => values.iter().flat_map(|v| v.to_le_bytes()).collect(),
    }
}

/// Integers are int64 on the wire; narrower types are truncated back as TF's cast does, and
/// uint64 is the same 64 bits.
fn ints_to(dtype: DType, values: &[i64]) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len() * dtype.size());
    for &v in values {
        match dtype.size() {
            1 => out.push(if dtype == DType::Bool { u8::from(v != 0) } else { v as u8 }),
            2 => out.extend_from_slice(&(v as u16).to_le_bytes()),
            4 => out.extend_from_slice(&(v as u32).to_le_bytes()),
            _ => out.extend_from_slice(&v.to_le_bytes()),
        }
    }
    out
}

/// Round-to-nearest-even float32 to IEEE half.
pub(crate) fn f32_to_f16(value: f32) -> u16 {
    let bits = value.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let exp = ((bits >> 23) & 0xff) as i32;
    let mant = bits & 0x7f_ffff;
    if exp == 0xff {
        return sign | 0x7c00 | if mant != 0 { 0x200 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        if e < -10 {
            return sign;
        }
        let m = (mant | 0x80_0000) >> (1 - e);
        let round = (m >> 13) + u32::from((m & 0x1fff) > 0x1000 || ((m & 0x1fff) == 0x1000 && (m >> 13) & 1 == 1));
        return sign | round as u16;
    }
    let half = ((e as u32) << 10) | (mant >> 13);
    let rest = mant & 0x1fff;
    let round = u32::from(rest > 0x1000 || (rest == 0x1000 && half & 1 == 1));
    sign | (half + round) as u16
}

impl Source for RldsSource {
    fn info(&self) -> &DatasetInfo {
        &self.info
    }

    fn episodes(&self) -> &[EpisodeEntry] {
        &self.entries
    }

    fn read_episode(&self, index: usize) -> Result<Episode, DriverError> {
        self.decode(index, &|_| true, false)
    }

    fn read_columns(&self, index: usize, keys: &[&str]) -> Result<Episode, DriverError> {
        self.decode(index, &|name| keys.contains(&name), true)
    }

    /// A split (`train`, `val`, ...): its episodes.
    fn subset(&self, name: &str) -> Result<Option<Vec<usize>>, DriverError> {
        let Some(split) = self.splits.iter().position(|s| s.name == name) else { return Ok(None) };
        Ok(Some((0..self.locations.len()).filter(|i| self.locations[*i].split == split).collect()))
    }

    fn native_scores(&self, index: usize) -> Result<Option<EpisodeScores>, DriverError> {
        let entry = &self.entries[index];
        let Some(subop) = self.reference.as_ref().and_then(|r| r.by_id.get(&entry.key)) else { return Ok(None) };
        if subop.len() != entry.len {
            let file = self.root.parent().unwrap_or(&self.root).join(reference_scores::TRAJ_META_FILE);
            return Err(DriverError::new(
                file,
                format!("{} scores for an episode of {} steps", subop.len(), entry.len),
            )
            .episode(entry.key.clone()));
        }
        Ok(Some(EpisodeScores { subop: Some(subop.clone()), dedup_chunks: None }))
    }

    fn as_any(&self) -> &dyn Any {
        self
    }

    fn skipped(&self) -> &[SkippedEpisode] {
        &self.skipped
    }

    /// Drops the episode's pages from this process's resident set, so a streaming pass over a
    /// mapped dataset keeps memory bounded by an episode.
    fn release_episode(&self, index: usize) {
        if let Ok((loc, shard)) = self.location(index) {
            shard.release(shard.records[loc.record]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_conversion_rounds_like_numpy() {
        assert_eq!(f32_to_f16(1.0), 0x3c00);
        assert_eq!(f32_to_f16(-2.0), 0xc000);
        assert_eq!(f32_to_f16(65504.0), 0x7bff);
        assert_eq!(f32_to_f16(1e6), 0x7c00);
        assert_eq!(f32_to_f16(5.960_464_5e-8), 0x0001);
        assert_eq!(f32_to_f16(1.000_976_6), 0x3c01);
    }

    #[test]
    fn shapes_infer_one_unknown_dimension() {
        assert_eq!(resolve_shape(&[Some(7)], 7).unwrap(), vec![7]);
        assert_eq!(resolve_shape(&[None, Some(3)], 12).unwrap(), vec![4, 3]);
        assert!(resolve_shape(&[Some(7)], 6).is_err());
        assert!(resolve_shape(&[None, None], 6).is_err());
    }
}
