//! Record framing, CRCs and chunk contents: what every reading path shares.

use super::*;

// ---------------------------------------------------------------------------------------------
// Framing and CRC

pub(super) enum FrameFault {
    /// Not enough bytes left.
    Short(String),
    /// Invalid frame.
    Bad(String),
}

/// The record frame at `pos` of `buf`: (opcode, body, position after the record).
pub(super) fn frame(buf: &[u8], pos: usize) -> Result<(u8, &[u8], usize), FrameFault> {
    let left = buf.len().saturating_sub(pos);
    if left < FRAME_HEADER {
        return Err(FrameFault::Short(format!("{left} bytes left, a record needs at least {FRAME_HEADER}")));
    }
    let opcode = buf[pos];
    if opcode == 0 {
        return Err(FrameFault::Bad("invalid opcode 0x00".into()));
    }
    let len = u64::from_le_bytes(buf[pos + 1..pos + FRAME_HEADER].try_into().unwrap());
    let avail = (left - FRAME_HEADER) as u64;
    if len > avail {
        return Err(FrameFault::Short(format!(
            "{} record of {len} bytes, only {avail} bytes left",
            opcode_name(opcode)
        )));
    }
    let start = pos + FRAME_HEADER;
    let end = start + len as usize;
    Ok((opcode, &buf[start..end], end))
}

#[cfg(test)]
pub(super) const CRC_TABLE: [[u32; 256]; 8] = {
    let mut t = [[0u32; 256]; 8];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        t[0][i] = c;
        i += 1;
    }
    let mut i = 0;
    while i < 256 {
        let mut s = 1;
        while s < 8 {
            t[s][i] = (t[s - 1][i] >> 8) ^ t[0][(t[s - 1][i] & 0xff) as usize];
            s += 1;
        }
        i += 1;
    }
    t
};

/// CRC-32 (IEEE, the zlib polynomial), through crc32fast (PCLMULQDQ / ARMv8 CRC where the CPU
/// has them).
pub(crate) fn crc32(data: &[u8]) -> u32 {
    crc32fast::hash(data)
}

// ---------------------------------------------------------------------------------------------
// Chunk contents

pub(super) enum ChunkRecords<'a> {
    /// Uncompressed: records framed here, borrowing from the map.
    Plain { file: &'a McapFile, chunk_offset: u64, buf: &'a [u8], base: u64, pos: usize },
    /// Compressed: decompressed here ([`decompress_chunk`]), records framed here too, yielded
    /// owned.
    Decompressed { file: &'a McapFile, chunk_offset: u64, buf: Vec<u8>, pos: usize },
}

impl<'a> ChunkRecords<'a> {
    pub(super) fn new(
        file: &'a McapFile,
        chunk_offset: u64,
        header: ChunkHeader,
        data: &'a [u8],
    ) -> Result<Self, McapError> {
        if header.compression.is_empty() {
            if data.len() as u64 != header.uncompressed_size {
                return Err(file.malformed(
                    chunk_offset,
                    format!(
                        "uncompressed chunk holds {} bytes, header says uncompressed_size {}",
                        data.len(),
                        header.uncompressed_size
                    ),
                ));
            }
            check_chunk_crc(file, chunk_offset, &header, data)?;
            Ok(ChunkRecords::Plain { file, chunk_offset, base: file.offset_of(data), buf: data, pos: 0 })
        } else {
            let mut buf = Vec::new();
            decompress_chunk(file, chunk_offset, &header, data, &mut buf, &mut None)?;
            Ok(ChunkRecords::Decompressed { file, chunk_offset, buf, pos: 0 })
        }
    }

    pub(super) fn chunk_offset(&self) -> u64 {
        match self {
            ChunkRecords::Plain { chunk_offset, .. } | ChunkRecords::Decompressed { chunk_offset, .. } => *chunk_offset,
        }
    }
}

impl<'a> Iterator for ChunkRecords<'a> {
    /// (record offset, record)
    type Item = Result<(u64, Record<'a>), McapError>;

    fn next(&mut self) -> Option<Self::Item> {
        let (file, chunk_offset, offset, record) = match self {
            ChunkRecords::Plain { file, chunk_offset, buf, base, pos } => {
                if *pos >= buf.len() {
                    return None;
                }
                let offset = *base + *pos as u64;
                let (opcode, body, next) = match frame(buf, *pos) {
                    Ok(f) => f,
                    Err(FrameFault::Short(d) | FrameFault::Bad(d)) => {
                        *pos = buf.len();
                        return Some(Err(file.malformed(offset, format!("in chunk at byte {chunk_offset}: {d}"))));
                    }
                };
                *pos = next;
                match file.parse(opcode, body, offset) {
                    Ok(r) => (*file, *chunk_offset, offset, r),
                    Err(e) => {
                        *pos = buf.len();
                        return Some(Err(e));
                    }
                }
            }
            ChunkRecords::Decompressed { file, chunk_offset, buf, pos } => {
                if *pos >= buf.len() {
                    return None;
                }
                // Records inside a compressed chunk are reported at the chunk's offset.
                let (opcode, body, next) = match frame(buf, *pos) {
                    Ok(f) => f,
                    Err(FrameFault::Short(d) | FrameFault::Bad(d)) => {
                        *pos = buf.len();
                        return Some(Err(
                            file.malformed(*chunk_offset, format!("in chunk at byte {chunk_offset}: {d}"))
                        ));
                    }
                };
                *pos = next;
                match file.parse(opcode, body, *chunk_offset) {
                    Ok(r) => (*file, *chunk_offset, *chunk_offset, r.into_owned()),
                    Err(e) => {
                        *pos = buf.len();
                        return Some(Err(e));
                    }
                }
            }
        };
        if let Record::Chunk { .. } = record {
            return Some(Err(file.malformed(offset, format!("Chunk record inside the chunk at byte {chunk_offset}"))));
        }
        Some(Ok((offset, record)))
    }
}

/// Decompresses a zstd or lz4 chunk's records into `out` (cleared first), checking its size
/// and CRC. The header's uncompressed_size is only a claim: memory is reserved up front only as
/// far as the compressed bytes could plausibly expand, and a larger claim decompresses as a
/// stream, so only bytes that really come out are allocated. (The mcap crate's chunk reader,
/// used before, reserved what a damaged length asked, exabytes once, and a failed allocation
/// aborts the process: found by the `mcap_file` fuzz target.)
pub(super) fn decompress_chunk(
    file: &McapFile,
    at: u64,
    header: &ChunkHeader,
    data: &[u8],
    out: &mut Vec<u8>,
    zstd: &mut Option<zstd::bulk::Decompressor<'static>>,
) -> Result<(), McapError> {
    use std::io::Read;
    let bad = |detail: String| file.malformed(at, format!("chunk with compression {:?}: {detail}", header.compression));
    let size = usize::try_from(header.uncompressed_size).unwrap_or(usize::MAX);
    out.clear();
    let plausible = data.len().saturating_mul(PLAUSIBLE_RATIO).saturating_add(1 << 20);
    out.reserve(size.min(plausible));
    let limit = (size as u64).saturating_add(1);
    match header.compression.as_str() {
        "zstd" if size <= plausible => {
            if zstd.is_none() {
                *zstd = Some(zstd::bulk::Decompressor::new().map_err(|e| bad(format!("zstd decoder: {e}")))?);
            }
            let dec = zstd.as_mut().expect("set above");
            dec.decompress_to_buffer(data, out).map_err(|e| bad(format!("decompressing: {e}")))?;
        }
        "zstd" => {
            let decoder = zstd::stream::read::Decoder::new(data).map_err(|e| bad(format!("zstd decoder: {e}")))?;
            decoder.take(limit).read_to_end(out).map_err(|e| bad(format!("decompressing: {e}")))?;
        }
        "lz4" => {
            let decoder = lz4::Decoder::new(data).map_err(|e| bad(format!("lz4 decoder: {e}")))?;
            decoder.take(limit).read_to_end(out).map_err(|e| bad(format!("decompressing: {e}")))?;
        }
        other => return Err(bad(format!("unsupported compression {other:?} (MCAP defines zstd and lz4)"))),
    }
    if out.len() != size {
        return Err(bad(format!("decompressed to {} bytes, header says uncompressed_size {size}", out.len())));
    }
    check_chunk_crc(file, at, header, out)
}

/// A chunk's records against its header's CRC (0: none stored).
pub(super) fn check_chunk_crc(file: &McapFile, at: u64, header: &ChunkHeader, records: &[u8]) -> Result<(), McapError> {
    if header.uncompressed_crc != 0 {
        let crc = crc32(records);
        if crc != header.uncompressed_crc {
            return Err(McapError::ChunkCrc {
                path: file.path.clone(),
                offset: at,
                stored: header.uncompressed_crc,
                computed: crc,
            });
        }
    }
    Ok(())
}

/// Whether an Attachment record's body holds its header, data length and CRC: log_time (8),
/// create_time (8), name and media_type (each a u32 length and bytes), data_len (8), then the
/// data and a CRC (4). The mcap crate (0.26) slices the body before it checks this, and panics
/// on a body too short (found by the `mcap_file` fuzz target).
pub(super) fn attachment_fits(body: &[u8]) -> bool {
    let string_end = |at: usize| -> Option<usize> {
        let len = body.get(at..at.checked_add(4)?)?;
        at.checked_add(4)?.checked_add(u32::from_le_bytes(len.try_into().ok()?) as usize)
    };
    let header_end = string_end(16).and_then(string_end).and_then(|at| at.checked_add(8));
    header_end.is_some_and(|end| end.saturating_add(4) <= body.len())
}

/// Frames and parses the record at `*pos` of a chunk's bytes (as [`ChunkRecords`] does) and
/// advances `*pos`. `base`: the file offset of `bytes`, `None` for decompressed bytes (whose
/// records are reported at the chunk's offset).
pub(super) fn frame_step(
    file: &McapFile,
    bytes: &[u8],
    base: Option<u64>,
    chunk_offset: u64,
    pos: &mut usize,
) -> Result<Step, McapError> {
    if *pos >= bytes.len() {
        return Ok(Step::EndOfChunk);
    }
    let offset = base.map_or(chunk_offset, |b| b + *pos as u64);
    let (opcode, body, next) = match frame(bytes, *pos) {
        Ok(f) => f,
        Err(FrameFault::Short(d) | FrameFault::Bad(d)) => {
            *pos = bytes.len();
            return Err(file.malformed(offset, format!("in chunk at byte {chunk_offset}: {d}")));
        }
    };
    *pos = next;
    match file.parse(opcode, body, offset)? {
        Record::Message { header, data } => {
            let start = data.as_ptr() as usize - bytes.as_ptr() as usize;
            Ok(Step::Yield { offset, header, start, end: start + data.len() })
        }
        Record::Chunk { .. } => {
            Err(file.malformed(offset, format!("Chunk record inside the chunk at byte {chunk_offset}")))
        }
        _ => Ok(Step::Skip),
    }
}

pub(super) fn unknown_channel(file: &McapFile, offset: u64, header: &mcap::records::MessageHeader) -> McapError {
    McapError::UnknownChannel {
        path: file.path.clone(),
        offset,
        channel_id: header.channel_id,
        sequence: header.sequence,
    }
}
