//! TFRecord framing: `u64 length | masked crc32c(length) | payload | masked crc32c(payload)`,
//! all little-endian (tensorflow/core/lib/io/record_writer.h).
//!
//! Reading works on a byte slice (a memory-mapped shard): finding the records only touches
//! their 12-byte headers, so listing a shard of large episodes costs a few pages per record,
//! and the payload CRC is checked when the payload itself is read.

use std::io::{self, Write};

use crate::error::RldsError;

/// 8 bytes of length, 4 of its CRC, 4 of the payload CRC.
pub const FRAMING_BYTES: u64 = 16;

const MASK_DELTA: u32 = 0xA282_EAD8;

/// The CRC32C TFRecord stores: rotated and offset so a CRC of data that holds CRCs is not
/// itself trivially structured.
pub fn masked_crc(data: &[u8]) -> u32 {
    let crc = crc32c::crc32c(data);
    (crc.rotate_right(15)).wrapping_add(MASK_DELTA)
}

/// Where one record lies in its shard.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RecordSpan {
    /// Byte offset of the record's length field.
    pub offset: u64,
    /// Payload length.
    pub len: u64,
}

impl RecordSpan {
    pub fn payload_start(&self) -> u64 {
        self.offset + 12
    }

    pub fn end(&self) -> u64 {
        self.offset + self.len + FRAMING_BYTES
    }
}

fn le_u32(bytes: &[u8]) -> u32 {
    u32::from_le_bytes(bytes[..4].try_into().expect("4 bytes"))
}

/// Lists the records of a shard, checking each length CRC and that every record fits.
pub fn scan(bytes: &[u8]) -> Result<Vec<RecordSpan>, RldsError> {
    let total = bytes.len() as u64;
    let mut spans = Vec::new();
    let mut offset = 0u64;
    while offset < total {
        let index = spans.len();
        let left = total - offset;
        if left < 12 {
            return Err(RldsError::Truncated { index, offset, needed: 12, available: left });
        }
        let header = &bytes[offset as usize..offset as usize + 12];
        let stored = le_u32(&header[8..]);
        let computed = masked_crc(&header[..8]);
        if stored != computed {
            return Err(RldsError::LengthCrc { index, offset, stored, computed });
        }
        let len = u64::from_le_bytes(header[..8].try_into().expect("8 bytes"));
        let needed = len.saturating_add(FRAMING_BYTES);
        if needed > left {
            return Err(RldsError::Truncated { index, offset, needed, available: left });
        }
        spans.push(RecordSpan { offset, len });
        offset += needed;
    }
    Ok(spans)
}

/// The payload of a listed record, its CRC checked.
pub fn payload(bytes: &[u8], index: usize, span: RecordSpan) -> Result<&[u8], RldsError> {
    let start = span.payload_start() as usize;
    let end = start + span.len as usize;
    let data = &bytes[start..end];
    let stored = le_u32(&bytes[end..end + 4]);
    let computed = masked_crc(data);
    if stored != computed {
        return Err(RldsError::DataCrc { index, offset: span.offset, stored, computed });
    }
    Ok(data)
}

/// Writes framed records and counts what `dataset_info.json` needs.
pub struct RecordWriter<W: Write> {
    inner: W,
    records: u64,
    payload_bytes: u64,
}

impl<W: Write> RecordWriter<W> {
    pub fn new(inner: W) -> Self {
        Self { inner, records: 0, payload_bytes: 0 }
    }

    pub fn write(&mut self, payload: &[u8]) -> io::Result<()> {
        let len = (payload.len() as u64).to_le_bytes();
        self.inner.write_all(&len)?;
        self.inner.write_all(&masked_crc(&len).to_le_bytes())?;
        self.inner.write_all(payload)?;
        self.inner.write_all(&masked_crc(payload).to_le_bytes())?;
        self.records += 1;
        self.payload_bytes += payload.len() as u64;
        Ok(())
    }

    pub fn records(&self) -> u64 {
        self.records
    }

    /// Payload bytes written: TFDS's `numBytes` excludes the framing.
    pub fn payload_bytes(&self) -> u64 {
        self.payload_bytes
    }

    /// Bytes on disk so far.
    pub fn file_bytes(&self) -> u64 {
        self.payload_bytes + self.records * FRAMING_BYTES
    }

    pub fn into_inner(self) -> W {
        self.inner
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_check_value_and_mask() {
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        let crc = crc32c::crc32c(b"123456789");
        let masked = masked_crc(b"123456789");
        let r = masked.wrapping_sub(MASK_DELTA);
        assert_eq!(r.rotate_left(15), crc, "unmask undoes the mask (TF writes it as (r >> 17) | (r << 15))");
    }

    #[test]
    fn written_records_scan_back_and_a_flipped_byte_is_caught() {
        let mut writer = RecordWriter::new(Vec::new());
        writer.write(b"hello").unwrap();
        writer.write(b"").unwrap();
        writer.write(&[7u8; 300]).unwrap();
        assert_eq!(writer.payload_bytes(), 305);
        assert_eq!(writer.file_bytes(), 305 + 48);
        let mut bytes = writer.into_inner();
        let spans = scan(&bytes).unwrap();
        assert_eq!(spans.len(), 3);
        assert_eq!(spans[1], RecordSpan { offset: 21, len: 0 });
        assert_eq!(payload(&bytes, 0, spans[0]).unwrap(), b"hello");
        bytes[12 + 2] ^= 0xff;
        let err = payload(&bytes, 0, spans[0]).unwrap_err();
        assert!(matches!(err, RldsError::DataCrc { index: 0, offset: 0, .. }), "{err}");
    }

    #[test]
    fn truncation_and_bad_length_crc_name_the_offset() {
        let mut writer = RecordWriter::new(Vec::new());
        writer.write(b"first").unwrap();
        writer.write(b"second record").unwrap();
        let bytes = writer.into_inner();
        let cut = &bytes[..bytes.len() - 3];
        assert_eq!(scan(cut).unwrap_err(), RldsError::Truncated { index: 1, offset: 21, needed: 29, available: 26 });
        let mut bad = bytes.clone();
        bad[21] ^= 1;
        assert!(matches!(scan(&bad).unwrap_err(), RldsError::LengthCrc { index: 1, offset: 21, .. }));
    }
}
