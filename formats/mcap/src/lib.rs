//! The MCAP driver: ROS 2 recordings (and any MCAP) read through the `mcap` crate over a
//! memory map, ROS 2 CDR messages decoded from the schema text in the file.
//!
//! Without a mapping a recording is one item: `info` lists its topics, `convert in.mcap
//! out.mcap` rewrites it losslessly and `validate` reads every record. With `--mapping` its
//! topics become episodes (features, a time base, what an episode is), which convert to the
//! episode formats and prune back into MCAP as a filtered rewrite. Episodes of any other
//! format export to a ROS 2 recording for viewing (`export.rs`).

pub mod cdr;
pub mod episodes;
pub mod error;
pub mod export;
pub mod mapping;
pub mod options;
pub mod records;
pub mod rewrite;
pub mod ros2msg;
pub mod validate;

use std::any::Any;
use std::path::{Path, PathBuf};

use scizor_episode::{
    ActionConvention, ActionInfo, DatasetInfo, Driver, DriverError, Episode, EpisodeEntry, EpisodeScores, FeatureKind,
    FeatureRoles, OpenOptions, Probe, Provenance, Segment, Sink, SinkOptions, SinkReport, Source,
};

use episodes::MappedRecording;
pub use error::McapError;
use mapping::Mapping;
pub use options::{MappingFlags, McapOpenOptions};
use records::{FileSummary, McapFile};
use scizor_episode::{Check, Finding, FixReport};

/// The MCAP magic at the start (and end) of every file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

pub struct McapDriver;

pub struct McapSource {
    pub file: McapFile,
    pub summary: FileSummary,
    /// The episodes a mapping made of the recording, if one was given.
    pub mapped: Option<MappedRecording>,
    entries: Vec<EpisodeEntry>,
    info: DatasetInfo,
}

const NO_MAPPING: &str =
    "turning MCAP topics into episodes needs a topic mapping: pass --mapping FILE (docs/formats/mcap.md)";

impl McapSource {
    pub fn open(path: &Path, options: &OpenOptions) -> Result<Self, DriverError> {
        let error = |e: McapError| e.located(path);
        let file = McapFile::open(path).map_err(error)?;
        let summary = file.summary().map_err(error)?;
        let topics = summary.topic_infos();
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let info = DatasetInfo {
            format: "mcap".into(),
            path: path.to_path_buf(),
            name: stem.clone(),
            fps: None,
            fps_source: "unknown: a recording has no control frequency until a reference topic or fps is chosen".into(),
            features: Vec::new(),
            attributes: vec![
                ("profile".into(), scizor_episode::AttrValue::Text(summary.profile.clone())),
                ("library".into(), scizor_episode::AttrValue::Text(summary.library.clone())),
                ("indexed".into(), scizor_episode::AttrValue::Text(summary.indexed.to_string())),
                ("compression".into(), scizor_episode::AttrValue::Text(summary.chunks.compressions.join(", "))),
                ("metadata_records".into(), scizor_episode::AttrValue::Int(summary.metadata.len() as i64)),
                ("attachments".into(), scizor_episode::AttrValue::Int(summary.attachments.len() as i64)),
            ],
            subsets: Vec::new(),
            size_bytes: file.bytes().len() as u64,
            action: None,
            topics,
            roles: FeatureRoles::default(),
        };
        let mut info = info;
        let own: McapOpenOptions = options.format.get();
        let (mapped, entries) = match own.wants_mapping() {
            true => {
                // Errors about the mapping name its file, or the recording when flags made it.
                let mapping_path = own.mapping.as_deref().unwrap_or(path);
                let mapping = Mapping::resolve(own.mapping.as_deref(), &own.flags)
                    .map_err(|m| DriverError::new(mapping_path, m))?;
                let recording = episodes::plan(&file, &summary, mapping, &stem, options.skip_corrupt)
                    .map_err(|m| DriverError::new(mapping_path, m))?;
                info.fps = recording.fps;
                info.fps_source = match (&recording.mapping.time.reference_topic, recording.mapping.time.fps) {
                    (Some(topic), _) => format!("median rate of the reference topic {topic}"),
                    _ => "the mapping's fps".into(),
                };
                info.features = recording.features.clone();
                // A mapping names features as the user likes: the RLDS or LeRobot spelling of a
                // state, and a camera under `observation/`, play their parts.
                info.roles = FeatureRoles {
                    camera: FeatureRoles::first_camera_under(&info.features, "observation/"),
                    state: ["observation/state", "observation.state"]
                        .iter()
                        .find_map(|k| FeatureRoles::numeric(&info.features, k))
                        .into_iter()
                        .collect(),
                    gripper: None,
                };
                info.action = recording
                    .features
                    .iter()
                    .find(|f| f.key == "action" && f.kind == FeatureKind::Numeric && f.step_shape == [7])
                    .map(|_| ActionInfo { key: "action".into(), convention: ActionConvention::DeltaEef });
                for (feature, dropped) in &recording.gaps {
                    info.attributes.push((format!("gaps/{feature}"), scizor_episode::AttrValue::Int(*dropped as i64)));
                }
                for (feature, bad) in recording.bad_messages.iter().filter(|(_, n)| **n > 0) {
                    info.attributes
                        .push((format!("bad_messages/{feature}"), scizor_episode::AttrValue::Int(*bad as i64)));
                }
                let entries = recording
                    .episodes
                    .iter()
                    .map(|e| EpisodeEntry { key: e.key.clone(), len: e.ticks.len() })
                    .collect();
                (Some(recording), entries)
            }
            // The whole recording is one item until a mapping cuts it into episodes; its
            // length counts messages.
            false => (None, vec![EpisodeEntry { key: stem, len: summary.message_count as usize }]),
        };
        Ok(McapSource { file, summary, mapped, entries, info })
    }
}

impl McapSource {
    fn read_mapped(&self, index: usize, keep: &dyn Fn(&str) -> bool) -> Result<Episode, DriverError> {
        let Some(recording) = &self.mapped else { return Err(DriverError::new(self.file.path(), NO_MAPPING)) };
        let entry =
            self.entries.get(index).ok_or_else(|| DriverError::new(self.file.path(), format!("no episode {index}")))?;
        let steps = episodes::read_columns(&self.file, &self.summary, recording, index, keep)
            .map_err(|(key, m)| DriverError::new(self.file.path(), m).episode(entry.key.clone()).key(key))?;
        let ticks = &recording.episodes[index].ticks;
        let start = ticks.first().copied().unwrap_or(0);
        Ok(Episode {
            key: entry.key.clone(),
            len: ticks.len(),
            steps,
            provenance: Provenance {
                source_file: self.file.path().to_path_buf(),
                source_key: entry.key.clone(),
                source_start: 0,
                source_end: ticks.len(),
            },
            fps: recording.fps,
            timestamps: Some(ticks.iter().map(|t| (t - start) as f64 / 1e9).collect()),
            ..Default::default()
        })
    }

    /// Log-time ranges `[from, to)` of the frames a plan leaves out: a removed run of frames
    /// runs from its first tick to the next kept tick (or the episode's end).
    fn removed_ranges(&self, kept: &[(usize, Vec<(usize, usize)>)]) -> Vec<(u64, u64)> {
        let Some(recording) = &self.mapped else { return Vec::new() };
        let mut covered: Vec<Vec<bool>> = recording.episodes.iter().map(|e| vec![false; e.ticks.len()]).collect();
        for (index, segments) in kept {
            for (start, end) in segments {
                covered[*index][*start..*end].iter_mut().for_each(|c| *c = true);
            }
        }
        let mut ranges = Vec::new();
        for (episode, covered) in recording.episodes.iter().zip(&covered) {
            let mut frame = 0;
            while frame < covered.len() {
                if covered[frame] {
                    frame += 1;
                    continue;
                }
                let run_start = frame;
                while frame < covered.len() && !covered[frame] {
                    frame += 1;
                }
                let to = episode.ticks.get(frame).copied().unwrap_or(episode.end_ns);
                ranges.push((episode.ticks[run_start], to));
            }
        }
        ranges.sort_unstable();
        ranges
    }
}

impl Source for McapSource {
    fn info(&self) -> &DatasetInfo {
        &self.info
    }

    fn episodes(&self) -> &[EpisodeEntry] {
        &self.entries
    }

    fn read_episode(&self, index: usize) -> Result<Episode, DriverError> {
        self.read_mapped(index, &|_| true)
    }

    fn read_columns(&self, index: usize, keys: &[&str]) -> Result<Episode, DriverError> {
        self.read_mapped(index, &|name| keys.contains(&name))
    }

    fn native_scores(&self, _index: usize) -> Result<Option<EpisodeScores>, DriverError> {
        Ok(None)
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// Writes MCAP from an MCAP source: the whole recording with every record kept, except, for a
/// pruned plan, the messages of every topic whose log time falls in a removed range.
pub struct McapSink {
    target: PathBuf,
    /// Frame ranges the plan keeps, per source episode (of the input being written).
    kept: Vec<(usize, Vec<(usize, usize)>)>,
    report: SinkReport,
    /// The output, started at the first input's flush; a merge adds each input in turn.
    rewriter: Option<rewrite::Rewriter>,
    owned: Option<std::ops::Range<usize>>,
}

impl McapSink {
    /// The log times a shard's output covers: from its first episode's start (the start of
    /// time for shard 0) to the next shard's first episode's start (the end of time for the
    /// last), so what lies between episodes lands in exactly one shard.
    fn owned_times(&self, mcap: &McapSource) -> (u64, u64) {
        let (Some(owned), Some(recording)) = (&self.owned, &mcap.mapped) else { return (0, u64::MAX) };
        let n = recording.episodes.len();
        // Where shard boundaries fall: before episode i (0 for the first, the end of time
        // after the last), so an empty shard [i, i) covers nothing.
        let boundary = |i: usize| match i {
            0 => 0,
            i if i >= n => u64::MAX,
            i => recording.episodes[i].start_ns,
        };
        (boundary(owned.start), boundary(owned.end))
    }
}

impl Sink for McapSink {
    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        let Some(mcap) = source.as_any().downcast_ref::<McapSource>() else {
            return Err(DriverError::new(
                &self.target,
                format!("writing MCAP from {} input: {NO_MAPPING}", source.info().format),
            ));
        };
        let cut = !segment.is_whole_episode() || segment.roles.contains(&scizor_episode::FrameRole::Removed);
        if cut && mcap.mapped.is_none() {
            return Err(DriverError::new(mcap.file.path(), format!("pruning inside a recording: {NO_MAPPING}")));
        }
        match self.kept.last_mut() {
            Some((index, ranges)) if *index == segment.source_index => ranges.push((segment.start, segment.end)),
            _ => self.kept.push((segment.source_index, vec![(segment.start, segment.end)])),
        }
        self.report.episodes += 1;
        self.report.steps += segment.len();
        self.report.episodes_copied_whole += usize::from(!cut);
        Ok(segment.source_key.clone())
    }

    fn flush(&mut self, source: &dyn Source) -> Result<(), DriverError> {
        let Some(mcap) = source.as_any().downcast_ref::<McapSource>() else { return Ok(()) };
        let removed = mcap.removed_ranges(&std::mem::take(&mut self.kept));
        let (from, to) = self.owned_times(mcap);
        let keep = |message: &records::MessageView| {
            let at = removed.partition_point(|(from, _)| *from <= message.log_time);
            (from..to).contains(&message.log_time) && (at == 0 || message.log_time >= removed[at - 1].1)
        };
        let fail = |e: McapError| e.located(&self.target);
        if self.rewriter.is_none() {
            self.rewriter = Some(rewrite::Rewriter::create(&mcap.summary, &self.target).map_err(fail)?);
        }
        if let Some(rewriter) = self.rewriter.as_mut() {
            rewriter.add(&mcap.file, &mcap.summary, &keep).map_err(fail)?;
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<SinkReport, DriverError> {
        if let Some(rewriter) = self.rewriter {
            rewriter.finish().map_err(|e| e.located(&self.target))?;
        }
        Ok(self.report)
    }
}

impl Driver for McapDriver {
    fn name(&self) -> &'static str {
        "mcap"
    }

    fn description(&self) -> &'static str {
        "MCAP recording (ROS 2 rosbag2, Foxglove; .mcap)"
    }

    fn probe(&self, path: &Path) -> Probe {
        if path.is_file() {
            let mut head = [0u8; 8];
            let ok = std::fs::File::open(path).and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head)).is_ok();
            return if ok && &head == MAGIC { Probe::Yes } else { Probe::No };
        }
        match path.extension().and_then(|e| e.to_str()) {
            Some("mcap") => Probe::Maybe,
            _ => Probe::No,
        }
    }

    fn open(&self, path: &Path) -> Result<Box<dyn Source>, DriverError> {
        self.open_with(path, &OpenOptions::default())
    }

    fn open_with(&self, path: &Path, options: &OpenOptions) -> Result<Box<dyn Source>, DriverError> {
        Ok(Box::new(McapSource::open(path, options)?))
    }

    fn create(&self, path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Box<dyn Sink>, DriverError> {
        if source.as_any().downcast_ref::<McapSource>().is_none() {
            // Episodes of another format: a ROS 2 recording for viewing (export.rs).
            return Ok(Box::new(export::ExportSink::create(path, source, options)?));
        }
        Ok(Box::new(McapSink {
            target: path.to_path_buf(),
            kept: Vec::new(),
            report: SinkReport::default(),
            rewriter: None,
            owned: options.owned_episodes.clone(),
        }))
    }

    /// Leaves out messages that do not match their schema.
    fn skips_corrupt(&self) -> bool {
        true
    }

    fn validate(&self, path: &Path) -> Result<Vec<Finding>, DriverError> {
        validate::validate(path)
    }

    fn checks(&self) -> &'static [Check] {
        validate::CHECKS
    }

    /// Rebuilds the summary section, indexes and statistics from the records.
    fn fix(&self, path: &Path, output: &Path) -> Result<FixReport, DriverError> {
        validate::fix(path, output)
    }

    /// A ROS 2 export has no place for a dataset-wide instruction (its text columns become
    /// String topics), and a rewrite keeps the recording's messages as they are.
    fn writes_language(&self) -> bool {
        false
    }
}
