//! The traits a format driver implements: probe a path, open a Source, create a Sink,
//! validate a dataset. The CLI only ever talks to these.

use std::any::Any;
use std::path::{Path, PathBuf};

use crate::dtype::DType;
use crate::episode::{AttrValue, Episode};
use crate::error::DriverError;
use crate::finding::{Check, Finding, FixReport};
use crate::scores::EpisodeScores;
use crate::segment::Segment;

/// How sure a driver is that a path is in its format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Probe {
    No,
    /// The name suggests it (an extension), the content was not checked.
    Maybe,
    /// The content has the format's signature.
    Yes,
}

/// What kind of values a feature holds per step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    Numeric,
    /// A numeric uint8 tensor of shape H x W x C that is a camera image.
    RawImage,
    EncodedImage,
    Video,
    Text,
}

impl FeatureKind {
    /// Frames of a camera, however stored.
    pub fn is_camera(self) -> bool {
        matches!(self, FeatureKind::RawImage | FeatureKind::EncodedImage | FeatureKind::Video)
    }
}

/// One feature of a dataset as `info` shows it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FeatureInfo {
    pub key: String,
    pub kind: FeatureKind,
    pub dtype: Option<DType>,
    /// Shape of one step.
    pub step_shape: Vec<usize>,
    /// Storage details in the format's own words (`gzip level 4, chunks [25, 21, 21, 1]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub storage: Option<String>,
}

/// One episode as listed by a Source, before anything is read.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EpisodeEntry {
    pub key: String,
    pub len: usize,
}

/// Dataset-level information every Source can give without reading episodes.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DatasetInfo {
    pub format: String,
    pub path: PathBuf,
    pub name: String,
    /// Control frequency in Hz.
    pub fps: Option<f64>,
    /// Where the fps came from (`env_args.env_kwargs.control_freq`, a default, ...).
    pub fps_source: String,
    pub features: Vec<FeatureInfo>,
    /// Dataset-level native attributes, for humans.
    pub attributes: Vec<(String, AttrValue)>,
    /// Named subsets (robomimic filter keys, splits) and their episode counts.
    pub subsets: Vec<(String, usize)>,
    pub size_bytes: u64,
    /// The per-step feature holding the commanded action, and how to read it, so the
    /// pipeline can derive the 7-DoF delta end-effector view without knowing the format.
    pub action: Option<ActionInfo>,
    /// The message streams of a recording (MCAP topics), empty for episode formats.
    pub topics: Vec<TopicInfo>,
    /// Which features play the parts curation asks for, in the format's own key names.
    pub roles: FeatureRoles,
}

impl FeatureRoles {
    /// The first camera feature (raw, encoded or video frames) whose key starts with `prefix`.
    pub fn first_camera_under(features: &[FeatureInfo], prefix: &str) -> Option<String> {
        features.iter().find(|f| f.kind.is_camera() && f.key.starts_with(prefix)).map(|f| f.key.clone())
    }

    /// `key` when it is a numeric feature of `features`.
    pub fn numeric(features: &[FeatureInfo], key: &str) -> Option<String> {
        features.iter().find(|f| f.kind == FeatureKind::Numeric && f.key == key).map(|f| f.key.clone())
    }

    /// robosuite's parts under `prefix` (robomimic's `obs/`, or `observation/` where a
    /// robomimic dataset was converted to another format, which keeps its keys there): the
    /// `agentview_image` camera and the end-effector position with the gripper joints as the
    /// state. None unless both state keys are there, so that a conversion does not change what
    /// curation watches.
    pub fn robosuite(features: &[FeatureInfo], prefix: &str) -> Option<Self> {
        let eef = Self::numeric(features, &format!("{prefix}robot0_eef_pos"))?;
        let gripper = Self::numeric(features, &format!("{prefix}robot0_gripper_qpos"))?;
        Some(Self { camera: Self::robosuite_camera(features, prefix), state: vec![eef], gripper: Some(gripper) })
    }

    /// The camera the reference watches on robosuite data: `agentview_image` under `prefix`,
    /// else the first camera there.
    pub fn robosuite_camera(features: &[FeatureInfo], prefix: &str) -> Option<String> {
        Self::first_camera_under(features, &format!("{prefix}agentview_image"))
            .or_else(|| Self::first_camera_under(features, prefix))
    }
}

/// The features that play a part in curation, named by the driver that knows its format's
/// conventions, so that curation asks for a role and never for a key name.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FeatureRoles {
    /// The camera curation watches unless told otherwise (the SCIZOR reference's choice where
    /// it has one: robomimic's `agentview_image`); None leaves the first camera feature.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera: Option<String>,
    /// The robot's proprioceptive state the progress model watches beside the camera (the
    /// end-effector position where the format names it), empty when the format names none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub state: Vec<String>,
    /// The gripper's state, watched with `state`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gripper: Option<String>,
}

/// One message stream of a recording: what a user needs to write a topic mapping.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct TopicInfo {
    pub topic: String,
    pub schema_name: String,
    pub message_encoding: String,
    pub message_count: u64,
    /// None for a topic without messages.
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
}

/// How a dataset's native actions are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionConvention {
    /// robosuite OSC_POSE: delta position and axis-angle in [-1, 1], gripper -1 open / +1 closed.
    OscPoseDelta,
    /// Already `[dx, dy, dz, droll, dpitch, dyaw, gripper]` with gripper 1 = open.
    DeltaEef,
    /// A vector whose frame the format does not say (LeRobot's `action`: joint targets on
    /// many robots, end-effector deltas on others). Used as it is, as the SCIZOR reference's
    /// dedup uses raw actions; never converted to 7-DoF.
    Raw,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ActionInfo {
    pub key: String,
    pub convention: ActionConvention,
}

/// A dataset opened for reading. Episodes are read one at a time, on demand.
pub trait Source: Send + Sync {
    fn info(&self) -> &DatasetInfo;
    /// Episodes in the format's canonical order (robomimic: integer suffix of the demo name).
    fn episodes(&self) -> &[EpisodeEntry];
    /// Reads one whole episode into memory.
    fn read_episode(&self, index: usize) -> Result<Episode, DriverError>;
    /// Reads only the named per-step columns of one episode (the actions, say, without the
    /// images). Drivers that can read columns separately override this.
    fn read_columns(&self, index: usize, keys: &[&str]) -> Result<Episode, DriverError> {
        let mut episode = self.read_episode(index)?;
        episode.steps.retain(|k, _| keys.contains(&k.as_str()));
        Ok(episode)
    }
    /// Scores stored inside the dataset, if any.
    fn native_scores(&self, index: usize) -> Result<Option<EpisodeScores>, DriverError>;
    /// Lets a Sink of the same format reach the stored bytes and copy them unchanged.
    fn as_any(&self) -> &dyn Any;
    /// Episodes left out of `episodes()` because they were corrupt and the source was opened
    /// with `skip_corrupt`: each key (or position) and why.
    fn skipped(&self) -> &[SkippedEpisode] {
        &[]
    }
    /// The episodes (positions in `episodes()`) of the named subset the dataset stores:
    /// robomimic's filter keys, RLDS's splits, LeRobot's `splits` of info.json. None when it has
    /// no subset of that name (`info().subsets` lists the names).
    fn subset(&self, name: &str) -> Result<Option<Vec<usize>>, DriverError> {
        let _ = name;
        Ok(None)
    }
    /// The tasks (language instructions) of an episode, in the order they first appear: by
    /// default the distinct values of its language column (RLDS's `language_instruction`);
    /// LeRobot reads its task table instead. Empty where the format stores none.
    fn episode_tasks(&self, index: usize) -> Result<Vec<String>, DriverError> {
        let language = self.info().features.iter().find(|f| {
            f.kind == FeatureKind::Text
                && crate::write_plan::classify(&f.key, f.kind).0 == crate::write_plan::Role::Language
        });
        let Some(feature) = language else { return Ok(vec![]) };
        let episode = self.read_columns(index, &[feature.key.as_str()])?;
        let mut tasks: Vec<String> = Vec::new();
        if let Some(crate::column::Column::Text(rows)) = episode.steps.get(&feature.key) {
            for row in rows {
                if !row.is_empty() && !tasks.contains(row) {
                    tasks.push(row.clone());
                }
            }
        }
        Ok(tasks)
    }
    /// Called once the pipeline has written everything of an episode, so a driver that maps
    /// files can return the pages and keep memory bounded by an episode.
    fn release_episode(&self, index: usize) {
        let _ = index;
    }
}

/// How to open a Source.
#[derive(Clone, Debug, Default)]
pub struct OpenOptions {
    /// Leave corrupt episodes out (counted in `Source::skipped`) instead of failing. Drivers
    /// whose format can tell one episode's corruption from the file's honour it.
    pub skip_corrupt: bool,
    /// The input driver's own options (MCAP: the topic mapping), typed by that driver.
    pub format: FormatOptions,
}

/// An episode a Source left out, and why.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SkippedEpisode {
    pub key: String,
    pub reason: String,
}

/// How a Sink should write.
#[derive(Clone, Debug, Default)]
pub struct SinkOptions {
    /// Keep source episode keys and every frame (`prune --mode mask`) instead of numbering
    /// output episodes afresh.
    pub keep_episode_keys: bool,
    /// Record, per output episode, the source episode and frame range and a sample mask.
    pub record_provenance: bool,
    /// Settings of the run, stored at dataset level where the format has room (JSON).
    pub run_settings: Option<String>,
    /// A language instruction for every episode, for sources that carry none, where the
    /// format has a place for one (`Driver::writes_language`).
    pub language_instruction: Option<String>,
    /// Write each segment's scores in the format's SCIZOR reference layout (robomimic:
    /// `subop_score`, `max_sim`, `max_sim_idx` per demo), replacing any there, so the
    /// reference trainers read them; nothing else is added.
    pub reference_scores: bool,
    /// The output driver's own options (RLDS: name, shard size, image format, unified
    /// actions; LeRobot: version, codec, image storage), typed by that driver.
    pub format: FormatOptions,
    /// The source episodes this output owns when it is one shard of a sharded run
    /// (`--shard`). A recording format keeps what lies between episodes only in the shard
    /// whose episodes it precedes, so the shards' outputs merged hold it once.
    pub owned_episodes: Option<std::ops::Range<usize>>,
    /// How many inputs this output merges (`merge`; 0 and 1 both mean one): a sink that would
    /// mirror its one source's layout (RLDS shard files) lays several out afresh.
    pub merged_inputs: usize,
    /// Write the source's own version of the format where the format has several and none was
    /// asked for (`merge` of LeRobot v2.1 datasets stays v2.1; `convert` migrates to the newest).
    pub keep_source_version: bool,
    /// A train / validation split (`split`): per source episode (by index), whether it is in
    /// the validation split. Each sink names the two splits its format's way (robomimic
    /// `mask/train` and `mask/valid`, RLDS `train` and `val`, LeRobot info.json `splits`).
    pub validation: Option<Vec<bool>>,
    /// Features left out or renamed (`--drop-feature`, `--rename-feature`), checked by the
    /// driver's `check_feature_edits` before the sink was created.
    pub feature_edits: crate::FeatureEdits,
}

/// A driver's own options, carried through the pipeline without the pipeline knowing their
/// type: the CLI parses each driver's typed struct (its clap arguments) and hands the chosen
/// driver its own; the driver takes them back with [`FormatOptions::get`].
#[derive(Clone, Default)]
pub struct FormatOptions(Option<std::sync::Arc<dyn Any + Send + Sync>>);

impl FormatOptions {
    pub fn new<T: Any + Send + Sync>(options: T) -> Self {
        Self(Some(std::sync::Arc::new(options)))
    }

    /// The driver's options of type `T`; its defaults when none were given (a caller that is
    /// not the CLI, or options of another type).
    pub fn get<T: Any + Clone + Default>(&self) -> T {
        self.0.as_ref().and_then(|o| o.downcast_ref::<T>()).cloned().unwrap_or_default()
    }
}

impl std::fmt::Debug for FormatOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "FormatOptions(given)" } else { "FormatOptions(default)" })
    }
}

/// What a Sink wrote.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SinkReport {
    pub episodes: usize,
    pub steps: usize,
    /// Episodes copied as stored bytes, without decoding.
    pub episodes_copied_whole: usize,
}

/// A dataset being written. Segments arrive in output order.
pub trait Sink {
    /// A merge's next input begins (`merge`: the inputs' episodes one after the other, the
    /// first input being the one the sink was created with). A sink that keeps per-input
    /// state (robomimic's filter keys) takes the new input's here; one that cannot combine
    /// inputs says so.
    fn begin_source(&mut self, source: &dyn Source) -> Result<(), DriverError> {
        let _ = source;
        Ok(())
    }
    /// Writes one segment of a source episode as a new episode and returns its key.
    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError>;
    /// Writes all segments of one source episode, in order, and returns their keys. A driver
    /// overrides this when it can serve the segments together cheaper than one by one (each
    /// stored chunk of the source read and decoded once for all of them).
    fn write_episode(&mut self, source: &dyn Source, segments: &[Segment]) -> Result<Vec<String>, DriverError> {
        segments.iter().map(|s| self.write_segment(source, s)).collect()
    }
    /// Writes whatever the sink still holds back (a driver may batch episodes to encode them
    /// in parallel); called once after the last episode, before `finish`.
    fn flush(&mut self, source: &dyn Source) -> Result<(), DriverError> {
        let _ = source;
        Ok(())
    }
    /// Writes dataset-level data (totals, filter keys, indexes) and closes the output.
    fn finish(self: Box<Self>) -> Result<SinkReport, DriverError>;
}

/// A format: everything the CLI needs to read, write and check it.
pub trait Driver: Sync {
    /// The name users type after `--from` / `--to`.
    fn name(&self) -> &'static str;
    fn description(&self) -> &'static str;
    fn probe(&self, path: &Path) -> Probe;
    fn open(&self, path: &Path) -> Result<Box<dyn Source>, DriverError>;
    fn open_with(&self, path: &Path, options: &OpenOptions) -> Result<Box<dyn Source>, DriverError> {
        let _ = options;
        self.open(path)
    }
    /// Creates an output at `path` (a temporary name chosen by the caller, renamed on
    /// success) shaped after `source`.
    fn create(&self, path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Box<dyn Sink>, DriverError>;
    /// Checks the format's invariants and what its loaders rely on beyond them; an empty
    /// list means healthy. An `Err` is for what stops the check itself (an unreadable
    /// path); anything wrong inside the dataset is a finding.
    fn validate(&self, path: &Path) -> Result<Vec<Finding>, DriverError>;
    /// Every kind of finding `validate` can report (docs/validate.md lists them).
    fn checks(&self) -> &'static [Check];
    /// Writes to `output` (a temporary name chosen by the caller, renamed on success) a copy
    /// of `path` with the fixable findings repaired: only what can be recomputed from the
    /// data without loss (statistics, totals, indexes). Formats without such repairs say so.
    fn fix(&self, path: &Path, output: &Path) -> Result<FixReport, DriverError> {
        let _ = output;
        Err(DriverError::new(path, format!("validate --fix: the {} format has no automatic repairs", self.name())))
    }
    /// Whether the format stores `SinkOptions::language_instruction` (a `--language` given for
    /// a format without a place for it is a usage error, not silently dropped).
    fn writes_language(&self) -> bool {
        true
    }
    /// Whether `open_with` honours `OpenOptions::skip_corrupt` (a `--skip-corrupt` given for a
    /// format that cannot tell one episode's corruption from the file's is a usage error).
    fn skips_corrupt(&self) -> bool {
        false
    }
    /// Checks `--drop-feature` / `--rename-feature` for an output of this format from `info`
    /// (a source of the same format; every edited key is one of its features): a required
    /// feature dropped, a new name that breaks the format's naming rules or lands on another
    /// feature. The message names the key. The default: the format takes no feature edits.
    fn check_feature_edits(&self, info: &DatasetInfo, edits: &crate::FeatureEdits) -> Result<(), String> {
        let _ = (info, edits);
        Err(format!("the {} format does not take feature edits", self.name()))
    }
}
