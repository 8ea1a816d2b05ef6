//! The message indexes against the chunks they index, for `validate`: indexed reading walks
//! chunks whole, so an index entry pointing at the wrong record goes unnoticed until a
//! reader seeks by it (`mcap cat --start`, Foxglove's timeline); only a check of every entry
//! finds it. Each chunk is decompressed once.

use std::collections::HashMap;

use mcap::records::op;

use super::{decompress_chunk, frame, McapFile, Record};
use crate::error::McapError;

impl McapFile {
    /// Checks every MessageIndex entry of every indexed chunk: that a Message record of its
    /// channel with its log time starts at its offset, and that each channel's entries are as
    /// many as its messages in the chunk. Returns the entries checked; `Ok(0)` when the
    /// summary section is not usable (there are no indexes to trust or distrust).
    pub fn verify_message_indexes(&self) -> Result<u64, McapError> {
        let Ok(index) = self.index() else { return Ok(0) };
        let mut checked = 0;
        let mut buf = Vec::new();
        let mut zstd = None;
        for ci in index.chunk_indexes.iter().filter(|ci| !ci.message_index_offsets.is_empty()) {
            let at = ci.chunk_start_offset;
            let (opcode, body, _) = self.frame_at(at as usize, self.map.len())?;
            let (header, data) = match self.parse(opcode, body, at)? {
                Record::Chunk { header, data } => (header, data),
                _ => return Err(self.malformed(at, "ChunkIndex points to no Chunk record".into())),
            };
            let records: &[u8] = if header.compression.is_empty() {
                &data
            } else {
                decompress_chunk(self, at, &header, &data, &mut buf, &mut zstd)?;
                &buf
            };
            // In-chunk offset -> (channel, log time) of every Message record.
            let mut messages: HashMap<u64, (u16, u64)> = HashMap::new();
            let mut per_channel: HashMap<u16, u64> = HashMap::new();
            let mut pos = 0;
            while pos < records.len() {
                let (opcode, body, next) = frame(records, pos)
                    .map_err(|_| self.malformed(at, format!("in chunk at byte {at}: unframed record at {pos}")))?;
                if opcode == op::MESSAGE && body.len() >= 14 {
                    let channel = u16::from_le_bytes([body[0], body[1]]);
                    let log_time = u64::from_le_bytes(body[6..14].try_into().expect("8 bytes"));
                    messages.insert(pos as u64, (channel, log_time));
                    *per_channel.entry(channel).or_default() += 1;
                }
                pos = next;
            }
            for (&channel, &offset) in &ci.message_index_offsets {
                let (opcode, body, _) = self.frame_at(offset as usize, self.map.len())?;
                let Record::MessageIndex(mi) = self.parse(opcode, body, offset)? else {
                    return Err(self.malformed(offset, format!("no MessageIndex for channel {channel} here")));
                };
                for entry in &mi.records {
                    if messages.get(&entry.offset) != Some(&(channel, entry.log_time)) {
                        return Err(self.malformed(
                            offset,
                            format!(
                                "the MessageIndex of channel {channel} for the chunk at byte {at} points at in-chunk \
                                 offset {} for log time {}, where no such message starts",
                                entry.offset, entry.log_time
                            ),
                        ));
                    }
                }
                let held = per_channel.get(&channel).copied().unwrap_or(0);
                if mi.records.len() as u64 != held {
                    return Err(self.malformed(
                        offset,
                        format!(
                            "the MessageIndex of channel {channel} lists {} messages, the chunk at byte {at} holds {held}",
                            mi.records.len()
                        ),
                    ));
                }
                checked += mi.records.len() as u64;
            }
        }
        Ok(checked)
    }
}
