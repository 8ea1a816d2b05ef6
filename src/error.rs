//! The library's one error type. Every step of the pipeline returns it: outputs, the driver
//! registry, the drivers themselves (their `DriverError` names file, episode and key), score
//! tables, the suboptimality and dedup maths. The CLI (`cli::CliError`) turns any error into
//! the documented one-line message and the exit code.

use scizor_episode::DriverError;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A driver's error: file, episode and key of what is wrong.
    #[error(transparent)]
    Driver(#[from] DriverError),

    // Outputs (`output`).
    #[error("{0}: the output is the input; write to another path")]
    IsInput(String),
    #[error("{0}: already exists; pass --force to replace it")]
    Exists(String),
    #[error("{0}: the output's folder does not exist")]
    NoParent(String),
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    /// A panic caught at the episode boundary (`panic_boundary`): a bug met on what a file holds.
    #[error("{input}: episode {episode}: the reader failed on what the file holds ({message}); the file is likely damaged, and this is a bug in scizor-convert: please report it")]
    Panicked { input: String, episode: String, message: String },
    #[error("nothing to write: no inputs")]
    NoInputs,

    // Formats (`registry`).
    #[error("unknown format {0:?}; known formats: {1}")]
    UnknownFormat(String, String),
    #[error("{0}: no such file or directory")]
    Missing(String),
    #[error("{0}: not a format scizor-convert reads (known formats: {1}); name one with --from")]
    Unrecognised(String, String),
    #[error("{0}: cannot tell the output format from the name; name one with --to ({1})")]
    UnknownOutput(String, String),

    /// A score, probability or embedding table that cannot be used (`curation::scores`,
    /// `curation::external`).
    #[error("{file}: {message}")]
    Table { file: String, message: String },

    // Suboptimality from progress probabilities (`curation::subopt`).
    #[error("{0}")]
    Timeline(String),
    #[error("episode {episode}: frame {frame} has {found} probabilities, expected one per bin ({expected})")]
    WrongBins { episode: usize, frame: usize, found: usize, expected: usize },
    #[error("bin edges must ascend from 0 and give at least two bins, got {0:?}")]
    BadBins(Vec<f64>),
    #[error("the window of {steps} steps is shorter than 2 steps at {fps} Hz: the reference's aggregation breaks")]
    WindowTooShort { steps: usize, fps: f64 },

    // State-action deduplication (`curation::dedup`).
    #[error("modality weights must sum to 1, got {0}")]
    Weights(f64),
    #[error("modality {modality} has {found} chunks, expected {expected}")]
    ChunkCount { modality: usize, found: usize, expected: usize },
    #[error("modality {modality}: chunk {chunk} has {found} values, expected {expected}")]
    Width { modality: usize, chunk: usize, found: usize, expected: usize },
}
