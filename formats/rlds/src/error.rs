//! The RLDS crate's one error type: what can be wrong with a features.json tree, an OXE
//! profile's view of an episode, or the framing of a TFRecord file. The driver turns it into a
//! `DriverError` naming the file and episode at its boundary.

#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RldsError {
    /// A features.json tree (or a declaration into it) that does not describe RLDS features.
    #[error("feature {path}: {message}")]
    Spec { path: String, message: String },

    // An OXE profile could not produce its vector from an episode. Every variant names the
    // dataset, so a failure in a multi-dataset run says where it came from.
    #[error("OXE profile {dataset}: its {encoding} action has no 7-DoF EEF form")]
    NotUnifiable { dataset: String, encoding: String },
    #[error("OXE profile {dataset}: step feature `{key}` is missing")]
    MissingKey { dataset: String, key: String },
    #[error("OXE profile {dataset}: step feature `{key}` is misshaped: {detail}")]
    Misshaped { dataset: String, key: String, detail: String },
    #[error("OXE profile {dataset}: the action parts give {width} values per step, not 7")]
    ActionWidth { dataset: String, width: usize },

    // A TFRecord framing problem, with the byte offset of the record it concerns.
    #[error("record {index} at byte offset {offset}: truncated ({needed} bytes needed, {available} left in the file)")]
    Truncated { index: usize, offset: u64, needed: u64, available: u64 },
    #[error("record {index} at byte offset {offset}: length CRC mismatch (stored {stored:#010x}, computed {computed:#010x})")]
    LengthCrc { index: usize, offset: u64, stored: u32, computed: u32 },
    #[error("record {index} at byte offset {offset}: payload CRC mismatch (stored {stored:#010x}, computed {computed:#010x}): corrupted record")]
    DataCrc { index: usize, offset: u64, stored: u32, computed: u32 },
}
