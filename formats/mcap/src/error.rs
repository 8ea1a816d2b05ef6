//! The MCAP crate's one error type: reading a file (every such variant names the file and,
//! where there is one, the byte offset of the offending record; for records inside a compressed
//! chunk, the offset of the chunk record), writing one, parsing a ros2msg schema, and decoding a
//! CDR payload (offsets there are positions in the message bytes, header included).

use std::path::{Path, PathBuf};

use crate::cdr::DataErrorKind;

#[derive(Debug, thiserror::Error)]
pub enum McapError {
    // Reading a file.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: byte {offset}: not an MCAP file: {detail}", path.display())]
    BadMagic { path: PathBuf, offset: u64, detail: String },
    /// The file (or a record inside a chunk) ends in the middle of a record.
    #[error("{}: byte {offset}: truncated: {detail}", path.display())]
    Truncated { path: PathBuf, offset: u64, detail: String },
    /// A structurally invalid record (bad opcode, nested chunk, size or CRC mismatch, ...).
    #[error("{}: byte {offset}: {detail}", path.display())]
    Malformed { path: PathBuf, offset: u64, detail: String },
    /// A chunk's records do not have the CRC its header stores.
    #[error("{}: byte {offset}: chunk CRC mismatch: stored {stored:08x}, computed {computed:08x}", path.display())]
    ChunkCrc { path: PathBuf, offset: u64, stored: u32, computed: u32 },
    /// The `mcap` crate failed to parse or decompress a record.
    #[error("{}: byte {offset}: {what}: {source}", path.display())]
    Record {
        path: PathBuf,
        offset: u64,
        what: String,
        #[source]
        source: mcap::McapError,
    },
    /// A message on a channel id that no Channel record (before it) defines.
    #[error("{}: byte {offset}: message (sequence {sequence}) on unknown channel {channel_id}", path.display())]
    UnknownChannel { path: PathBuf, offset: u64, channel_id: u16, sequence: u32 },
    /// A channel naming a schema id that no Schema record defines (a damaged record, often).
    #[error("{}: channel {channel_id} ({topic}) references schema {schema_id}, which the recording does not define (a damaged Schema or Channel record)", path.display())]
    UnknownSchema { path: PathBuf, channel_id: u16, topic: String, schema_id: u16 },

    // Writing a file (`rewrite`).
    #[error("{path}: {what}: {}", write_detail(source))]
    Write { path: String, what: String, source: mcap::McapError },
    #[error("{path}: {source}")]
    WriteIo { path: String, source: std::io::Error },

    // A ros2msg schema text that cannot be parsed or resolved (`ros2msg`).
    #[error("ros2msg schema for {type_name}, line {line}: {message}: `{text}`")]
    SchemaSyntax { type_name: String, line: usize, text: String, message: String },
    #[error("ros2msg schema: type `{referenced}` used by field `{field}` of {type_name} (line {line}) is not defined in the schema")]
    SchemaUnknownType { type_name: String, field: String, referenced: String, line: usize },
    #[error("ros2msg schema: bad type name `{0}`")]
    BadTypeName(String),
    #[error("ros2msg schema: {0} is defined twice with different fields")]
    SchemaConflict(String),
    #[error("ros2msg schema: {0} contains itself")]
    Recursive(String),
    #[error("ros2msg schema for {type_name}: {message}")]
    SchemaUnsupported { type_name: String, message: String },

    // A CDR payload that cannot be decoded (`cdr`).
    #[error("message encoding `{0}` is not `cdr`: not a ROS 2 CDR payload, refusing to decode")]
    UnsupportedMessageEncoding(String),
    #[error("schema encoding `{encoding}` of {schema} is not supported (only `ros2msg`)")]
    UnsupportedSchemaEncoding { encoding: String, schema: String },
    #[error("channel `{0}` has no schema; a CDR payload cannot be decoded without one")]
    NoSchema(String),
    #[error("schema text is not UTF-8 ({0})")]
    SchemaNotUtf8(String),
    #[error("message type `{0}` is not in the registry")]
    UnknownType(String),
    #[error("CDR encapsulation header: {0}")]
    Encapsulation(String),
    #[error("CDR {type_name} field `{path}` at byte {offset}: {kind}")]
    Data { type_name: String, path: String, offset: usize, kind: DataErrorKind },
}

impl McapError {
    /// As a driver error: located at the file the error names (the input, for a damaged
    /// record met while writing), else at `fallback`; the file is said once.
    pub fn located(self, fallback: &Path) -> scizor_episode::DriverError {
        let text = self.to_string();
        match self.path() {
            Some(path) => {
                let prefix = format!("{}: ", path.display());
                let message = text.strip_prefix(&prefix).unwrap_or(&text).to_string();
                scizor_episode::DriverError::new(path, message)
            }
            None => scizor_episode::DriverError::new(fallback, text),
        }
    }

    /// The byte offset in the file the error refers to, if any.
    pub fn offset(&self) -> Option<u64> {
        match self {
            McapError::BadMagic { offset, .. }
            | McapError::Truncated { offset, .. }
            | McapError::Malformed { offset, .. }
            | McapError::ChunkCrc { offset, .. }
            | McapError::Record { offset, .. }
            | McapError::UnknownChannel { offset, .. } => Some(*offset),
            _ => None,
        }
    }

    /// The file a reading error refers to (None for schema and payload errors, which the caller
    /// places).
    pub fn path(&self) -> Option<&Path> {
        match self {
            McapError::Io { path, .. }
            | McapError::BadMagic { path, .. }
            | McapError::Truncated { path, .. }
            | McapError::Malformed { path, .. }
            | McapError::ChunkCrc { path, .. }
            | McapError::Record { path, .. }
            | McapError::UnknownChannel { path, .. }
            | McapError::UnknownSchema { path, .. } => Some(path),
            _ => None,
        }
    }

    /// Whether the error is the file ending in the middle of a record (e.g. a recording that
    /// was cut off), as opposed to corrupt content.
    pub fn is_truncation(&self) -> bool {
        matches!(self, McapError::Truncated { .. })
    }
}

/// The mcap crate's I/O error says only "I/O error from writing"; the OS's reason (No space left
/// on device, File too large) is its source.
fn write_detail(error: &mcap::McapError) -> String {
    match error {
        mcap::McapError::Io(io) => format!("{error}: {io}"),
        other => other.to_string(),
    }
}
