//! Record-level MCAP reading over a memory map.
//!
//! [`McapFile`] maps a file (never reads it into memory as a whole) and offers four views:
//!
//! * [`McapFile::records`]: every record in file order, chunk contents flattened inline
//!   (decompressed: none / zstd / lz4) and MessageIndex records left out: the form of the
//!   foxglove conformance suite's expected reader output. A streaming scan that needs neither
//!   a summary nor an end magic; a damaged tail ends the iteration with an error.
//! * [`McapFile::summary`]: schemas, channels (also those that only appear in the summary or
//!   have no messages), per-channel counts and first/last log_time, metadata, attachments,
//!   header, chunk compression and sizes, statistics. Taken from the summary section when it is
//!   present and consistent ([`FileSummary::indexed`]), from a linear scan otherwise.
//! * [`McapFile::topic_infos`]: one [`TopicInfo`] per topic (what `info FILE.mcap --json` prints).
//! * [`McapFile::messages`]: messages in file order with topic and `[start, end)` log-time
//!   filters, read through the chunk indexes when the summary is usable, linearly otherwise.
//!
//! Record framing (opcode, length, bounds) is done here over the mapped bytes, so that every
//! error names the file and a byte offset, and records outside compressed chunks borrow from
//! the map. Record bodies are parsed with [`mcap::parse_record`]; compressed chunks are
//! decompressed here (zstd, lz4; size and CRC checked, memory reserved only as far as the
//! compressed bytes could expand) and their records framed like the file's.

use std::borrow::Cow;
use std::collections::{BTreeMap, BTreeSet, HashMap, HashSet};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use mcap::records::{op, ChunkHeader, ChunkIndex};
use memmap2::Mmap;

use crate::error::McapError;

mod chunk;
mod index;
mod linear;
mod messages;
mod verify;

pub(crate) use chunk::crc32;
use chunk::*;
use index::*;
use linear::*;
pub use messages::MessageCursor;
use messages::*;

pub use mcap::records::{Record, Statistics};

/// The 8 magic bytes at both ends of an MCAP file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// opcode (1) + record length (8).
const FRAME_HEADER: usize = 9;
/// How the reasons begin why a summary section that is intact (no CRC or offset is wrong)
/// still cannot drive indexed reading: MCAP lets writers leave out what this reader needs
/// (repeated schemas and channels, chunk indexes, statistics), so it is not damage.
pub const INCOMPLETE_SUMMARY: &str = "the summary is incomplete: ";
/// Footer record: frame header + summary_start (8) + summary_offset_start (8) + summary_crc (4).
const FOOTER_RECORD_LEN: usize = FRAME_HEADER + 20;

// ---------------------------------------------------------------------------------------------
// Public data types

/// One record as read by [`McapFile::records`].
#[derive(Debug)]
pub struct RecordView<'a> {
    /// File offset of the record's opcode byte. For a record inside a compressed chunk (whose
    /// position in the file does not exist) it is the offset of the enclosing Chunk record.
    pub offset: u64,
    /// For a record from inside a chunk: the file offset of the Chunk record.
    pub chunk_offset: Option<u64>,
    /// The parsed record. Byte fields borrow from the memory map, except for records from
    /// compressed chunks, which own their decompressed bytes.
    pub record: Record<'a>,
}

impl RecordView<'_> {
    pub fn opcode(&self) -> u8 {
        self.record.opcode()
    }
}

/// A Schema record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaInfo {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A Channel record, linked to its schema (`None` for schema id 0 or a schema the file does
/// not define).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub schema_id: u16,
    pub metadata: BTreeMap<String, String>,
    pub schema: Option<Arc<SchemaInfo>>,
}

impl ChannelInfo {
    /// The schema name, `""` for schemaless channels.
    pub fn schema_name(&self) -> &str {
        self.schema.as_ref().map_or("", |s| s.name.as_str())
    }
}

/// A channel with its message count and log-time range (`None` without messages).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSummary {
    pub channel: Arc<ChannelInfo>,
    pub message_count: u64,
    pub first_log_time_ns: Option<u64>,
    pub last_log_time_ns: Option<u64>,
}

/// A Metadata record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MetadataInfo {
    /// File offset of the Metadata record.
    pub offset: u64,
    pub name: String,
    pub metadata: BTreeMap<String, String>,
}

/// An Attachment (its data stays in the file; see [`McapFile::attachment_data`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttachmentInfo {
    /// File offset of the Attachment record.
    pub offset: u64,
    pub name: String,
    pub media_type: String,
    pub log_time: u64,
    pub create_time: u64,
    pub data_len: u64,
}

/// The chunks of a file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ChunkSummary {
    pub count: usize,
    /// Distinct compression names in order of first appearance (`""` = uncompressed).
    pub compressions: Vec<String>,
    /// The uncompressed size of the first chunk: the best guess at the writer's chunk size
    /// target (writers close a chunk once it reaches the target, so later chunks are similar
    /// and the last one is usually smaller).
    pub target_chunk_size: Option<u64>,
    /// Per chunk, in file order.
    pub uncompressed_sizes: Vec<u64>,
    pub compressed_sizes: Vec<u64>,
}

/// What [`McapFile::summary`] found.
#[derive(Debug, Clone)]
pub struct FileSummary {
    /// True when read from the summary section (chunk, attachment and metadata indexes,
    /// statistics), false when from a linear scan of the file.
    pub indexed: bool,
    /// Why the linear scan was used, and anything tolerated (e.g. a truncated tail).
    pub notes: Vec<String>,
    pub profile: String,
    pub library: String,
    /// Sorted by id.
    pub schemas: Vec<Arc<SchemaInfo>>,
    /// Sorted by id; every channel of the file, with or without messages.
    pub channels: Vec<ChannelSummary>,
    /// In file order.
    pub metadata: Vec<MetadataInfo>,
    /// In file order.
    pub attachments: Vec<AttachmentInfo>,
    pub chunks: ChunkSummary,
    /// The file's Statistics record as stored, if it has one (and it could be read).
    pub statistics: Option<Statistics>,
    /// Counted (not copied from `statistics`).
    pub message_count: u64,
    pub message_start_time_ns: Option<u64>,
    pub message_end_time_ns: Option<u64>,
}

/// One topic, as printed by `info FILE.mcap --json`: the neutral model's type, so `info`
/// shows it without knowing MCAP.
pub use scizor_episode::TopicInfo;

impl FileSummary {
    /// One entry per topic, sorted by topic. A topic carried by several channels (allowed by
    /// MCAP, e.g. after a merge) gets one entry: counts summed, the earliest first and latest
    /// last log time; schema name and message encoding are those of its lowest channel id.
    pub fn topic_infos(&self) -> Vec<TopicInfo> {
        let mut by_topic: BTreeMap<&str, TopicInfo> = BTreeMap::new();
        // self.channels is sorted by id, so the first channel seen for a topic is its lowest.
        for ch in &self.channels {
            let entry = by_topic.entry(ch.channel.topic.as_str()).or_insert_with(|| TopicInfo {
                topic: ch.channel.topic.clone(),
                schema_name: ch.channel.schema_name().to_string(),
                message_encoding: ch.channel.message_encoding.clone(),
                message_count: 0,
                first_log_time_ns: None,
                last_log_time_ns: None,
            });
            entry.message_count += ch.message_count;
            entry.first_log_time_ns = min_opt(entry.first_log_time_ns, ch.first_log_time_ns);
            entry.last_log_time_ns = max_opt(entry.last_log_time_ns, ch.last_log_time_ns);
        }
        by_topic.into_values().collect()
    }

    /// The channel with this id.
    pub fn channel(&self, id: u16) -> Option<&ChannelSummary> {
        self.channels.binary_search_by_key(&id, |c| c.channel.id).ok().map(|i| &self.channels[i])
    }
}

/// Which messages [`McapFile::messages`] yields. The default yields all.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MessageFilter {
    /// Only these topics (`None` = all).
    pub topics: Option<BTreeSet<String>>,
    /// Only log_time >= start.
    pub start_ns: Option<u64>,
    /// Only log_time < end.
    pub end_ns: Option<u64>,
}

impl MessageFilter {
    pub fn all() -> Self {
        Self::default()
    }
    /// Adds a topic to the topic set (the first call turns topic filtering on).
    pub fn topic(mut self, topic: impl Into<String>) -> Self {
        self.topics.get_or_insert_with(BTreeSet::new).insert(topic.into());
        self
    }
    pub fn topics<I: IntoIterator<Item = S>, S: Into<String>>(mut self, topics: I) -> Self {
        let set = self.topics.get_or_insert_with(BTreeSet::new);
        set.extend(topics.into_iter().map(Into::into));
        self
    }
    /// Log times in `[start_ns, end_ns)`.
    pub fn time_range(mut self, start_ns: Option<u64>, end_ns: Option<u64>) -> Self {
        self.start_ns = start_ns;
        self.end_ns = end_ns;
        self
    }
    fn time_ok(&self, t: u64) -> bool {
        self.start_ns.is_none_or(|s| t >= s) && self.end_ns.is_none_or(|e| t < e)
    }
    fn topic_ok(&self, topic: &str) -> bool {
        self.topics.as_ref().is_none_or(|t| t.contains(topic))
    }
    /// Whether a chunk holding messages in `[first, last]` (inclusive) can hold a match.
    fn range_overlaps(&self, first: u64, last: u64) -> bool {
        self.start_ns.is_none_or(|s| last >= s) && self.end_ns.is_none_or(|e| first < e)
    }
}

/// One message, as yielded by [`McapFile::messages`].
#[derive(Debug, Clone)]
pub struct MessageView<'a> {
    pub channel: Arc<ChannelInfo>,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    /// Borrowed from the memory map unless the message came from a compressed chunk.
    pub data: Cow<'a, [u8]>,
    /// File offset of the Message record (of its chunk, for compressed chunks).
    pub offset: u64,
}

impl<'a> MessageView<'a> {
    fn new(
        channel: &Arc<ChannelInfo>,
        header: &mcap::records::MessageHeader,
        data: Cow<'a, [u8]>,
        offset: u64,
    ) -> Self {
        MessageView {
            channel: channel.clone(),
            sequence: header.sequence,
            log_time: header.log_time,
            publish_time: header.publish_time,
            data,
            offset,
        }
    }

    pub fn channel_id(&self) -> u16 {
        self.channel.id
    }
    pub fn topic(&self) -> &str {
        &self.channel.topic
    }
}

// ---------------------------------------------------------------------------------------------
// The file

/// A memory-mapped MCAP file.
pub struct McapFile {
    path: PathBuf,
    map: Mmap,
    /// The validated summary section, or why it cannot be used.
    index: OnceLock<Result<Arc<Index>, String>>,
}

impl std::fmt::Debug for McapFile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapFile").field("path", &self.path).field("len", &self.map.len()).finish_non_exhaustive()
    }
}

impl McapFile {
    /// Maps the file and checks the leading magic.
    ///
    /// The file must not be modified or truncated by another process while it is mapped.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, McapError> {
        let path = path.as_ref().to_path_buf();
        let io = |source| McapError::Io { path: path.clone(), source };
        let file = File::open(&path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        if len < MAGIC.len() as u64 {
            return Err(McapError::BadMagic {
                path,
                offset: 0,
                detail: format!("file has {len} bytes, fewer than the 8-byte magic"),
            });
        }
        // SAFETY: read-only map; the documented contract is that the file is not modified
        // while mapped (the same contract as every mmap-based reader).
        let map = unsafe { Mmap::map(&file) }.map_err(io)?;
        if &map[..8] != MAGIC {
            return Err(McapError::BadMagic {
                path,
                offset: 0,
                detail: format!("leading bytes {:02x?} are not the MCAP magic", &map[..8]),
            });
        }
        Ok(Self { path, map, index: OnceLock::new() })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The mapped bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.map
    }

    /// Every record in file order: chunk contents inline (decompressed) in place of the Chunk
    /// record, MessageIndex records left out (their offsets point into chunks that are no
    /// longer there), everything else (Header, Schema, Channel, Message, Attachment, Metadata,
    /// DataEnd, summary records, Footer, unknown/private opcodes) as stored.
    ///
    /// Needs no summary and no end magic: a file cut off anywhere yields its complete records
    /// and then one [`McapError::Truncated`]. The iteration stops after the first error.
    pub fn records(&self) -> impl Iterator<Item = Result<RecordView<'_>, McapError>> + '_ {
        Records::new(self)
    }

    /// The file's schemas, channels, counts, metadata, attachments, chunks and statistics,
    /// from the summary section when it is usable, otherwise from a linear scan (see
    /// [`FileSummary::indexed`] and [`FileSummary::notes`]). The linear scan reads as far as
    /// the file is readable: a truncated tail is noted, not an error; corrupt records are
    /// errors.
    pub fn summary(&self) -> Result<FileSummary, McapError> {
        match self.index() {
            Ok(index) => self.indexed_summary(&index),
            Err(reason) => self.linear_summary(reason),
        }
    }

    /// [`FileSummary::topic_infos`] of [`McapFile::summary`].
    pub fn topic_infos(&self) -> Result<Vec<TopicInfo>, McapError> {
        Ok(self.summary()?.topic_infos())
    }

    /// The messages that pass `filter`, in file order. Through the chunk indexes (skipping
    /// chunks outside the time range or without a wanted channel) when the summary section is
    /// usable, else a linear scan of the data section (which ends at DataEnd, so a damaged or
    /// missing summary does not matter).
    pub fn messages(&self, filter: &MessageFilter) -> impl Iterator<Item = Result<MessageView<'_>, McapError>> + '_ {
        match self.index() {
            Ok(index) => Messages::Indexed(IndexedMessages::new(self, index, filter.clone())),
            Err(_) => Messages::Linear(LinearMessages::new(self, filter.clone())),
        }
    }

    /// The same messages as [`McapFile::messages`], in the same order with the same checks,
    /// through a lending cursor: each [`MessageView`] borrows its data from the memory map or
    /// from the cursor's decompression buffer (reused from chunk to chunk) instead of owning a
    /// copy, so it lives until the next [`MessageCursor::next`]. zstd and lz4 chunks are
    /// decompressed whole into that buffer and their CRC checked before their first message
    /// is yielded (a damaged chunk fails before any of its messages, where
    /// [`McapFile::messages`] yields the messages before the damage first).
    pub fn message_cursor(&self, filter: &MessageFilter) -> MessageCursor<'_> {
        let inner = match self.index() {
            Ok(index) => CursorInner::Indexed(IndexedCursor::new(self, index, filter.clone())),
            Err(_) => CursorInner::Other(Messages::Linear(LinearMessages::new(self, filter.clone()))),
        };
        MessageCursor { inner }
    }

    /// Like [`McapFile::messages`], but always by a linear scan.
    pub fn messages_linear(
        &self,
        filter: &MessageFilter,
    ) -> impl Iterator<Item = Result<MessageView<'_>, McapError>> + '_ {
        Messages::Linear(LinearMessages::new(self, filter.clone()))
    }

    /// [`McapFile::summary`] by a linear scan of the whole file, whatever its summary section
    /// says: what the records hold, for `validate` to compare the summary with and for a
    /// rewrite that must not trust it.
    pub fn linear_summary_of_records(&self) -> Result<FileSummary, McapError> {
        self.linear_summary("a linear scan was asked for".into())
    }

    /// Whether the summary section is usable for indexed reading; `Err` gives the reason not.
    pub fn index_status(&self) -> Result<(), String> {
        self.index().map(|_| ())
    }

    /// The data of the attachment at `info.offset`.
    pub fn attachment_data(&self, info: &AttachmentInfo) -> Result<&[u8], McapError> {
        let (opcode, body, _) = self.frame_at(info.offset as usize, self.map.len())?;
        match self.parse(opcode, body, info.offset)? {
            Record::Attachment { data: Cow::Borrowed(d), .. } => Ok(d),
            _ => Err(self.malformed(info.offset, "no Attachment record at this offset".into())),
        }
    }

    // --- internals -----------------------------------------------------------------------

    fn malformed(&self, offset: u64, detail: String) -> McapError {
        McapError::Malformed { path: self.path.clone(), offset, detail }
    }

    fn truncated(&self, offset: u64, detail: String) -> McapError {
        McapError::Truncated { path: self.path.clone(), offset, detail }
    }

    fn parse<'a>(&self, opcode: u8, body: &'a [u8], offset: u64) -> Result<Record<'a>, McapError> {
        if opcode == op::ATTACHMENT && !attachment_fits(body) {
            return Err(self.malformed(offset, "Attachment record too short for its name, media type and data".into()));
        }
        mcap::parse_record(opcode, body).map_err(|source| McapError::Record {
            path: self.path.clone(),
            offset,
            what: format!("{} record", opcode_name(opcode)),
            source,
        })
    }

    /// Reads the record frame at `pos` of the file, which must end by `limit`. Returns the
    /// opcode, the body and the position after the record.
    fn frame_at(&self, pos: usize, limit: usize) -> Result<(u8, &[u8], usize), McapError> {
        let buf = &self.map[..limit.min(self.map.len())];
        match frame(buf, pos) {
            Ok(f) => Ok(f),
            Err(FrameFault::Short(detail)) => Err(self.truncated(pos as u64, detail)),
            Err(FrameFault::Bad(detail)) => Err(self.malformed(pos as u64, detail)),
        }
    }

    /// File offset of a slice borrowed from the map.
    fn offset_of(&self, slice: &[u8]) -> u64 {
        (slice.as_ptr() as usize - self.map.as_ptr() as usize) as u64
    }

    fn header(&self) -> Result<mcap::records::Header, McapError> {
        let (opcode, body, _) = self.frame_at(8, self.map.len())?;
        match self.parse(opcode, body, 8)? {
            Record::Header(h) => Ok(h),
            other => Err(self.malformed(8, format!("first record is {}, not Header", opcode_name(other.opcode())))),
        }
    }

    fn index(&self) -> Result<Arc<Index>, String> {
        self.index.get_or_init(|| Index::load(self).map(Arc::new)).clone()
    }

    fn indexed_summary(&self, index: &Index) -> Result<FileSummary, McapError> {
        let header = self.header()?;
        let mut metadata = Vec::new();
        for mi in &index.summary.metadata_indexes {
            let (opcode, body, _) = self.frame_at(mi.offset as usize, self.map.len())?;
            match self.parse(opcode, body, mi.offset)? {
                Record::Metadata(m) => {
                    metadata.push(MetadataInfo { offset: mi.offset, name: m.name, metadata: m.metadata })
                }
                _ => {
                    return Err(
                        self.malformed(mi.offset, "MetadataIndex points to a record that is not Metadata".into())
                    )
                }
            }
        }
        let attachments = index
            .summary
            .attachment_indexes
            .iter()
            .map(|a| AttachmentInfo {
                offset: a.offset,
                name: a.name.clone(),
                media_type: a.media_type.clone(),
                log_time: a.log_time,
                create_time: a.create_time,
                data_len: a.data_size,
            })
            .collect();
        let mut chunks = ChunkSummary::default();
        for ci in &index.chunk_indexes {
            chunks.add(&ci.compression, ci.uncompressed_size, ci.compressed_size);
        }
        let channels = index
            .channels
            .values()
            .map(|c| {
                let st = index.stats.get(&c.id).copied().unwrap_or_default();
                ChannelSummary {
                    channel: c.clone(),
                    message_count: st.count,
                    first_log_time_ns: st.first,
                    last_log_time_ns: st.last,
                }
            })
            .collect();
        let mut s = FileSummary {
            indexed: true,
            notes: Vec::new(),
            profile: header.profile,
            library: header.library,
            schemas: index.schemas.values().cloned().collect(),
            channels,
            metadata,
            attachments,
            chunks,
            statistics: index.summary.stats.clone(),
            message_count: 0,
            message_start_time_ns: None,
            message_end_time_ns: None,
        };
        s.compute_totals();
        Ok(s)
    }

    fn linear_summary(&self, reason: String) -> Result<FileSummary, McapError> {
        let mut notes = vec![format!("summary section not used: {reason}; read linearly")];
        let mut header: Option<mcap::records::Header> = None;
        let mut schemas: BTreeMap<u16, Arc<SchemaInfo>> = BTreeMap::new();
        let mut channel_recs: BTreeMap<u16, mcap::records::Channel> = BTreeMap::new();
        let mut stats: HashMap<u16, ChanStats> = HashMap::new();
        let mut metadata = Vec::new();
        let mut attachments = Vec::new();
        let mut chunks = ChunkSummary::default();
        let mut statistics = None;
        let mut seen_data_end = false;

        let mut records = Records::new(self);
        records.report_chunks = true;
        for item in records {
            let view = match item {
                Ok(v) => v,
                Err(e) if e.is_truncation() => {
                    let place = if seen_data_end { "summary section" } else { "data section" };
                    notes.push(format!("{place} is truncated: {e}"));
                    break;
                }
                Err(e) => return Err(e),
            };
            let offset = view.offset;
            match view.record {
                Record::Header(h) if header.is_none() => header = Some(h),
                Record::Schema { header: h, data } => {
                    if let Some(prev) = schemas.get(&h.id) {
                        if prev.name != h.name || prev.encoding != h.encoding || prev.data != *data {
                            notes.push(format!(
                                "byte {offset}: schema {} redefined with other content; kept the first",
                                h.id
                            ));
                        }
                        continue;
                    }
                    schemas.insert(
                        h.id,
                        Arc::new(SchemaInfo { id: h.id, name: h.name, encoding: h.encoding, data: data.into_owned() }),
                    );
                }
                Record::Channel(c) => {
                    if let Some(prev) = channel_recs.get(&c.id) {
                        if *prev != c {
                            notes.push(format!(
                                "byte {offset}: channel {} redefined with other content; kept the first",
                                c.id
                            ));
                        }
                        continue;
                    }
                    channel_recs.insert(c.id, c);
                }
                Record::Message { header: h, .. } => {
                    if !channel_recs.contains_key(&h.channel_id) {
                        return Err(McapError::UnknownChannel {
                            path: self.path.clone(),
                            offset,
                            channel_id: h.channel_id,
                            sequence: h.sequence,
                        });
                    }
                    stats.entry(h.channel_id).or_default().add(h.log_time);
                }
                Record::Chunk { header: h, .. } => {
                    chunks.add(&h.compression, h.uncompressed_size, h.compressed_size);
                }
                Record::Attachment { header: h, data, .. } => attachments.push(AttachmentInfo {
                    offset,
                    name: h.name,
                    media_type: h.media_type,
                    log_time: h.log_time,
                    create_time: h.create_time,
                    data_len: data.len() as u64,
                }),
                Record::Metadata(m) => metadata.push(MetadataInfo { offset, name: m.name, metadata: m.metadata }),
                Record::Statistics(st) => statistics = Some(st),
                Record::DataEnd(_) if view.chunk_offset.is_none() => seen_data_end = true,
                _ => {}
            }
        }
        let header = header.ok_or_else(|| self.malformed(8, "no Header record".into()))?;
        let channels = channel_recs
            .into_values()
            .map(|c| {
                let st = stats.get(&c.id).copied().unwrap_or_default();
                ChannelSummary {
                    channel: Arc::new(link_channel(c, &schemas)),
                    message_count: st.count,
                    first_log_time_ns: st.first,
                    last_log_time_ns: st.last,
                }
            })
            .collect();
        let mut s = FileSummary {
            indexed: false,
            notes,
            profile: header.profile,
            library: header.library,
            schemas: schemas.into_values().collect(),
            channels,
            metadata,
            attachments,
            chunks,
            statistics,
            message_count: 0,
            message_start_time_ns: None,
            message_end_time_ns: None,
        };
        s.compute_totals();
        Ok(s)
    }
}

impl FileSummary {
    fn compute_totals(&mut self) {
        self.message_count = self.channels.iter().map(|c| c.message_count).sum();
        self.message_start_time_ns = self.channels.iter().fold(None, |a, c| min_opt(a, c.first_log_time_ns));
        self.message_end_time_ns = self.channels.iter().fold(None, |a, c| max_opt(a, c.last_log_time_ns));
    }
}

impl ChunkSummary {
    fn add(&mut self, compression: &str, uncompressed: u64, compressed: u64) {
        if self.count == 0 {
            self.target_chunk_size = Some(uncompressed);
        }
        self.count += 1;
        if !self.compressions.iter().any(|c| c == compression) {
            self.compressions.push(compression.to_string());
        }
        self.uncompressed_sizes.push(uncompressed);
        self.compressed_sizes.push(compressed);
    }
}

fn link_channel(c: mcap::records::Channel, schemas: &BTreeMap<u16, Arc<SchemaInfo>>) -> ChannelInfo {
    ChannelInfo {
        id: c.id,
        schema: if c.schema_id == 0 { None } else { schemas.get(&c.schema_id).cloned() },
        topic: c.topic,
        message_encoding: c.message_encoding,
        schema_id: c.schema_id,
        metadata: c.metadata,
    }
}

fn min_opt(a: Option<u64>, b: Option<u64>) -> Option<u64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

fn max_opt(a: Option<u64>, b: Option<u64>) -> Option<u64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.max(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct ChanStats {
    count: u64,
    first: Option<u64>,
    last: Option<u64>,
}

impl ChanStats {
    fn add(&mut self, t: u64) {
        self.count += 1;
        self.first = Some(self.first.map_or(t, |f| f.min(t)));
        self.last = Some(self.last.map_or(t, |l| l.max(t)));
    }
}

pub(crate) fn opcode_name(op: u8) -> &'static str {
    match op {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "MessageIndex",
        op::CHUNK_INDEX => "ChunkIndex",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "AttachmentIndex",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "MetadataIndex",
        op::SUMMARY_OFFSET => "SummaryOffset",
        op::DATA_END => "DataEnd",
        0x80..=0xff => "private",
        _ => "unknown",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_known_values() {
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        let long: Vec<u8> = (0..1000u32).map(|i| (i * 7 + 3) as u8).collect();
        let mut slow = !0u32;
        for &b in &long {
            slow = CRC_TABLE[0][((slow ^ b as u32) & 0xff) as usize] ^ (slow >> 8);
        }
        assert_eq!(crc32(&long), !slow);
    }

    /// `message_cursor` yields what `messages` yields, on every MCAP fixture; where `messages`
    /// fails, the cursor fails too (maybe earlier: it checks a chunk's CRC before its first
    /// message).
    #[test]
    fn cursor_matches_messages_on_fixtures() {
        let root = match std::env::var_os("SCIZOR_FIXTURES") {
            Some(p) => PathBuf::from(p),
            None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures"),
        }
        .join("mcap");
        let mut files = Vec::new();
        let mut dirs = vec![root.clone()];
        while let Some(d) = dirs.pop() {
            let Ok(rd) = std::fs::read_dir(&d) else {
                continue;
            };
            for e in rd.flatten() {
                let p = e.path();
                if p.is_dir() {
                    dirs.push(p);
                } else if p.extension().is_some_and(|x| x == "mcap") {
                    files.push(p);
                }
            }
        }
        assert!(!files.is_empty(), "no MCAP fixtures under {}", root.display());
        type Row = (u16, u32, u64, u64, Vec<u8>, u64);
        let row = |m: &MessageView| -> Row {
            (m.channel.id, m.sequence, m.log_time, m.publish_time, m.data.to_vec(), m.offset)
        };
        for path in &files {
            let Ok(file) = McapFile::open(path) else {
                continue;
            };
            let filters = [MessageFilter::all(), MessageFilter::all().time_range(Some(1), Some(u64::MAX / 2))];
            for filter in &filters {
                let (mut want, mut want_err) = (Vec::new(), false);
                for m in file.messages(filter) {
                    match m {
                        Ok(m) => want.push(row(&m)),
                        Err(_) => {
                            want_err = true;
                            break;
                        }
                    }
                }
                let (mut got, mut got_err) = (Vec::new(), false);
                let mut cursor = file.message_cursor(filter);
                while let Some(m) = cursor.next() {
                    match m {
                        Ok(m) => got.push(row(&m)),
                        Err(_) => {
                            got_err = true;
                            break;
                        }
                    }
                }
                let p = path.display();
                assert_eq!(want_err, got_err, "{p}: error from messages {want_err}, cursor {got_err}");
                if want_err {
                    assert!(want.starts_with(&got), "{p}: cursor is not a prefix of messages");
                } else {
                    assert!(want == got, "{p}: cursor and messages differ");
                }
            }
        }
    }

    /// A recording of one zstd chunk whose header claims `claim` uncompressed bytes.
    fn chunk_claiming(claim: u64) -> tempfile::NamedTempFile {
        let mut bytes = Vec::new();
        {
            let mut writer = mcap::WriteOptions::new()
                .compression(Some(mcap::Compression::Zstd))
                .create(std::io::Cursor::new(&mut bytes))
                .unwrap();
            let channel = writer.add_channel(0, "/t", "json", &Default::default()).unwrap();
            for i in 0..10u64 {
                let header = mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: i as u32,
                    log_time: i,
                    publish_time: i,
                };
                writer.write_to_known_channel(&header, b"{\"x\": 1}").unwrap();
            }
            writer.finish().unwrap();
        }
        // The first chunk's header (walking the records after the magic): opcode, length, start
        // and end times, then uncompressed_size.
        let mut at = 8;
        while bytes[at] != op::CHUNK {
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            at += 9 + len;
        }
        bytes[at + 9 + 16..at + 9 + 24].copy_from_slice(&claim.to_le_bytes());
        let file = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(file.path(), &bytes).unwrap();
        file
    }

    #[test]
    fn a_chunk_claiming_exabytes_is_an_error_not_an_allocation() {
        // Found by the mcap_file fuzz target: the claim reached the mcap crate's chunk reader,
        // whose allocation of it aborted the process.
        let claim = 0x6e69_2f73_6563_616f;
        let recording = chunk_claiming(claim);
        let file = McapFile::open(recording.path()).unwrap();
        let failed = file.records().find_map(Result::err).expect("the records view reports the chunk");
        assert!(failed.to_string().contains(&format!("header says uncompressed_size {claim}")), "{failed}");
        let mut cursor = file.message_cursor(&MessageFilter::all());
        let mut error = None;
        for _ in 0..100 {
            match cursor.next() {
                Some(Ok(_)) => {}
                Some(Err(e)) => {
                    error = Some(e);
                    break;
                }
                None => break,
            }
        }
        assert!(error.is_some_and(|e| e.to_string().contains("uncompressed_size")), "the cursor reports the chunk");
    }

    #[test]
    fn a_record_inside_a_chunk_claiming_exabytes_is_an_error_not_an_allocation() {
        // The crash the mcap_file fuzz target found: inside a sound zstd chunk, a Message
        // record whose length field says 0x6e692f736563616f bytes.
        let mut inner = vec![op::MESSAGE];
        inner.extend_from_slice(&0x6e69_2f73_6563_616fu64.to_le_bytes());
        inner.extend_from_slice(&[7u8; 16]);
        let compressed = zstd::bulk::compress(&inner, 3).unwrap();
        let string = |s: &str| [&(s.len() as u32).to_le_bytes()[..], s.as_bytes()].concat();
        let record = |opcode: u8, body: &[u8]| [&[opcode][..], &(body.len() as u64).to_le_bytes(), body].concat();
        let header = [string("ros2"), string("test")].concat();
        let chunk = [
            &0u64.to_le_bytes()[..],
            &0u64.to_le_bytes(),
            &(inner.len() as u64).to_le_bytes(),
            &0u32.to_le_bytes(),
            &string("zstd"),
            &(compressed.len() as u64).to_le_bytes(),
            &compressed,
        ]
        .concat();
        let bytes = [&MAGIC[..], &record(op::HEADER, &header), &record(op::CHUNK, &chunk)].concat();
        let recording = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(recording.path(), &bytes).unwrap();
        let file = McapFile::open(recording.path()).unwrap();
        let failed = file.records().find_map(Result::err).expect("the records view reports the record");
        assert!(failed.to_string().contains("in chunk at byte"), "{failed}");
    }

    #[test]
    fn an_attachment_too_short_for_its_header_is_an_error_not_a_panic() {
        // Found by the mcap_file fuzz target: the mcap crate slices body[header..len - 4]
        // before checking that the body is that long.
        let string = |s: &str| [&(s.len() as u32).to_le_bytes()[..], s.as_bytes()].concat();
        let body =
            [&[0u8; 16][..], &string("a.bin"), &string("application/octet-stream"), &0u64.to_le_bytes()].concat();
        assert!(!attachment_fits(&body), "no room for the CRC");
        assert!(attachment_fits(&[&body[..], &[0u8; 4]].concat()));
        assert!(!attachment_fits(&body[..20]));
        let record = [&[op::ATTACHMENT][..], &(body.len() as u64).to_le_bytes(), &body].concat();
        let recording = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(recording.path(), [&MAGIC[..], &record].concat()).unwrap();
        let file = McapFile::open(recording.path()).unwrap();
        let failed = file.records().find_map(Result::err).expect("the records view reports the attachment");
        assert!(failed.to_string().contains("Attachment record too short"), "{failed}");
    }

    #[test]
    fn filter_ranges() {
        let f = MessageFilter::all().time_range(Some(10), Some(20));
        assert!(f.time_ok(10) && f.time_ok(19) && !f.time_ok(20) && !f.time_ok(9));
        assert!(f.range_overlaps(0, 10) && f.range_overlaps(19, 30) && !f.range_overlaps(20, 30));
        assert!(!f.range_overlaps(0, 9));
    }
}
