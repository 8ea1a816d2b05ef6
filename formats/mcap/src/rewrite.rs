//! Rewriting an MCAP file record for record: every schema and channel with its id (those
//! without messages too), every message with its log time, publish time, sequence and bytes,
//! metadata and attachments, the same compression, chunk size, profile and library; the
//! indexes and statistics are rebuilt by the writer. A message filter makes the same code a
//! pruned rewrite.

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
    let shown = target.display().to_string();
    let write_error = |what: &str| {
        let path = shown.clone();
        let what = what.to_string();
        move |source| McapError::Write { path: path.clone(), what: what.clone(), source }
    };
    let file = File::create(target).map_err(|e| McapError::WriteIo { path: shown.clone(), source: e })?;
    let chunked = summary.chunks.count > 0;
    let options = WriteOptions::new()
        .profile(summary.profile.clone())
        .library(summary.library.clone())
        .use_chunks(chunked)
        .compression(summary.chunks.compressions.first().and_then(|c| compression(c)))
        .chunk_size(summary.chunks.target_chunk_size.or(Some(1 << 20)));
    let mut writer = options.create(BufWriter::with_capacity(1 << 20, file)).map_err(write_error("cannot start"))?;
    for schema in &summary.schemas {
        if schema.id != 0 {
            writer
                .add_schema_with_id(schema.id, &schema.name, &schema.encoding, &schema.data)
                .map_err(write_error(&format!("schema {} ({})", schema.id, schema.name)))?;
        }
    }
    for channel in &summary.channels {
        let c = &channel.channel;
        writer
            .add_channel_with_id(c.id, c.schema_id, &c.topic, &c.message_encoding, &c.metadata)
            .map_err(write_error(&format!("channel {} ({})", c.id, c.topic)))?;
    }
    let mut report = RewriteReport {
        channels: summary.channels.len(),
        schemas: summary.schemas.iter().filter(|s| s.id != 0).count(),
        ..Default::default()
    };
    for message in source.messages(&MessageFilter::all()) {
        let message = message?;
        report.messages_in += 1;
        if !keep(&message) {
            continue;
        }
        let header = MessageHeader {
            channel_id: message.channel_id(),
            sequence: message.sequence,
            log_time: message.log_time,
            publish_time: message.publish_time,
        };
        writer.write_to_known_channel(&header, &message.data).map_err(write_error(&format!(
            "message on {} at log time {}",
            message.topic(),
            message.log_time
        )))?;
        report.messages_out += 1;
    }
    for metadata in &summary.metadata {
        writer
            .write_metadata(&mcap::records::Metadata {
                name: metadata.name.clone(),
                metadata: metadata.metadata.clone(),
            })
            .map_err(write_error(&format!("metadata {}", metadata.name)))?;
        report.metadata += 1;
    }
    for attachment in &summary.attachments {
        let data = source.attachment_data(attachment)?;
        writer
            .attach(&Attachment {
                log_time: attachment.log_time,
                create_time: attachment.create_time,
                name: attachment.name.clone(),
                media_type: attachment.media_type.clone(),
                data: std::borrow::Cow::Borrowed(data),
            })
            .map_err(write_error(&format!("attachment {}", attachment.name)))?;
        report.attachments += 1;
    }
    writer.finish().map_err(write_error("cannot finish"))?;
    Ok(report)
}
