//! Every record in file order, chunks inlined: the reading that needs no summary.

use super::*;

// ---------------------------------------------------------------------------------------------
// Linear record iteration

pub(super) struct Records<'a> {
    pub(super) file: &'a McapFile,
    pub(super) pos: usize,
    pub(super) chunk: Option<ChunkRecords<'a>>,
    pub(super) after_footer: bool,
    pub(super) done: bool,
    /// Also yield Chunk records (with their compressed data, before their contents); used by
    /// the linear summary to see chunk headers.
    pub(super) report_chunks: bool,
}

impl<'a> Records<'a> {
    pub(super) fn new(file: &'a McapFile) -> Self {
        Self { file, pos: MAGIC.len(), chunk: None, after_footer: false, done: false, report_chunks: false }
    }

    pub(super) fn fail(&mut self, e: McapError) -> Option<Result<RecordView<'a>, McapError>> {
        self.done = true;
        self.chunk = None;
        Some(Err(e))
    }
}

impl<'a> Iterator for Records<'a> {
    type Item = Result<RecordView<'a>, McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            if let Some(chunk) = &mut self.chunk {
                let chunk_offset = chunk.chunk_offset();
                match chunk.next() {
                    Some(Ok((_, Record::MessageIndex(_)))) => continue,
                    Some(Ok((offset, record))) => {
                        return Some(Ok(RecordView { offset, chunk_offset: Some(chunk_offset), record }))
                    }
                    Some(Err(e)) => return self.fail(e),
                    None => {
                        self.chunk = None;
                        continue;
                    }
                }
            }
            let file = self.file;
            let len = file.map.len();
            if self.after_footer {
                self.done = true;
                let rest = &file.map[self.pos..];
                if rest.len() < MAGIC.len() {
                    return Some(Err(file.truncated(
                        self.pos as u64,
                        format!("{} bytes after the Footer, the end magic needs 8", rest.len()),
                    )));
                }
                if &rest[..8] != MAGIC {
                    return Some(Err(McapError::BadMagic {
                        path: file.path.clone(),
                        offset: self.pos as u64,
                        detail: "no end magic after the Footer".into(),
                    }));
                }
                if rest.len() > 8 {
                    return Some(Err(
                        file.malformed(self.pos as u64 + 8, format!("{} bytes after the end magic", rest.len() - 8))
                    ));
                }
                return None;
            }
            let offset = self.pos;
            if offset >= len {
                self.done = true;
                return Some(Err(
                    file.truncated(offset as u64, "file ends without a Footer record and end magic".into())
                ));
            }
            let (opcode, body, next) = match file.frame_at(offset, len) {
                Ok(f) => f,
                Err(e) => return self.fail(e),
            };
            self.pos = next;
            let record = match file.parse(opcode, body, offset as u64) {
                Ok(r) => r,
                Err(e) => return self.fail(e),
            };
            match record {
                Record::Chunk { header, data } => {
                    let data: &'a [u8] = match data {
                        Cow::Borrowed(d) => d,
                        Cow::Owned(_) => unreachable!("parse_record borrows chunk data"),
                    };
                    match ChunkRecords::new(file, offset as u64, header.clone(), data) {
                        Ok(c) => self.chunk = Some(c),
                        Err(e) => return self.fail(e),
                    }
                    if self.report_chunks {
                        return Some(Ok(RecordView {
                            offset: offset as u64,
                            chunk_offset: None,
                            record: Record::Chunk { header, data: Cow::Borrowed(data) },
                        }));
                    }
                    continue;
                }
                Record::MessageIndex(_) => continue,
                Record::Footer(_) => self.after_footer = true,
                _ => {}
            }
            return Some(Ok(RecordView { offset: offset as u64, chunk_offset: None, record }));
        }
    }
}
