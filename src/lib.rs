//! scizor-convert: move robot-learning datasets between formats without losing anything,
//! and curate them with SCIZOR scores, writing the result back in the native format.
//!
//! The pipeline, left to right (docs/architecture.md): a format driver's Source yields
//! episodes, `normalize` gives the 7-DoF delta end-effector view and the timeline,
//! `curation` turns scores into a plan of segments, and a Sink writes them natively.

pub mod cli;
pub mod curation;
pub mod error;
/// Lives in the episode crate so drivers can form the 7-DoF action too (MCAP from poses).
pub use scizor_episode::normalize;
pub mod output;
pub mod panic_boundary;
pub mod pipeline;
pub mod progress;
pub mod registry;
pub mod report;
pub mod selection;
pub mod shard;
pub mod supervise;
