//! What the planner hands a sink: contiguous runs of source frames with a role each.

/// The role of one written frame.
///
/// Chunking happens before removal: a removed frame that a kept frame needs as observation
/// history or as part of its action chunk is still written, as context.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameRole {
    /// A training sample.
    Sample,
    /// Written only as history / action-chunk context of a sample.
    Context,
    /// Removed by curation but written anyway because the output keeps every frame
    /// (`prune --mode mask`).
    Removed,
}

/// One output episode: source frames `[start, end)` of one source episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// Index of the source episode in the Source's episode list.
    pub source_index: usize,
    /// The source episode's key (demo name, tfds_id, ...).
    pub source_key: String,
    pub start: usize,
    pub end: usize,
    /// One role per frame of `[start, end)`.
    pub roles: Vec<FrameRole>,
    /// The source episode's length, so a sink can tell a whole-episode copy from a cut.
    pub source_len: usize,
    /// Per-frame scores to write beside the data where the format has a place for them.
    pub scores: Option<SegmentScores>,
}

/// Scores of the frames of a segment, for outputs that record them (`--mode mask`).
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentScores {
    /// Suboptimality before the alpha mix, the reference's `subop_score`.
    pub subop: Option<Vec<f64>>,
    /// Dedup similarity of each frame's chunk.
    pub dedup_max_sim: Option<Vec<f64>>,
    /// Bit 1: removed as suboptimal; bit 2: removed as duplicate; bit 4: removed by an
    /// imported keep mask.
    pub removal_reason: Vec<u8>,
    /// The dedup chunks of the segment's frames, for formats that store them per chunk.
    pub dedup_chunks: Vec<crate::scores::ChunkSimilarity>,
}

impl Segment {
    /// A whole source episode, every frame a sample: what `convert` writes.
    pub fn whole(source_index: usize, source_key: &str, len: usize) -> Segment {
        Segment {
            source_index,
            source_key: source_key.to_string(),
            start: 0,
            end: len,
            roles: vec![FrameRole::Sample; len],
            source_len: len,
            scores: None,
        }
    }

    pub fn len(&self) -> usize {
        self.end - self.start
    }

    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }

    /// True when the segment is the whole source episode with every frame a sample: the
    /// case a sink can serve by copying stored bytes.
    pub fn is_whole_episode(&self) -> bool {
        self.start == 0 && self.end == self.source_len
    }

    pub fn sample_count(&self) -> usize {
        self.roles.iter().filter(|r| **r == FrameRole::Sample).count()
    }

    /// 1 for a sample, 0 for context or removed: the per-step mask written into outputs.
    pub fn sample_mask(&self) -> Vec<u8> {
        self.roles.iter().map(|r| u8::from(*r == FrameRole::Sample)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_mask_marks_only_samples() {
        let seg = Segment {
            source_index: 0,
            source_key: "demo_0".into(),
            start: 2,
            end: 6,
            roles: vec![FrameRole::Context, FrameRole::Sample, FrameRole::Sample, FrameRole::Removed],
            source_len: 10,
            scores: None,
        };
        assert_eq!(seg.len(), 4);
        assert_eq!(seg.sample_mask(), vec![0, 1, 1, 0]);
        assert_eq!(seg.sample_count(), 2);
        assert!(!seg.is_whole_episode());
    }
}
