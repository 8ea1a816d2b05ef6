//! Writing a TFDS dataset directory under a data_dir root: `<root>/<name>/<version>/`.
//!
//! From an RLDS source every episode stays an Example: an unchanged episode is copied as
//! its stored payload, a segment is the same Example with each step feature sliced, so
//! unknown, ragged and encoded features survive and image bytes are never re-encoded. Any
//! other source goes through the neutral model with a features.json generated for it.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use image::ImageEncoder;

use bytes::Bytes;
use prost::Message;
use rayon::prelude::*;
use scizor_episode::write_plan::{plan_feature, PlannedFeature, Role, WritePlan};
use scizor_episode::{
    Column, DType, DriverError, FeatureKind, FrameRole, NumericColumn, Segment, Sink, SinkOptions, SinkReport, Source,
};
use serde_json::{Map, Value};

use crate::dataset_info::{shard_file_name, DatasetInfoFile, SplitInfo, DEFAULT_TEMPLATE};
use crate::example::{BytesList, Example, FeatureEntry, FloatList, Int64List, Kind};
use crate::features::{
    features_dict, image_feature, steps_dataset, tensor_feature, text_feature, FeatureTree, EPISODE_METADATA, STEPS,
};
use crate::options::RldsWriteOptions;
use crate::reference_scores::{self, ScoredEpisode};
use crate::source::{RldsSource, DATASET_INFO_FILE, FEATURES_FILE};
use crate::tfrecord::RecordWriter;

/// TFDS aims at shards of 64 MiB to 1 GiB; 256 MiB keeps a shard quick to copy and seek.
pub const DEFAULT_SHARD_BYTES: u64 = 256 << 20;

/// Provenance features a pruned episode declares (the contract).
pub const SOURCE_ID: &str = "scizor_source_id";
pub const SOURCE_START: &str = "scizor_source_start";
pub const SOURCE_END: &str = "scizor_source_end";
pub const IS_SAMPLE: &str = "scizor_is_sample";
/// Settings of the curation run, beside the data (TFDS ignores extra files).
pub const RUN_SETTINGS_FILE: &str = "scizor_run.json";

const SPLIT_FOR_FOREIGN_SOURCES: &str = "train";

const ACTION: &str = "action";
/// Where `--unify-actions` keeps the dataset's own action (a tensor or a dict of them).
pub const NATIVE_ACTION: &str = "action_native";
const UNIFIED_DESCRIPTION: &str = "scizor-convert: 7-DoF delta end-effector action [dx, dy, dz, droll, dpitch, dyaw, gripper (1 = open)] formed by the OXE profile; the stored action is under action_native.";

/// One output shard being written.
struct ShardOut {
    temp: PathBuf,
    writer: Option<RecordWriter<BufWriter<File>>>,
    records: u64,
    payload_bytes: u64,
}

struct SplitOut {
    name: String,
    template: String,
    shards: Vec<ShardOut>,
}

/// How episodes are dealt to shards.
enum Layout {
    /// The source's shards, one for one: the episode set is unchanged, so every tfds_id
    /// (and any sidecar keyed by it) stays valid.
    Mirror,
    /// A new shard whenever the current one reaches the size.
    BySize(u64),
}

/// A step feature of a non-RLDS source and how it is written.
struct ForeignFeature {
    source_key: String,
    /// Path below `steps/`.
    name: String,
    kind: FeatureKind,
}

pub struct RldsSink {
    dir: PathBuf,
    info: DatasetInfoFile,
    features: FeatureTree,
    /// features.json bytes to write unchanged, when nothing was declared.
    features_verbatim: Option<String>,
    options: SinkOptions,
    /// The RLDS options of `options.format`.
    own: RldsWriteOptions,
    curation: bool,
    layout: Layout,
    splits: Vec<SplitOut>,
    foreign: Vec<ForeignFeature>,
    /// What another format's episodes become (roles, the language): the shared write plan.
    plan: WritePlan,
    /// Segments of an RLDS source waiting to be encoded together.
    queue: Vec<Segment>,
    /// Keys handed out per (split, shard), ahead of the queued writes.
    assigned: std::collections::HashMap<(usize, usize), u64>,
    /// Suboptimality per written episode, for SCIZOR's OXE score files (`reference_scores`).
    scored: Vec<ScoredEpisode>,
    report: SinkReport,
    /// The output split of each split of the input being written (a merge's inputs list
    /// their splits each in their own order; splits are matched by name).
    split_of_input: Vec<usize>,
}

fn io_error(path: &Path, what: &str, e: std::io::Error) -> DriverError {
    DriverError::new(path, format!("{what}: {e}"))
}

impl RldsSink {
    pub fn create(path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Self, DriverError> {
        let rlds = source.as_any().downcast_ref::<RldsSource>();
        let own: RldsWriteOptions = options.format.get();
        let curation = options.run_settings.is_some() || options.record_provenance;
        let (mut info, mut features, mut verbatim, foreign, plan) = match rlds {
            Some(src) => (
                src.dataset_info.clone(),
                src.features.clone(),
                Some(src.features_text.clone()),
                Vec::new(),
                WritePlan::new(source.info(), options),
            ),
            None => {
                let (tree, foreign, plan) = foreign_features(source, options, &own)?;
                let name = own.name.clone().unwrap_or_else(|| tfds_name(&source.info().name));
                let description = format!(
                    "Converted by scizor-convert from {} ({}).",
                    source.info().path.display(),
                    source.info().format
                );
                (DatasetInfoFile::fresh(&name, "1.0.0", &description), tree, None, foreign, plan)
            }
        };
        if let Some(name) = &own.name {
            if !valid_name(name) {
                return Err(DriverError::new(
                    path,
                    format!("--name {name:?}: TFDS names are lower-case letters, digits and _"),
                ));
            }
            info.name = name.clone();
        }
        if curation {
            declare_provenance(&mut features, options.record_provenance)
                .map_err(|e| DriverError::new(path, e.to_string()))?;
            verbatim = None;
        }
        if rlds.is_some() && !options.feature_edits.is_empty() {
            let edits = &options.feature_edits;
            for key in &edits.drop {
                features.edit_step(key, None).map_err(|e| DriverError::new(path, e.to_string()).key(key))?;
            }
            for (old, new) in &edits.rename {
                features.edit_step(old, Some(new)).map_err(|e| DriverError::new(path, e.to_string()).key(old))?;
            }
            verbatim = None;
        }
        if own.unify_actions {
            let src = rlds.filter(|s| s.profile.is_some_and(|p| p.can_unify())).ok_or_else(|| {
                DriverError::new(
                    &source.info().path,
                    format!("--unify-actions needs an RLDS dataset with an OXE profile that forms a 7-DoF action; {:?} has none", source.info().name),
                )
            })?;
            let spec_error = |e: crate::error::RldsError| DriverError::new(&src.root, e.to_string());
            features.rename(true, ACTION, NATIVE_ACTION).map_err(spec_error)?;
            features
                .declare(true, ACTION, tensor_feature(DType::F32, &[7], Some(UNIFIED_DESCRIPTION)))
                .map_err(spec_error)?;
            verbatim = None;
        }
        let dir = path.join(&info.name).join(&info.version);
        std::fs::create_dir_all(&dir).map_err(|e| io_error(&dir, "cannot create", e))?;
        let templates: Vec<(String, String)> = match rlds {
            Some(src) => src.dataset_info.splits.iter().map(|s| (s.name.clone(), s.template.clone())).collect(),
            None => vec![(SPLIT_FOR_FOREIGN_SOURCES.into(), DEFAULT_TEMPLATE.into())],
        };
        let split_count = templates.len();
        // A copy of a curated dataset keeps the settings of the run that curated it.
        let mut options = options.clone();
        if options.run_settings.is_none() {
            options.run_settings = rlds.and_then(|s| std::fs::read_to_string(s.root.join(RUN_SETTINGS_FILE)).ok());
        }
        let options = &options;
        let unchanged_set = rlds.is_some_and(|s| s.skipped().is_empty())
            && options.validation.is_none()
            && options.keep_episode_keys
            && own.name.is_none()
            && options.merged_inputs <= 1;
        let layout =
            if unchanged_set { Layout::Mirror } else { Layout::BySize(own.shard_size.unwrap_or(DEFAULT_SHARD_BYTES)) };
        let mut splits: Vec<SplitOut> =
            templates.into_iter().map(|(name, template)| SplitOut { name, template, shards: Vec::new() }).collect();
        if let (Layout::Mirror, Some(src)) = (&layout, rlds) {
            for (out, split) in splits.iter_mut().zip(&src.splits) {
                let count = split.shards.len();
                out.shards = (0..count)
                    .map(|i| ShardOut {
                        temp: dir.join(shard_file_name(&out.template, &info.name, &out.name, "tfrecord", i, count)),
                        writer: None,
                        records: 0,
                        payload_bytes: 0,
                    })
                    .collect();
            }
        }
        Ok(RldsSink {
            dir,
            info,
            features,
            features_verbatim: verbatim,
            options: options.clone(),
            own,
            curation,
            layout,
            splits,
            foreign,
            plan,
            queue: Vec::new(),
            assigned: Default::default(),
            scored: Vec::new(),
            report: SinkReport::default(),
            split_of_input: (0..split_count).collect(),
        })
    }

    /// The output episode key of the next record of a split: the final tfds_id when shards
    /// mirror the source, else `split/position` (shard names depend on the shard count, known
    /// only at the end; `scizor_source_id` in each episode maps it back).
    /// The output split of a source episode: its input's split, or under `split` the train or
    /// validation split (`train` / `val`, added with the first split's file template).
    fn target_split(&mut self, input_split: usize, source_index: usize) -> usize {
        let Some(validation) = &self.options.validation else { return input_split };
        let name = if validation.get(source_index).copied().unwrap_or(false) { "val" } else { "train" };
        if let Some(i) = self.splits.iter().position(|s| s.name == name) {
            return i;
        }
        let template = self.splits.first().map_or_else(|| DEFAULT_TEMPLATE.to_string(), |s| s.template.clone());
        self.splits.push(SplitOut { name: name.to_string(), template, shards: Vec::new() });
        self.splits.len() - 1
    }

    fn assign_key(&mut self, split: usize, source_shard: usize) -> String {
        let out = &self.splits[split];
        match self.layout {
            Layout::Mirror => {
                let count = self.assigned.entry((split, source_shard)).or_insert(0);
                *count += 1;
                let name = out.shards[source_shard]
                    .temp
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                format!("{name}__{}", *count - 1)
            }
            Layout::BySize(_) => {
                let count = self.assigned.entry((split, 0)).or_insert(0);
                *count += 1;
                format!("{}/{}", out.name, *count - 1)
            }
        }
    }

    /// Appends one record to its split, opening a new shard when the current one is full.
    fn append(&mut self, split: usize, source_shard: usize, payload: &[u8]) -> Result<(), DriverError> {
        let dir = self.dir.clone();
        let out = &mut self.splits[split];
        let shard_index = match self.layout {
            Layout::Mirror => source_shard,
            Layout::BySize(limit) => {
                let full = out.shards.last().is_none_or(|s| s.writer.as_ref().is_some_and(|w| w.file_bytes() >= limit));
                if full {
                    if let Some(last) = out.shards.last_mut() {
                        close(last)?;
                    }
                    let temp = dir.join(format!(".{}-{}.shard-{}.tmp", self.info.name, out.name, out.shards.len()));
                    out.shards.push(ShardOut { temp, writer: None, records: 0, payload_bytes: 0 });
                }
                out.shards.len() - 1
            }
        };
        let shard = &mut out.shards[shard_index];
        if shard.writer.is_none() {
            let file = File::create(&shard.temp).map_err(|e| io_error(&shard.temp, "cannot create", e))?;
            shard.writer = Some(RecordWriter::new(BufWriter::with_capacity(1 << 20, file)));
        }
        let writer = shard.writer.as_mut().expect("opened above");
        writer.write(payload).map_err(|e| io_error(&shard.temp, "cannot write", e))?;
        shard.records += 1;
        shard.payload_bytes += payload.len() as u64;
        Ok(())
    }

    /// Queues a segment of an RLDS source; queued segments are encoded together on all cores
    /// and written in order, so at most a queue of episodes is in memory.
    fn write_rlds_segment(&mut self, source: &RldsSource, segment: &Segment) -> Result<String, DriverError> {
        let location = source.locations[segment.source_index];
        let split = self.target_split(self.split_of_input[location.split], segment.source_index);
        let key = self.assign_key(split, location.shard);
        self.queue.push(segment.clone());
        if self.queue.len() >= (rayon::current_num_threads() * 4).max(8) {
            self.drain(source)?;
        }
        Ok(key)
    }

    fn drain(&mut self, source: &RldsSource) -> Result<(), DriverError> {
        let queue = std::mem::take(&mut self.queue);
        let (options, curation, unify) = (&self.options, self.curation, self.own.unify_actions);
        let payloads: Vec<Result<(Bytes, bool), DriverError>> =
            queue.par_iter().map(|segment| encode_rlds_segment(source, segment, options, unify, curation)).collect();
        for (segment, payload) in queue.iter().zip(payloads) {
            let (payload, copied) = payload?;
            self.report.episodes_copied_whole += usize::from(copied);
            let location = source.locations[segment.source_index];
            let split = self.target_split(self.split_of_input[location.split], segment.source_index);
            self.append(split, location.shard, &payload)?;
            // The pipeline released the pages when it queued the episode; encoding read them
            // back.
            source.release_episode(segment.source_index);
        }
        Ok(())
    }

    fn write_foreign_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        let episode = source.read_episode(segment.source_index)?;
        let fail = |key: &str, message: String| {
            DriverError::new(&source.info().path, message).episode(segment.source_key.clone()).key(key.to_string())
        };
        let (start, end) = (segment.start, segment.end);
        let mut entries = Vec::new();
        for feature in &self.foreign {
            let column = episode
                .steps
                .get(&feature.source_key)
                .ok_or_else(|| fail(&feature.source_key, "missing from this episode".into()))?;
            let kind = foreign_kind(column, feature, start, end, self.own.image_format.as_deref())
                .map_err(|m| fail(&feature.source_key, m))?;
            entries.push(FeatureEntry::new(format!("{STEPS}/{}", feature.name), kind));
        }
        let n = end - start;
        // The source's terminal column (robomimic `dones`, a LeRobot `next.done`) at the last
        // step; a cut is a truncation, not a terminal.
        let terminal_key = self.plan.features.iter().find(|f| f.role == Role::Terminal).map(|f| &f.source_key);
        let terminal = terminal_key.and_then(|key| episode.steps.get(key)).and_then(|c| match c {
            Column::Numeric(c) if end == segment.source_len && n > 0 => Some(c.slice(end - 1, end).to_f64()[0] != 0.0),
            _ => None,
        });
        entries.extend(flag_entries(n, terminal.unwrap_or(false)));
        if self.plan.language_key.is_none() {
            if let Some(text) = &self.plan.default_language {
                let value = Bytes::from(text.clone().into_bytes());
                entries.push(FeatureEntry::new(
                    format!("{STEPS}/{DEFAULT_LANGUAGE_KEY}"),
                    Kind::BytesList(BytesList { value: vec![value; n] }),
                ));
            }
        }
        entries.sort_by(|a, b| a.key.cmp(&b.key));
        let mut example = Example::from_entries(entries);
        if self.curation {
            add_curation_entries(&mut example, segment, self.options.record_provenance);
        }
        let split = self.target_split(0, segment.source_index);
        let key = self.assign_key(split, 0);
        self.append(split, 0, &example.encode_to_vec())?;
        Ok(key)
    }
}

/// A segment's record: the stored payload when the episode is unchanged (`true`), else the
/// Example sliced (and its action unified).
fn encode_rlds_segment(
    source: &RldsSource,
    segment: &Segment,
    options: &SinkOptions,
    unify: bool,
    curation: bool,
) -> Result<(Bytes, bool), DriverError> {
    let index = segment.source_index;
    let edits = &options.feature_edits;
    if segment.is_whole_episode() && !curation && !unify && edits.is_empty() {
        return Ok((source.payload(index)?, true));
    }
    let mut example = source.example(index)?;
    if !edits.is_empty() {
        // `--drop-feature` / `--rename-feature`: the step entries under their new keys.
        let entries = example
            .entries()
            .iter()
            .filter_map(|entry| match entry.key.strip_prefix(&format!("{STEPS}/")) {
                Some(key) => edits
                    .output_name(key, key)
                    .map(|new| FeatureEntry { key: format!("{STEPS}/{new}"), ..entry.clone() }),
                None => Some(entry.clone()),
            })
            .collect();
        example = Example::from_entries(entries);
    }
    if unify {
        let unified = source.unified_action_of(index, &example)?;
        unify_action(&mut example, &unified);
    }
    let sliced = slice_example(&example, segment, options.record_provenance, curation).map_err(|(key, message)| {
        DriverError::new(&source.root, message).episode(segment.source_key.clone()).key(key)
    })?;
    Ok((Bytes::from(sliced.encode_to_vec()), false))
}

fn close(shard: &mut ShardOut) -> Result<(), DriverError> {
    if let Some(writer) = shard.writer.take() {
        let mut inner = writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(|e| io_error(&shard.temp, "cannot write", e))?;
        inner.into_inner().map_err(|e| io_error(&shard.temp, "cannot write", e.into_error()))?.sync_data().ok();
    }
    Ok(())
}

/// TFDS dataset names: lower-case snake case.
fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_')
        && name.as_bytes()[0].is_ascii_lowercase()
}

/// A TFDS-style name from a file stem (`lift_ph.hdf5` → `lift_ph`).
fn tfds_name(stem: &str) -> String {
    let mut name: String =
        stem.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '_' }).collect();
    if !name.starts_with(|c: char| c.is_ascii_lowercase()) {
        name.insert_str(0, "d_");
    }
    name
}

/// How RLDS names a planned feature of another format's episode: `observation/<x>`,
/// `action`, `reward`, the rest under its own path, so Octo finds `observation` and `action`.
/// Terminal and boundary columns keep their names: `is_first`, `is_last` and `is_terminal`
/// are written from the segment and its terminal column, a source's own (`dones`) stays too.
fn rlds_name(feature: &PlannedFeature) -> Option<String> {
    let joined = feature.path.join("/");
    Some(match feature.role {
        Role::Observation if joined.is_empty() => "observation".into(),
        Role::Observation => format!("observation/{joined}"),
        Role::NextObservation => format!("next_obs/{joined}"),
        Role::Action => "action".into(),
        Role::Reward => "reward".into(),
        Role::Terminal | Role::Boundary => feature.source_key.clone(),
        Role::Language | Role::Other => joined,
    })
}

/// The RLDS step name of a neutral key (see [`rlds_name`]).
pub fn rlds_step_name(key: &str) -> String {
    rlds_name(&plan_feature(key, FeatureKind::Numeric)).unwrap_or_else(|| key.to_string())
}

const FLAGS: [&str; 3] = ["is_first", "is_last", "is_terminal"];
/// Where `--language` goes for a source without a language column (Octo reads it there).
const DEFAULT_LANGUAGE_KEY: &str = "language_instruction";

/// The step features a foreign source's episodes are written with, and features.json.
fn foreign_features(
    source: &dyn Source,
    options: &SinkOptions,
    own: &RldsWriteOptions,
) -> Result<(FeatureTree, Vec<ForeignFeature>, WritePlan), DriverError> {
    let info = source.info();
    let plan = WritePlan::new(info, options);
    let named =
        plan.named(&rlds_name).map_err(|e| DriverError::new(&info.path, e.to_string()).key(e.second.clone()))?;
    let mut foreign = Vec::new();
    let mut steps = Map::new();
    for (planned, name) in named {
        if FLAGS.contains(&name.as_str()) {
            continue; // Written from the segment bounds and the terminal column.
        }
        let feature = info.features.iter().find(|f| f.key == planned.source_key).expect("planned from these features");
        let node = match feature.kind {
            FeatureKind::RawImage => {
                image_feature(&feature.step_shape, own.image_format.as_deref().unwrap_or("png"), None)
            }
            FeatureKind::EncodedImage => {
                let format = feature.storage.as_deref().filter(|s| s.contains("png")).map(|_| "png").unwrap_or("jpeg");
                image_feature(&feature.step_shape, format, None)
            }
            FeatureKind::Text => text_feature(None),
            FeatureKind::Numeric => tensor_feature(feature.dtype.unwrap_or(DType::F32), &feature.step_shape, None),
            // Video frames are decoded and stored as encoded images, the RLDS way.
            FeatureKind::Video => {
                image_feature(&feature.step_shape, own.image_format.as_deref().unwrap_or("png"), None)
            }
        };
        insert_nested(&mut steps, &name, node);
        foreign.push(ForeignFeature { source_key: feature.key.clone(), name, kind: feature.kind });
    }
    let boolean = |d: &str| tensor_feature(DType::Bool, &[], Some(d));
    steps.insert("is_first".into(), boolean("True on first step of the episode."));
    steps.insert("is_last".into(), boolean("True on last step of the episode."));
    steps.insert("is_terminal".into(), boolean("True on last step of the episode if it is a terminal step."));
    // The default instruction, for sources without a language column of their own.
    if plan.language_key.is_none() && plan.default_language.is_some() {
        steps.insert(DEFAULT_LANGUAGE_KEY.into(), text_feature(Some("Language instruction.")));
    }
    let mut top = Map::new();
    top.insert(STEPS.into(), steps_dataset(steps));
    let tree =
        FeatureTree::parse(&features_dict(top).to_string()).map_err(|e| DriverError::new(&info.path, e.to_string()))?;
    Ok((tree, foreign, plan))
}

/// Places a feature at a `/`-separated path, making FeaturesDicts on the way.
fn insert_nested(features: &mut Map<String, Value>, path: &str, node: Value) {
    match path.split_once('/') {
        None => {
            features.insert(path.to_string(), node);
        }
        Some((head, rest)) => {
            let child = features.entry(head.to_string()).or_insert_with(|| features_dict(Map::new()));
            if let Some(inner) =
                child.get_mut("featuresDict").and_then(|d| d.get_mut("features")).and_then(Value::as_object_mut)
            {
                insert_nested(inner, rest, node);
            } else {
                features.insert(path.to_string(), node);
            }
        }
    }
}

fn declare_provenance(features: &mut FeatureTree, with_source: bool) -> Result<(), crate::error::RldsError> {
    features.declare(true, IS_SAMPLE, tensor_feature(DType::Bool, &[], Some("scizor-convert: true for a training sample, false for a frame kept only as history or action-chunk context.")))?;
    if with_source {
        features.declare(
            false,
            SOURCE_ID,
            text_feature(Some("scizor-convert: tfds_id (or episode key) of the source episode.")),
        )?;
        features.declare(
            false,
            SOURCE_START,
            tensor_feature(DType::I64, &[], Some("scizor-convert: first source step of this episode.")),
        )?;
        features.declare(
            false,
            SOURCE_END,
            tensor_feature(DType::I64, &[], Some("scizor-convert: source step after the last one of this episode.")),
        )?;
    }
    Ok(())
}

fn flag_entries(n: usize, terminal_at_end: bool) -> Vec<FeatureEntry> {
    let flag = |at: Option<usize>| (0..n).map(|i| i64::from(Some(i) == at)).collect::<Vec<_>>();
    let last = n.checked_sub(1);
    vec![
        FeatureEntry::new(
            "steps/is_first",
            Kind::Int64List(Int64List { value: flag(if n > 0 { Some(0) } else { None }) }),
        ),
        FeatureEntry::new("steps/is_last", Kind::Int64List(Int64List { value: flag(last) })),
        FeatureEntry::new(
            "steps/is_terminal",
            Kind::Int64List(Int64List { value: flag(if terminal_at_end { last } else { None }) }),
        ),
    ]
}

/// Replaces (or adds) entries by key, keeping the position of replaced ones.
fn upsert(entries: &mut Vec<FeatureEntry>, entry: FeatureEntry) {
    match entries.iter_mut().find(|e| e.key == entry.key) {
        Some(existing) => *existing = entry,
        None => entries.push(entry),
    }
}

fn add_curation_entries(example: &mut Example, segment: &Segment, with_source: bool) {
    let entries = &mut example.features.get_or_insert_with(Default::default).feature;
    let mask = segment.roles.iter().map(|r| i64::from(*r == FrameRole::Sample)).collect();
    upsert(entries, FeatureEntry::new(format!("{STEPS}/{IS_SAMPLE}"), Kind::Int64List(Int64List { value: mask })));
    if with_source {
        let id = Bytes::from(segment.source_key.clone().into_bytes());
        upsert(
            entries,
            FeatureEntry::new(
                format!("{EPISODE_METADATA}/{SOURCE_ID}"),
                Kind::BytesList(BytesList { value: vec![id] }),
            ),
        );
        for (name, value) in [(SOURCE_START, segment.start), (SOURCE_END, segment.end)] {
            upsert(
                entries,
                FeatureEntry::new(
                    format!("{EPISODE_METADATA}/{name}"),
                    Kind::Int64List(Int64List { value: vec![value as i64] }),
                ),
            );
        }
    }
}

/// A segment of a stored episode: every step feature sliced to `[start, end)` (ragged ones
/// through their row lengths), episode features copied, and, for a cut (`with_source`), the
/// RLDS flags set for the new bounds and the provenance added.
fn slice_example(
    example: &Example,
    segment: &Segment,
    with_source: bool,
    curation: bool,
) -> Result<Example, (String, String)> {
    let steps = segment.source_len;
    let (start, end) = (segment.start, segment.end);
    let prefix = format!("{STEPS}/");
    let row_lengths = |key: &str| -> Option<Vec<i64>> {
        let base = key.strip_suffix("/ragged_flat_values")?;
        let rows_key = format!("{base}/ragged_row_lengths_0");
        example.entries().iter().find(|e| e.key == rows_key).and_then(|e| match e.kind() {
            Some(Kind::Int64List(l)) => Some(l.value.clone()),
            _ => None,
        })
    };
    let mut entries = Vec::with_capacity(example.entries().len() + 4);
    for entry in example.entries() {
        let Some(kind) = entry.kind() else {
            entries.push(entry.clone());
            continue;
        };
        if !entry.key.starts_with(&prefix) {
            entries.push(entry.clone());
            continue;
        }
        let sliced = if let Some(rows) = row_lengths(&entry.key) {
            let offsets: Vec<usize> = std::iter::once(0)
                .chain(rows.iter().scan(0usize, |acc, &r| {
                    *acc += r.max(0) as usize;
                    Some(*acc)
                }))
                .collect();
            if rows.len() != steps || offsets[steps] != kind.len() {
                return Err((entry.key.clone(), "ragged row lengths do not match the flat values".into()));
            }
            kind.slice(offsets[start], offsets[end])
        } else {
            if steps == 0 || kind.len() % steps != 0 {
                return Err((entry.key.clone(), format!("{} values do not split into {steps} steps", kind.len())));
            }
            let per = kind.len() / steps;
            kind.slice(start * per, end * per)
        };
        entries.push(FeatureEntry::new(entry.key.clone(), sliced));
    }
    let mut out = Example::from_entries(entries);
    if with_source {
        let terminal_at_end = end == steps
            && example.entries().iter().any(|e| {
                e.key == "steps/is_terminal"
                    && matches!(e.kind(), Some(Kind::Int64List(l)) if l.value.get(steps - 1) == Some(&1))
            });
        let present: Vec<bool> =
            FLAGS.iter().map(|f| example.entries().iter().any(|e| e.key == format!("{STEPS}/{f}"))).collect();
        let entries = &mut out.features.get_or_insert_with(Default::default).feature;
        for (flag, present) in flag_entries(end - start, terminal_at_end).into_iter().zip(present) {
            if present {
                upsert(entries, flag);
            }
        }
    }
    if curation {
        add_curation_entries(&mut out, segment, with_source);
    }
    Ok(out)
}

/// Renames the stored action entries to `action_native` and stores the unified one as
/// `action`, for the whole episode (slicing comes after).
fn unify_action(example: &mut Example, unified: &NumericColumn) {
    let entries = &mut example.features.get_or_insert_with(Default::default).feature;
    let native = format!("{STEPS}/{ACTION}");
    for entry in entries.iter_mut() {
        if entry.key == native || entry.key.starts_with(&format!("{native}/")) {
            entry.key = format!("{STEPS}/{NATIVE_ACTION}{}", &entry.key[native.len()..]);
        }
    }
    entries.push(FeatureEntry::new(native, numeric_kind(unified)));
}

/// One foreign column's steps `[start, end)` as an Example list.
fn foreign_kind(
    column: &Column,
    feature: &ForeignFeature,
    start: usize,
    end: usize,
    encoding: Option<&str>,
) -> Result<Kind, String> {
    Ok(match column {
        Column::Numeric(c) if feature.kind == FeatureKind::RawImage => {
            let frames = (start..end)
                .into_par_iter()
                .map(|i| encode_image(c, i, encoding.unwrap_or("png")))
                .collect::<Result<Vec<_>, _>>()?;
            Kind::BytesList(BytesList { value: frames })
        }
        Column::Numeric(c) => numeric_kind(&c.slice(start, end)),
        Column::EncodedImages { frames, .. } => {
            Kind::BytesList(BytesList { value: frames[start..end].iter().map(|f| Bytes::from(f.clone())).collect() })
        }
        Column::Text(t) => Kind::BytesList(BytesList {
            value: t[start..end].iter().map(|s| Bytes::from(s.clone().into_bytes())).collect(),
        }),
        Column::VideoFrames { file, timestamps } => {
            // RLDS stores encoded images: decode the frames, then encode each as an image.
            let (shape, pixels) = scizor_video::decode_rgb(file, &timestamps[start..end]).map_err(|e| e.to_string())?;
            let decoded = NumericColumn::new(scizor_episode::DType::U8, shape, pixels);
            let frames = (0..end - start)
                .into_par_iter()
                .map(|i| encode_image(&decoded, i, encoding.unwrap_or("png")))
                .collect::<Result<Vec<_>, _>>()?;
            Kind::BytesList(BytesList { value: frames })
        }
    })
}

/// TFDS's wire kinds: every float as float32, every integer and bool as int64.
fn numeric_kind(column: &NumericColumn) -> Kind {
    if column.dtype.is_float() {
        return Kind::FloatList(FloatList { value: column.to_f64().into_iter().map(|v| v as f32).collect() });
    }
    let value = match column.dtype {
        DType::U64 => column.data.chunks_exact(8).map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes"))).collect(),
        _ => column.to_f64().into_iter().map(|v| v as i64).collect(),
    };
    Kind::Int64List(Int64List { value })
}

fn encode_image(column: &NumericColumn, index: usize, format: &str) -> Result<Bytes, String> {
    let shape = &column.step_shape;
    let (h, w, c) = match shape.as_slice() {
        [h, w, c] => (*h as u32, *w as u32, *c),
        [h, w] => (*h as u32, *w as u32, 1),
        _ => return Err(format!("an image needs H x W x C, this one is {shape:?}")),
    };
    let color = match c {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        4 => image::ExtendedColorType::Rgba8,
        _ => return Err(format!("{c} channels: only 1, 3 or 4 encode as images")),
    };
    let pixels = column.step(index).ok_or("step out of range")?;
    let mut out = Vec::new();
    let result = match format {
        "png" => image::codecs::png::PngEncoder::new(&mut out).write_image(pixels, w, h, color),
        "jpeg" | "jpg" => {
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 95).write_image(pixels, w, h, color)
        }
        other => return Err(format!("image encoding {other:?}: use png or jpeg")),
    };
    result.map_err(|e| format!("cannot encode image: {e}"))?;
    Ok(Bytes::from(out))
}

impl Sink for RldsSink {
    /// A merge's next input: its splits are matched to the output's by name, a split the
    /// output has not seen yet added after the others.
    fn begin_source(&mut self, source: &dyn Source) -> Result<(), DriverError> {
        let Some(rlds) = source.as_any().downcast_ref::<RldsSource>() else { return Ok(()) };
        self.split_of_input = rlds
            .dataset_info
            .splits
            .iter()
            .map(|split| match self.splits.iter().position(|out| out.name == split.name) {
                Some(i) => i,
                None => {
                    self.splits.push(SplitOut {
                        name: split.name.clone(),
                        template: split.template.clone(),
                        shards: Vec::new(),
                    });
                    self.splits.len() - 1
                }
            })
            .collect();
        Ok(())
    }

    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        let key = match source.as_any().downcast_ref::<RldsSource>() {
            Some(rlds) => self.write_rlds_segment(rlds, segment)?,
            None => self.write_foreign_segment(source, segment)?,
        };
        if self.options.reference_scores {
            if let Some(subop) = segment.scores.as_ref().and_then(|s| s.subop.clone()) {
                let columns = match &self.plan.language_key {
                    Some(key) => source.read_columns(segment.source_index, &[key.as_str()])?,
                    None => Default::default(),
                };
                let language = self.plan.language(&columns, segment.start, segment.end).map(|l| l.text);
                let language = language.unwrap_or_default();
                self.scored.push(ScoredEpisode { tfds_id: key.clone(), scores: subop, language_instruction: language });
            }
        }
        self.report.episodes += 1;
        self.report.steps += segment.len();
        Ok(key)
    }

    fn flush(&mut self, source: &dyn Source) -> Result<(), DriverError> {
        match source.as_any().downcast_ref::<RldsSource>() {
            Some(rlds) => self.drain(rlds),
            None => Ok(()),
        }
    }

    fn finish(mut self: Box<Self>) -> Result<SinkReport, DriverError> {
        if !self.queue.is_empty() {
            return Err(DriverError::new(
                &self.dir,
                "internal: segments left unwritten (flush was not called before finish)",
            ));
        }
        let mut splits = Vec::new();
        for split in &mut self.splits {
            if split.shards.iter().all(|shard| shard.records == 0) {
                // No episode left in this split (a selection or a prune took them all): TFDS
                // cannot load a split of zero examples, so it is not written at all.
                for shard in &mut split.shards {
                    close(shard)?;
                    if shard.temp.exists() {
                        std::fs::remove_file(&shard.temp).map_err(|e| io_error(&shard.temp, "cannot remove", e))?;
                    }
                }
                continue;
            }
            let count = split.shards.len();
            let mut lengths = Vec::new();
            let mut payload = 0;
            for (i, shard) in split.shards.iter_mut().enumerate() {
                close(shard)?;
                let name = shard_file_name(&split.template, &self.info.name, &split.name, "tfrecord", i, count);
                let target = self.dir.join(&name);
                if shard.records == 0 && !shard.temp.exists() {
                    File::create(&target).map_err(|e| io_error(&target, "cannot create", e))?;
                } else if shard.temp != target {
                    std::fs::rename(&shard.temp, &target).map_err(|e| io_error(&target, "cannot rename", e))?;
                }
                lengths.push(shard.records);
                payload += shard.payload_bytes;
            }
            splits.push(SplitInfo {
                name: split.name.clone(),
                shard_lengths: lengths,
                num_bytes: Some(payload),
                template: split.template.clone(),
            });
        }
        self.info.splits = splits;
        let write = |name: &str, text: &str| -> Result<(), DriverError> {
            let path = self.dir.join(name);
            std::fs::write(&path, text).map_err(|e| io_error(&path, "cannot write", e))
        };
        write(DATASET_INFO_FILE, &self.info.to_json_text())?;
        let features_text = self.features_verbatim.clone().unwrap_or_else(|| self.features.to_json_text());
        write(FEATURES_FILE, &features_text)?;
        if let Some(settings) = &self.options.run_settings {
            write(RUN_SETTINGS_FILE, settings)?;
        }
        if self.options.reference_scores && !self.scored.is_empty() {
            // score_dir/<dataset>/: the name folder, beside the version folders.
            let name_dir = self.dir.parent().unwrap_or(&self.dir);
            reference_scores::write(name_dir, &self.scored)?;
        }
        Ok(self.report.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ints(v: &[i64]) -> Kind {
        Kind::Int64List(Int64List { value: v.to_vec() })
    }

    fn get<'a>(example: &'a Example, key: &str) -> &'a Kind {
        example.entries().iter().find(|e| e.key == key).and_then(|e| e.kind()).unwrap_or_else(|| panic!("{key}"))
    }

    fn segment(start: usize, end: usize, len: usize) -> Segment {
        Segment {
            source_index: 0,
            source_key: "x-train.tfrecord-00000-of-00001__3".into(),
            start,
            end,
            roles: (start..end).map(|i| if i == start { FrameRole::Context } else { FrameRole::Sample }).collect(),
            source_len: len,
            scores: None,
        }
    }

    #[test]
    fn a_cut_slices_every_step_feature_and_sets_the_segment_flags() {
        // 4 steps: a 2-wide action, ragged points (row lengths 1, 0, 2, 1), an episode field.
        let example = Example::from_entries(vec![
            FeatureEntry::new("steps/action", Kind::FloatList(FloatList { value: (0..8).map(|v| v as f32).collect() })),
            FeatureEntry::new("steps/points/ragged_flat_values", ints(&[10, 30, 31, 40])),
            FeatureEntry::new("steps/points/ragged_row_lengths_0", ints(&[1, 0, 2, 1])),
            FeatureEntry::new("steps/is_first", ints(&[1, 0, 0, 0])),
            FeatureEntry::new("steps/is_last", ints(&[0, 0, 0, 1])),
            FeatureEntry::new("steps/is_terminal", ints(&[0, 0, 0, 1])),
            FeatureEntry::new("episode_metadata/id", ints(&[7])),
        ]);
        let cut = slice_example(&example, &segment(1, 3, 4), true, true).unwrap();
        assert_eq!(get(&cut, "steps/action"), &Kind::FloatList(FloatList { value: vec![2.0, 3.0, 4.0, 5.0] }));
        assert_eq!(get(&cut, "steps/points/ragged_flat_values"), &ints(&[30, 31]));
        assert_eq!(get(&cut, "steps/points/ragged_row_lengths_0"), &ints(&[0, 2]));
        assert_eq!(get(&cut, "steps/is_first"), &ints(&[1, 0]));
        assert_eq!(get(&cut, "steps/is_last"), &ints(&[0, 1]));
        assert_eq!(get(&cut, "steps/is_terminal"), &ints(&[0, 0]), "a cut before the end is a truncation");
        assert_eq!(get(&cut, "episode_metadata/id"), &ints(&[7]));
        assert_eq!(get(&cut, "steps/scizor_is_sample"), &ints(&[0, 1]));
        assert_eq!(get(&cut, "episode_metadata/scizor_source_start"), &ints(&[1]));
        let tail = slice_example(&example, &segment(2, 4, 4), true, true).unwrap();
        assert_eq!(get(&tail, "steps/is_terminal"), &ints(&[0, 1]), "the source's terminal end stays terminal");
        let bad = Example::from_entries(vec![FeatureEntry::new("steps/action", ints(&[1, 2, 3]))]);
        let (key, message) = slice_example(&bad, &segment(0, 2, 2), true, true).unwrap_err();
        assert_eq!(key, "steps/action");
        assert!(message.contains("do not split into 2 steps"), "{message}");
    }

    #[test]
    fn foreign_names_map_to_rlds_conventions() {
        assert_eq!(rlds_step_name("obs/agentview_image"), "observation/agentview_image");
        assert_eq!(rlds_step_name("actions"), "action");
        assert_eq!(rlds_step_name("observation.images.top"), "observation/top");
        assert_eq!(rlds_step_name("observation.state"), "observation/state");
        assert_eq!(rlds_step_name("dones"), "dones");
        assert_eq!(tfds_name("Lift-PH 2"), "lift_ph_2");
        assert!(valid_name("bridge_dataset") && !valid_name("Bridge") && !valid_name("1x"));
    }
}
