//! The format-neutral episode model of scizor-convert and the traits every format driver
//! implements.
//!
//! Every driver reads into and writes from these types, so a new format only has to speak
//! this vocabulary; no driver knows another. This crate has no I/O dependencies on purpose:
//! it is the contract between the pipeline (`scizor-convert`) and the drivers (`formats/*`).

pub mod column;
pub mod driver;
pub mod dtype;
pub mod episode;
pub mod error;
pub mod feature_edits;
pub mod finding;
pub mod normalize;
pub mod npy;
pub mod scores;
pub mod segment;
pub mod write_plan;

pub use column::{Column, NumericColumn};
pub use driver::{
    ActionConvention, ActionInfo, DatasetInfo, Driver, EpisodeEntry, FeatureInfo, FeatureKind, FeatureRoles,
    FormatOptions, OpenOptions, Probe, Sink, SinkOptions, SinkReport, SkippedEpisode, Source, TopicInfo,
};
pub use dtype::DType;
pub use episode::{AttrValue, Episode, Provenance};
pub use error::{DriverError, Location};
pub use feature_edits::{first_clash, FeatureEdit, FeatureEdits};
pub use finding::{Check, Finding, FixReport, Severity};
pub use scores::{ChunkSimilarity, EpisodeScores};
pub use segment::{FrameRole, Segment};
