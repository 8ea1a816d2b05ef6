//! Curation: scores in, a plan of segments out.
//!
//! `scores` gathers per-transition suboptimality and per-chunk dedup similarity (from the
//! dataset itself or a sidecar table), `thresholds` turns them into a removal mask the way
//! the SCIZOR reference does, and `plan` applies chunking before removal to cut episodes
//! into segments whose samples keep their full history and action chunk; `rules` marks frames
//! for what they are (still stretches, ranges a person chose) rather than for a score. `decision` is the
//! one entry point that puts thresholds and plan together: every command that needs to know
//! what is removed asks it.

pub mod decision;
pub mod dedup;
pub mod external;
pub mod partial;
pub mod plan;
pub mod progress;
pub mod rules;
pub mod scores;
pub mod scoring;
pub mod subopt;
pub mod thresholds;
