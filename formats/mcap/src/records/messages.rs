//! Messages through the indexes or a linear scan, and the lending cursor.

use super::*;

// ---------------------------------------------------------------------------------------------
// Messages

pub(super) enum Messages<'a> {
    Indexed(IndexedMessages<'a>),
    Linear(LinearMessages<'a>),
}

impl<'a> Iterator for Messages<'a> {
    type Item = Result<MessageView<'a>, McapError>;
    fn next(&mut self) -> Option<Self::Item> {
        match self {
            Messages::Indexed(m) => m.next(),
            Messages::Linear(m) => m.next(),
        }
    }
}

pub(super) struct IndexedMessages<'a> {
    pub(super) file: &'a McapFile,
    pub(super) index: Arc<Index>,
    pub(super) filter: MessageFilter,
    /// Channel ids whose topic passes the filter.
    pub(super) wanted: HashSet<u16>,
    /// Selected chunk indexes (positions in index.chunk_indexes), in file order.
    pub(super) chunks: std::vec::IntoIter<usize>,
    pub(super) current: Option<ChunkRecords<'a>>,
    pub(super) done: bool,
}

impl<'a> IndexedMessages<'a> {
    pub(super) fn new(file: &'a McapFile, index: Arc<Index>, filter: MessageFilter) -> Self {
        let wanted: HashSet<u16> =
            index.channels.values().filter(|c| filter.topic_ok(&c.topic)).map(|c| c.id).collect();
        let chunks: Vec<usize> = index
            .chunk_indexes
            .iter()
            .enumerate()
            .filter(|(_, ci)| {
                filter.range_overlaps(ci.message_start_time, ci.message_end_time)
                    && (ci.message_index_offsets.is_empty()
                        || ci.message_index_offsets.keys().any(|c| wanted.contains(c)))
            })
            .map(|(i, _)| i)
            .collect();
        Self { file, index, filter, wanted, chunks: chunks.into_iter(), current: None, done: false }
    }
}

impl<'a> Iterator for IndexedMessages<'a> {
    type Item = Result<MessageView<'a>, McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            if let Some(chunk) = &mut self.current {
                match chunk.next() {
                    None => self.current = None,
                    Some(Err(e)) => {
                        self.done = true;
                        return Some(Err(e));
                    }
                    Some(Ok((offset, Record::Message { header, data }))) => {
                        if !self.wanted.contains(&header.channel_id) || !self.filter.time_ok(header.log_time) {
                            continue;
                        }
                        let Some(channel) = self.index.channels.get(&header.channel_id) else {
                            self.done = true;
                            return Some(Err(unknown_channel(self.file, offset, &header)));
                        };
                        return Some(Ok(MessageView::new(channel, &header, data, offset)));
                    }
                    Some(Ok(_)) => {}
                }
                continue;
            }
            let i = self.chunks.next()?;
            match self.file.chunk_at(&self.index.chunk_indexes[i]) {
                Ok(c) => self.current = Some(c),
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
    }
}

pub(super) struct LinearMessages<'a> {
    pub(super) records: Records<'a>,
    pub(super) filter: MessageFilter,
    pub(super) schemas: BTreeMap<u16, Arc<SchemaInfo>>,
    pub(super) channels: HashMap<u16, Arc<ChannelInfo>>,
    pub(super) done: bool,
}

impl<'a> LinearMessages<'a> {
    pub(super) fn new(file: &'a McapFile, filter: MessageFilter) -> Self {
        Self { records: Records::new(file), filter, schemas: BTreeMap::new(), channels: HashMap::new(), done: false }
    }
}

impl<'a> Iterator for LinearMessages<'a> {
    type Item = Result<MessageView<'a>, McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            let view = match self.records.next()? {
                Ok(v) => v,
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            };
            let offset = view.offset;
            match view.record {
                Record::Schema { header, data } => {
                    self.schemas.entry(header.id).or_insert_with(|| {
                        Arc::new(SchemaInfo {
                            id: header.id,
                            name: header.name,
                            encoding: header.encoding,
                            data: data.into_owned(),
                        })
                    });
                }
                Record::Channel(c) if !self.channels.contains_key(&c.id) => {
                    let info = link_channel(c, &self.schemas);
                    self.channels.insert(info.id, Arc::new(info));
                }
                Record::Message { header, data } => {
                    let Some(channel) = self.channels.get(&header.channel_id) else {
                        self.done = true;
                        return Some(Err(unknown_channel(self.records.file, offset, &header)));
                    };
                    if self.filter.topic_ok(&channel.topic) && self.filter.time_ok(header.log_time) {
                        return Some(Ok(MessageView::new(channel, &header, data, offset)));
                    }
                }
                // The data section ends here; what follows (a summary, maybe damaged) holds no
                // messages.
                Record::DataEnd(_) if view.chunk_offset.is_none() => self.done = true,
                Record::Footer(_) => self.done = true,
                _ => {}
            }
        }
        None
    }
}

// ---------------------------------------------------------------------------------------------
// Message cursor

/// A lending iterator over messages; see [`McapFile::message_cursor`].
pub struct MessageCursor<'a> {
    pub(super) inner: CursorInner<'a>,
}

pub(super) enum CursorInner<'a> {
    Indexed(IndexedCursor<'a>),
    /// No usable summary: the linear scan of [`McapFile::messages`] (owned data).
    Other(Messages<'a>),
}

impl MessageCursor<'_> {
    /// The next message; its data borrows from the cursor until the next call.
    // Not `Iterator::next`: the item borrows from the cursor (a lending iterator), which the
    // Iterator trait cannot express.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Result<MessageView<'_>, McapError>> {
        match &mut self.inner {
            CursorInner::Indexed(c) => c.next(),
            CursorInner::Other(m) => m.next(),
        }
    }
}

/// Largest chunk decompressed into the cursor's own buffer; bigger (or unknown compression)
/// goes through the crate's streaming chunk reader.
pub(super) const CURSOR_MAX_CHUNK: u64 = 1 << 32;
/// How far a chunk's compressed bytes are trusted to expand before its buffer is reserved
/// whole (zstd on robot data: 3-20x; on runs of zeros far more, which then streams).
pub(super) const PLAUSIBLE_RATIO: usize = 256;

pub(super) enum CursorChunk<'a> {
    /// Records framed in place: in the map (`base` = file offset of `bytes`) or, for
    /// `base: None`, in the cursor's buffer.
    InPlace { chunk_offset: u64, map_bytes: Option<(&'a [u8], u64)>, pos: usize },
    /// The crate's chunk reader (owned records), for what the buffer path does not handle.
    Streamed(ChunkRecords<'a>),
}

pub(super) struct IndexedCursor<'a> {
    pub(super) file: &'a McapFile,
    pub(super) index: Arc<Index>,
    pub(super) filter: MessageFilter,
    pub(super) wanted: HashSet<u16>,
    pub(super) chunks: std::vec::IntoIter<usize>,
    pub(super) current: Option<CursorChunk<'a>>,
    /// The decompressed contents of the current compressed chunk; reused.
    pub(super) buf: Vec<u8>,
    pub(super) zstd: Option<zstd::bulk::Decompressor<'static>>,
    pub(super) done: bool,
}

/// What one framing step inside a chunk found.
pub(super) enum Step {
    Yield {
        offset: u64,
        header: mcap::records::MessageHeader,
        /// Range of the message data in the chunk bytes.
        start: usize,
        end: usize,
    },
    Skip,
    EndOfChunk,
}

impl<'a> IndexedCursor<'a> {
    pub(super) fn new(file: &'a McapFile, index: Arc<Index>, filter: MessageFilter) -> Self {
        let m = IndexedMessages::new(file, index, filter);
        Self {
            file,
            index: m.index,
            filter: m.filter,
            wanted: m.wanted,
            chunks: m.chunks,
            current: None,
            buf: Vec::new(),
            zstd: None,
            done: false,
        }
    }

    pub(super) fn fail(&mut self, e: McapError) -> Option<Result<MessageView<'_>, McapError>> {
        self.done = true;
        self.current = None;
        Some(Err(e))
    }

    pub(super) fn next(&mut self) -> Option<Result<MessageView<'_>, McapError>> {
        loop {
            if self.done {
                return None;
            }
            let file = self.file;
            match &mut self.current {
                None => {
                    let i = self.chunks.next()?;
                    if let Err(e) = self.load(i) {
                        return self.fail(e);
                    }
                }
                Some(CursorChunk::Streamed(chunk)) => match chunk.next() {
                    None => self.current = None,
                    Some(Err(e)) => return self.fail(e),
                    Some(Ok((offset, Record::Message { header, data }))) => {
                        if !self.wanted.contains(&header.channel_id) || !self.filter.time_ok(header.log_time) {
                            continue;
                        }
                        let Some(channel) = self.index.channels.get(&header.channel_id) else {
                            return self.fail(unknown_channel(file, offset, &header));
                        };
                        return Some(Ok(MessageView::new(channel, &header, data, offset)));
                    }
                    Some(Ok(_)) => {}
                },
                Some(CursorChunk::InPlace { chunk_offset, map_bytes, pos }) => {
                    let chunk_offset = *chunk_offset;
                    let (bytes, base) = match map_bytes {
                        Some((b, base)) => (*b, Some(*base)),
                        None => (&self.buf[..], None),
                    };
                    let step = match frame_step(file, bytes, base, chunk_offset, pos) {
                        Ok(s) => s,
                        Err(e) => return self.fail(e),
                    };
                    match step {
                        Step::EndOfChunk => self.current = None,
                        Step::Skip => {}
                        Step::Yield { offset, header, start, end } => {
                            if !self.wanted.contains(&header.channel_id) || !self.filter.time_ok(header.log_time) {
                                continue;
                            }
                            let Some(channel) = self.index.channels.get(&header.channel_id) else {
                                return self.fail(unknown_channel(file, offset, &header));
                            };
                            let data: &[u8] = match &self.current {
                                Some(CursorChunk::InPlace { map_bytes: Some((b, _)), .. }) => &b[start..end],
                                _ => &self.buf[start..end],
                            };
                            return Some(Ok(MessageView::new(channel, &header, Cow::Borrowed(data), offset)));
                        }
                    }
                }
            }
        }
    }

    /// Makes chunk `i` (a position in the chunk indexes) the current one: the checks of
    /// [`McapFile::chunk_at`] and [`ChunkRecords::new`], compressed data decompressed into
    /// `self.buf`.
    pub(super) fn load(&mut self, i: usize) -> Result<(), McapError> {
        let file = self.file;
        let ci = &self.index.chunk_indexes[i];
        let at = ci.chunk_start_offset;
        let limit = at.saturating_add(ci.chunk_length).min(file.map.len() as u64) as usize;
        let (opcode, body, _) = file.frame_at(at as usize, limit)?;
        if opcode != op::CHUNK {
            return Err(file.malformed(at, format!("ChunkIndex points to a {} record", opcode_name(opcode))));
        }
        let (header, data) = match file.parse(opcode, body, at)? {
            Record::Chunk { header, data: Cow::Borrowed(data) } => (header, data),
            _ => return Err(file.malformed(at, "ChunkIndex points to no Chunk record".into())),
        };
        let in_buffer =
            matches!(header.compression.as_str(), "zstd" | "lz4") && header.uncompressed_size <= CURSOR_MAX_CHUNK;
        if !in_buffer {
            let chunk = ChunkRecords::new(file, at, header, data)?;
            self.current = Some(match chunk {
                ChunkRecords::Plain { chunk_offset, buf, base, .. } => {
                    CursorChunk::InPlace { chunk_offset, map_bytes: Some((buf, base)), pos: 0 }
                }
                other => CursorChunk::Streamed(other),
            });
            return Ok(());
        }
        decompress_chunk(file, at, &header, data, &mut self.buf, &mut self.zstd)?;
        self.current = Some(CursorChunk::InPlace { chunk_offset: at, map_bytes: None, pos: 0 });
        Ok(())
    }
}
