//! The summary section, checked against itself and the file before indexed reading trusts it.

use super::*;

// ---------------------------------------------------------------------------------------------
// The summary section

/// A summary section that was checked to describe the whole file.
#[derive(Debug)]
pub(super) struct Index {
    pub(super) summary: mcap::Summary,
    /// Sorted by chunk_start_offset.
    pub(super) chunk_indexes: Vec<ChunkIndex>,
    pub(super) schemas: BTreeMap<u16, Arc<SchemaInfo>>,
    pub(super) channels: BTreeMap<u16, Arc<ChannelInfo>>,
    /// Per channel, from the message indexes (or the chunk contents where a chunk has none).
    pub(super) stats: HashMap<u16, ChanStats>,
}

impl Index {
    /// Reads the summary section and checks it against itself and the file; `Err` says why it
    /// cannot stand in for a linear scan.
    pub(super) fn load(file: &McapFile) -> Result<Index, String> {
        let buf: &[u8] = &file.map;
        let len = buf.len();
        if len < MAGIC.len() + FOOTER_RECORD_LEN + MAGIC.len() {
            return Err("file too short for a Footer".into());
        }
        if &buf[len - 8..] != MAGIC {
            return Err("no end magic (file truncated?)".into());
        }
        let footer_pos = len - 8 - FOOTER_RECORD_LEN;
        if buf[footer_pos] != op::FOOTER {
            return Err(format!("no Footer record at byte {footer_pos}"));
        }
        let body = &buf[footer_pos + FRAME_HEADER..len - 8];
        let summary_start = u64::from_le_bytes(body[0..8].try_into().unwrap());
        let summary_crc = u32::from_le_bytes(body[16..20].try_into().unwrap());
        if summary_start == 0 {
            return Err("file has no summary section".into());
        }
        if summary_start < 8 || summary_start > footer_pos as u64 {
            return Err(format!("summary_start {summary_start} is outside the file"));
        }
        if summary_crc != 0 {
            let crc = crc32(&buf[summary_start as usize..footer_pos + FRAME_HEADER + 16]);
            if crc != summary_crc {
                return Err(format!("summary CRC mismatch: stored {summary_crc:08x}, computed {crc:08x}"));
            }
        }
        let summary = match mcap::Summary::read(buf) {
            Ok(Some(s)) => s,
            Ok(None) => return Err("file has no summary section".into()),
            // Channels repeated in the summary without their schemas: allowed, not indexable.
            Err(e @ mcap::McapError::UnknownSchema(..)) => return Err(format!("{INCOMPLETE_SUMMARY}{e}")),
            Err(e) => return Err(format!("summary section unreadable: {e}")),
        };
        let Some(st) = summary.stats.clone() else {
            return Err(format!("{INCOMPLETE_SUMMARY}no Statistics record, so it cannot be checked for completeness"));
        };
        // Statistics counts are a floor, not an exact figure: libmcap (rosbag2) counts only the
        // schemas and channels it wrote into the data section (those with messages), while its
        // summary repeats all of them, e.g. ros2/rosbag2 only_topics.mcap: 1 stated, 3 held.
        // A summary holding fewer than stated is incomplete. Chunks must match exactly (the
        // message-count check below relies on every chunk being indexed).
        let at_least = |what: &str, stated: u64, found: usize| -> Result<(), String> {
            if (found as u64) < stated {
                Err(format!("{INCOMPLETE_SUMMARY}Statistics count {stated} {what} but the summary holds only {found}"))
            } else {
                Ok(())
            }
        };
        at_least("schemas", st.schema_count as u64, summary.schemas.len())?;
        at_least("channels", st.channel_count as u64, summary.channels.len())?;
        at_least("attachments (AttachmentIndex)", st.attachment_count as u64, summary.attachment_indexes.len())?;
        at_least("metadata (MetadataIndex)", st.metadata_count as u64, summary.metadata_indexes.len())?;
        if st.chunk_count as usize != summary.chunk_indexes.len() {
            return Err(format!(
                "{INCOMPLETE_SUMMARY}Statistics count {} chunks but the summary indexes {}",
                st.chunk_count,
                summary.chunk_indexes.len()
            ));
        }

        let schemas: BTreeMap<u16, Arc<SchemaInfo>> = summary
            .schemas
            .values()
            .map(|s| {
                (
                    s.id,
                    Arc::new(SchemaInfo {
                        id: s.id,
                        name: s.name.clone(),
                        encoding: s.encoding.clone(),
                        data: s.data.to_vec(),
                    }),
                )
            })
            .collect();
        let channels: BTreeMap<u16, Arc<ChannelInfo>> = summary
            .channels
            .values()
            .map(|c| {
                (
                    c.id,
                    Arc::new(ChannelInfo {
                        id: c.id,
                        topic: c.topic.clone(),
                        message_encoding: c.message_encoding.clone(),
                        schema_id: c.schema.as_ref().map_or(0, |s| s.id),
                        metadata: c.metadata.clone(),
                        schema: c.schema.as_ref().and_then(|s| schemas.get(&s.id).cloned()),
                    }),
                )
            })
            .collect();

        let mut chunk_indexes = summary.chunk_indexes.clone();
        chunk_indexes.sort_by_key(|c| c.chunk_start_offset);
        let mut stats: HashMap<u16, ChanStats> = HashMap::new();
        for ci in &chunk_indexes {
            let at = ci.chunk_start_offset;
            let end = at.checked_add(ci.chunk_length);
            if at < 8 || end.is_none_or(|e| e > summary_start) || buf[at as usize] != op::CHUNK {
                return Err(format!("ChunkIndex points to no Chunk record at byte {at}"));
            }
            for ch in ci.message_index_offsets.keys() {
                if !channels.contains_key(ch) {
                    return Err(format!("chunk at byte {at} indexes channel {ch}, which the summary lacks"));
                }
            }
            if ci.message_index_offsets.is_empty() {
                // No message indexes: count from the chunk contents.
                let chunk = file.chunk_at(ci).map_err(|e| format!("chunk unreadable: {e}"))?;
                for item in chunk {
                    match item {
                        Ok((_, Record::Message { header, .. })) => {
                            stats.entry(header.channel_id).or_default().add(header.log_time)
                        }
                        Ok(_) => {}
                        Err(e) => return Err(format!("chunk unreadable: {e}")),
                    }
                }
            } else {
                for (&ch, &off) in &ci.message_index_offsets {
                    let (opcode, body, _) = file
                        .frame_at(off as usize, summary_start as usize)
                        .map_err(|e| format!("message index unreadable: {e}"))?;
                    match file.parse(opcode, body, off) {
                        Ok(Record::MessageIndex(mi)) if mi.channel_id == ch => {
                            let s = stats.entry(ch).or_default();
                            for e in &mi.records {
                                s.add(e.log_time);
                            }
                        }
                        Ok(_) => return Err(format!("no MessageIndex for channel {ch} at byte {off}")),
                        Err(e) => return Err(format!("message index unreadable: {e}")),
                    }
                }
            }
        }
        for ch in stats.keys() {
            if !channels.contains_key(ch) {
                return Err(format!("chunks hold messages on channel {ch}, which the summary lacks"));
            }
        }
        let total: u64 = stats.values().map(|s| s.count).sum();
        if total != st.message_count && chunk_indexes.is_empty() {
            return Err(format!(
                "{INCOMPLETE_SUMMARY}{} messages outside chunks, which no index covers",
                st.message_count
            ));
        }
        if total != st.message_count {
            return Err(format!(
                "Statistics count {} messages, the chunk indexes {total} (messages outside chunks?)",
                st.message_count
            ));
        }
        if !st.channel_message_counts.is_empty() {
            for (&ch, s) in &stats {
                let stated = st.channel_message_counts.get(&ch).copied().unwrap_or(0);
                if stated != s.count {
                    return Err(format!("Statistics count {stated} messages on channel {ch}, the indexes {}", s.count));
                }
            }
        }
        Ok(Index { summary, chunk_indexes, schemas, channels, stats })
    }
}

impl McapFile {
    /// The contents of the chunk a ChunkIndex points to.
    pub(super) fn chunk_at(&self, ci: &ChunkIndex) -> Result<ChunkRecords<'_>, McapError> {
        let at = ci.chunk_start_offset;
        let limit = at.saturating_add(ci.chunk_length).min(self.map.len() as u64) as usize;
        let (opcode, body, _) = self.frame_at(at as usize, limit)?;
        if opcode != op::CHUNK {
            return Err(self.malformed(at, format!("ChunkIndex points to a {} record", opcode_name(opcode))));
        }
        match self.parse(opcode, body, at)? {
            Record::Chunk { header, data: Cow::Borrowed(data) } => ChunkRecords::new(self, at, header, data),
            _ => Err(self.malformed(at, "ChunkIndex points to no Chunk record".into())),
        }
    }
}
