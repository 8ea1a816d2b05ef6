//! The MCAP driver: ROS 2 recordings (and any MCAP) read through the `mcap` crate over a
//! memory map, ROS 2 CDR messages decoded from the schema text in the file.
//!
//! Today a recording is one item: `info` lists its topics, `convert in.mcap out.mcap` rewrites
//! it losslessly and `validate` reads every record. Turning topics into episodes (a mapping
//! of topics to features and a time base) is not built yet, so conversions to other formats
//! and pruning inside a recording refuse with a message saying so.

pub mod cdr;
pub mod records;
pub mod rewrite;
pub mod ros2msg;

use std::any::Any;
use std::path::{Path, PathBuf};

use scizor_episode::{
    DatasetInfo, Driver, DriverError, Episode, EpisodeEntry, EpisodeScores, Probe, Segment, Sink, SinkOptions, SinkReport,
    Source, Violation,
};

use records::{FileSummary, McapFile};

/// The MCAP magic at the start (and end) of every file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

pub struct McapDriver;

pub struct McapSource {
    pub file: McapFile,
    pub summary: FileSummary,
    entries: Vec<EpisodeEntry>,
    info: DatasetInfo,
}

const NO_MAPPING: &str = "turning MCAP topics into episodes needs a topic mapping, which this version does not have yet; \
                          `convert in.mcap out.mcap` (a lossless rewrite) and `info` work";

impl McapSource {
    pub fn open(path: &Path) -> Result<Self, DriverError> {
        let error = |e: records::McapError| DriverError::new(path, e.to_string());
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
        };
        // The whole recording is one item until a mapping cuts it into episodes; its length
        // counts messages.
        let entries = vec![EpisodeEntry { key: stem, len: summary.message_count as usize }];
        Ok(McapSource { file, summary, entries, info })
    }
}

impl Source for McapSource {
    fn info(&self) -> &DatasetInfo {
        &self.info
    }

    fn episodes(&self) -> &[EpisodeEntry] {
        &self.entries
    }

    fn read_episode(&self, _index: usize) -> Result<Episode, DriverError> {
        Err(DriverError::new(self.file.path(), NO_MAPPING))
    }

    fn native_scores(&self, _index: usize) -> Result<Option<EpisodeScores>, DriverError> {
        Ok(None)
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// Writes MCAP from an MCAP source: the whole recording, losslessly.
pub struct McapSink {
    target: PathBuf,
    report: SinkReport,
}

impl Sink for McapSink {
    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        let Some(mcap) = source.as_any().downcast_ref::<McapSource>() else {
            return Err(DriverError::new(&self.target, format!("writing MCAP from {} input: {NO_MAPPING}", source.info().format)));
        };
        if !segment.is_whole_episode() || segment.roles.iter().any(|r| *r != scizor_episode::FrameRole::Sample) {
            return Err(DriverError::new(mcap.file.path(), format!("pruning inside a recording: {NO_MAPPING}")));
        }
        let report = rewrite::rewrite(&mcap.file, &mcap.summary, &self.target, &|_| true)
            .map_err(|e| DriverError::new(&self.target, e.to_string()))?;
        self.report.episodes += 1;
        self.report.steps += report.messages_out as usize;
        self.report.episodes_copied_whole += 1;
        Ok(segment.source_key.clone())
    }

    fn finish(self: Box<Self>) -> Result<SinkReport, DriverError> {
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
        Ok(Box::new(McapSource::open(path)?))
    }

    fn create(&self, path: &Path, source: &dyn Source, _options: &SinkOptions) -> Result<Box<dyn Sink>, DriverError> {
        if source.as_any().downcast_ref::<McapSource>().is_none() {
            return Err(DriverError::new(path, format!("writing MCAP from {} input: {NO_MAPPING}", source.info().format)));
        }
        Ok(Box::new(McapSink { target: path.to_path_buf(), report: SinkReport::default() }))
    }

    fn validate(&self, path: &Path) -> Result<Vec<Violation>, DriverError> {
        let file = match McapFile::open(path) {
            Ok(f) => f,
            Err(e) => return Ok(vec![Violation { episode: None, key: None, message: e.to_string() }]),
        };
        let mut found = Vec::new();
        for record in file.records() {
            if let Err(e) = record {
                found.push(Violation { episode: None, key: None, message: e.to_string() });
                break;
            }
        }
        if let Err(reason) = file.index_status() {
            found.push(Violation { episode: None, key: Some("summary".into()), message: format!("the summary section is not usable: {reason}") });
        }
        Ok(found)
    }
}
