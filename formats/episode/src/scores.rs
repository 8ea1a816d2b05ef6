//! Scores as the SCIZOR reference stores them inside a dataset: what a Source hands the
//! pipeline (`Source::native_scores`) and a Segment carries back to a sink that writes them.
//! Below both the driver traits and the segments, which use it.

/// Per-dedup-chunk similarity as the SCIZOR reference stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct ChunkSimilarity {
    pub start: usize,
    pub end: usize,
    /// NaN for a singleton cluster.
    pub max_sim: f64,
}

/// Scores a dataset carries inside itself (the SCIZOR reference layouts).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EpisodeScores {
    /// Per-transition suboptimality before the alpha mix.
    pub subop: Option<Vec<f64>>,
    pub dedup_chunks: Option<Vec<ChunkSimilarity>>,
}
