//! Rewriting an MCAP file record for record: every schema and channel with its id (those
//! without messages too), every message with its log time, publish time, sequence and bytes,
//! metadata and attachments, the same compression, chunk size, profile and library; the
//! indexes and statistics are rebuilt by the writer. A message filter makes the same code a
//! pruned rewrite.

use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use mcap::records::MessageHeader;
use mcap::{Attachment, WriteOptions};

use crate::error::McapError;
use crate::records::{FileSummary, McapFile, MessageFilter, MessageView};

/// What a rewrite wrote.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RewriteReport {
    pub messages_in: u64,
    pub messages_out: u64,
    pub channels: usize,
    pub schemas: usize,
    pub metadata: usize,
    pub attachments: usize,
}

fn compression(name: &str) -> Option<mcap::Compression> {
    match name {
        "zstd" => Some(mcap::Compression::Zstd),
        "lz4" => Some(mcap::Compression::Lz4),
        _ => None,
    }
}

/// Writes `source` to `target`, keeping the messages `keep` accepts.
pub fn rewrite(
    source: &McapFile,
    summary: &FileSummary,
    target: &Path,
    keep: &dyn Fn(&MessageView) -> bool,
) -> Result<RewriteReport, McapError> {
    let mut rewriter = Rewriter::create(summary, target)?;
    rewriter.add(source, summary, keep)?;
    rewriter.finish()
}

/// One output recording written from one or more recordings in turn (`merge`). The first
/// recording is written with its own ids, as it is; a later one's schema or channel identical
/// to one written reuses its id, one whose id is taken by another gets the next free id, so a
/// merge adds no duplicate and a recording merged with nothing is rewritten exactly.
pub struct Rewriter {
    writer: mcap::Writer<BufWriter<File>>,
    shown: String,
    /// (name, encoding, data) of every schema written, by id.
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    /// (schema id, topic, message encoding, metadata) of every channel written, by id.
    channels: HashMap<u16, (u16, String, String, std::collections::BTreeMap<String, String>)>,
    report: RewriteReport,
    /// Recordings added so far.
    recordings: usize,
}

impl Rewriter {
    /// Starts `target` with the first recording's profile, library, chunking and compression.
    pub fn create(summary: &FileSummary, target: &Path) -> Result<Self, McapError> {
        Self::create_chunked(summary, target, summary.chunks.count > 0)
    }

    /// [`Rewriter::create`], but chunked even when the source is not, so that every message
    /// is covered by a chunk index (`validate --fix` of a recording without a usable summary).
    pub fn create_indexed(summary: &FileSummary, target: &Path) -> Result<Self, McapError> {
        Self::create_chunked(summary, target, true)
    }

    fn create_chunked(summary: &FileSummary, target: &Path, chunked: bool) -> Result<Self, McapError> {
        let shown = target.display().to_string();
        let file = File::create(target).map_err(|e| McapError::WriteIo { path: shown.clone(), source: e })?;
        let options = WriteOptions::new()
            .profile(summary.profile.clone())
            .library(summary.library.clone())
            .use_chunks(chunked)
            .compression(summary.chunks.compressions.first().and_then(|c| compression(c)))
            .chunk_size(summary.chunks.target_chunk_size.or(Some(1 << 20)));
        let writer = options.create(BufWriter::with_capacity(1 << 20, file)).map_err(|source| McapError::Write {
            path: shown.clone(),
            what: "cannot start".into(),
            source,
        })?;
        Ok(Self {
            writer,
            shown,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            report: Default::default(),
            recordings: 0,
        })
    }

    fn error(&self, what: String) -> impl Fn(mcap::McapError) -> McapError + '_ {
        move |source| McapError::Write { path: self.shown.clone(), what: what.clone(), source }
    }

    /// The output id for a record of the input with id `id`: the id of an identical one
    /// already written, else `id` when free, else the next free id.
    fn place<T: PartialEq>(written: &HashMap<u16, T>, id: u16, record: &T, first: bool) -> (u16, bool) {
        // The first recording is copied as it is, duplicates and all.
        if first {
            return (id, true);
        }
        if let Some((&same, _)) = written.iter().find(|(_, r)| *r == record) {
            return (same, false);
        }
        if !written.contains_key(&id) {
            return (id, true);
        }
        let free = (1..=u16::MAX).find(|i| !written.contains_key(i)).unwrap_or(u16::MAX);
        (free, true)
    }

    /// Appends `source`'s schemas, channels, kept messages, metadata and attachments.
    pub fn add(
        &mut self,
        source: &McapFile,
        summary: &FileSummary,
        keep: &dyn Fn(&MessageView) -> bool,
    ) -> Result<(), McapError> {
        self.add_from(source, summary, source.messages(&MessageFilter::all()), keep)
    }

    /// [`Rewriter::add`] of what a linear scan finds, trusting nothing of the summary
    /// section (`summary` should be [`McapFile::linear_summary_of_records`]): `validate --fix`.
    pub fn add_linear(&mut self, source: &McapFile, summary: &FileSummary) -> Result<(), McapError> {
        self.add_from(source, summary, source.messages_linear(&MessageFilter::all()), &|_| true)
    }

    fn add_from<'a>(
        &mut self,
        source: &'a McapFile,
        summary: &FileSummary,
        messages: impl Iterator<Item = Result<MessageView<'a>, McapError>>,
        keep: &dyn Fn(&MessageView) -> bool,
    ) -> Result<(), McapError> {
        let mut schema_ids: HashMap<u16, u16> = HashMap::from([(0, 0)]);
        for schema in summary.schemas.iter().filter(|s| s.id != 0) {
            let record = (schema.name.clone(), schema.encoding.clone(), schema.data.to_vec());
            let (id, new) = Self::place(&self.schemas, schema.id, &record, self.recordings == 0);
            if new {
                self.writer.add_schema_with_id(id, &schema.name, &schema.encoding, &schema.data).map_err(|source| {
                    McapError::Write {
                        path: self.shown.clone(),
                        what: format!("schema {} ({})", schema.id, schema.name),
                        source,
                    }
                })?;
                self.schemas.insert(id, record);
                self.report.schemas += 1;
            }
            schema_ids.insert(schema.id, id);
        }
        let mut channel_ids: HashMap<u16, u16> = HashMap::new();
        for channel in &summary.channels {
            let c = &channel.channel;
            let Some(&schema_id) = schema_ids.get(&c.schema_id) else {
                return Err(McapError::UnknownSchema {
                    path: source.path().to_path_buf(),
                    channel_id: c.id,
                    topic: c.topic.clone(),
                    schema_id: c.schema_id,
                });
            };
            let record = (schema_id, c.topic.clone(), c.message_encoding.clone(), c.metadata.clone());
            let (id, new) = Self::place(&self.channels, c.id, &record, self.recordings == 0);
            if new {
                self.writer.add_channel_with_id(id, schema_id, &c.topic, &c.message_encoding, &c.metadata).map_err(
                    |source| McapError::Write {
                        path: self.shown.clone(),
                        what: format!("channel {} ({})", c.id, c.topic),
                        source,
                    },
                )?;
                self.channels.insert(id, record);
                self.report.channels += 1;
            }
            channel_ids.insert(c.id, id);
        }
        for message in messages {
            let message = message?;
            self.report.messages_in += 1;
            if !keep(&message) {
                continue;
            }
            let header = MessageHeader {
                channel_id: channel_ids.get(&message.channel_id()).copied().unwrap_or(message.channel_id()),
                sequence: message.sequence,
                log_time: message.log_time,
                publish_time: message.publish_time,
            };
            let what = format!("message on {} at log time {}", message.topic(), message.log_time);
            self.writer.write_to_known_channel(&header, &message.data).map_err(self.error(what))?;
            self.report.messages_out += 1;
        }
        for metadata in &summary.metadata {
            let record = mcap::records::Metadata { name: metadata.name.clone(), metadata: metadata.metadata.clone() };
            self.writer.write_metadata(&record).map_err(self.error(format!("metadata {}", metadata.name)))?;
            self.report.metadata += 1;
        }
        for attachment in &summary.attachments {
            let data = source.attachment_data(attachment)?;
            let record = Attachment {
                log_time: attachment.log_time,
                create_time: attachment.create_time,
                name: attachment.name.clone(),
                media_type: attachment.media_type.clone(),
                data: std::borrow::Cow::Borrowed(data),
            };
            self.writer.attach(&record).map_err(self.error(format!("attachment {}", attachment.name)))?;
            self.report.attachments += 1;
        }
        self.recordings += 1;
        Ok(())
    }

    /// Writes the summary and the footer.
    pub fn finish(mut self) -> Result<RewriteReport, McapError> {
        self.writer.finish().map_err(self.error("cannot finish".into()))?;
        Ok(self.report)
    }
}
