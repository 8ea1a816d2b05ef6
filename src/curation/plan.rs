//! From a removal mask to segments: chunking before removal decides what is written (the
//! mask itself is [`super::decision`]'s).
//!
//! For a consumer with observation history H and action chunk K, a kept frame t needs frames
//! [t-H+1, t+K-1] of its source trajectory. Those frames are written even when removed, as
//! context; everything else removed is dropped. Each maximal run of written frames becomes
//! one output episode, so every sample sees exactly the history and chunk it had in the full
//! trajectory (scizor-method.md §8).

use scizor_episode::segment::SegmentScores;
use scizor_episode::ChunkSimilarity;
use scizor_episode::{FrameRole, Segment};

/// The consumer's window: history H, action chunk K (both >= 1), and the longest run of
/// dropped frames that is written as context anyway to avoid splitting an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Chunking {
    pub history: usize,
    pub horizon: usize,
    pub merge_gap: usize,
}

impl Default for Chunking {
    fn default() -> Self {
        Self { history: 1, horizon: 1, merge_gap: 0 }
    }
}

/// The role of every frame of one episode; None means dropped.
pub fn frame_roles(removed: &[u8], chunking: Chunking) -> Vec<Option<FrameRole>> {
    let len = removed.len();
    let history = chunking.history.max(1);
    let horizon = chunking.horizon.max(1);
    // Difference array over the context windows [t-H+1, t+K-1] of every sample t.
    let mut cover = vec![0i64; len + 1];
    for (t, r) in removed.iter().enumerate() {
        if *r == 0 {
            cover[t.saturating_sub(history - 1)] += 1;
            cover[(t + horizon).min(len)] -= 1;
        }
    }
    let mut roles = Vec::with_capacity(len);
    let mut running = 0;
    for (t, r) in removed.iter().enumerate() {
        running += cover[t];
        roles.push(match (*r == 0, running > 0) {
            (true, _) => Some(FrameRole::Sample),
            (false, true) => Some(FrameRole::Context),
            (false, false) => None,
        });
    }
    // Short gaps are written as context rather than split the episode.
    if chunking.merge_gap > 0 {
        let mut t = 0;
        while t < len {
            if roles[t].is_some() {
                t += 1;
                continue;
            }
            let gap_start = t;
            while t < len && roles[t].is_none() {
                t += 1;
            }
            let bounded = gap_start > 0 && t < len;
            if bounded && t - gap_start <= chunking.merge_gap {
                roles[gap_start..t].iter_mut().for_each(|r| *r = Some(FrameRole::Context));
            }
        }
    }
    roles
}

/// Cuts one episode into segments of written frames.
pub fn plan_episode(index: usize, key: &str, removed: &[u8], chunking: Chunking) -> Vec<Segment> {
    let roles = frame_roles(removed, chunking);
    let mut segments = Vec::new();
    let mut t = 0;
    while t < roles.len() {
        if roles[t].is_none() {
            t += 1;
            continue;
        }
        let start = t;
        while t < roles.len() && roles[t].is_some() {
            t += 1;
        }
        segments.push(Segment {
            source_index: index,
            source_key: key.to_string(),
            start,
            end: t,
            roles: roles[start..t].iter().map(|r| r.unwrap()).collect(),
            source_len: roles.len(),
            scores: None,
        });
    }
    segments
}

/// `--mode mask`: the whole episode, removed frames flagged instead of cut, scores attached.
pub fn mask_episode(
    index: usize,
    key: &str,
    removed: &[u8],
    subop: Option<&Vec<f64>>,
    chunks: &[ChunkSimilarity],
) -> Segment {
    let mut dedup = vec![f64::NAN; removed.len()];
    for c in chunks {
        let end = c.end.min(removed.len());
        dedup[c.start.min(end)..end].fill(c.max_sim);
    }
    Segment {
        source_index: index,
        source_key: key.to_string(),
        start: 0,
        end: removed.len(),
        roles: removed.iter().map(|r| if *r == 0 { FrameRole::Sample } else { FrameRole::Removed }).collect(),
        source_len: removed.len(),
        scores: Some(SegmentScores {
            subop: subop.cloned(),
            dedup_max_sim: if chunks.is_empty() { None } else { Some(dedup) },
            removal_reason: removed.to_vec(),
            dedup_chunks: chunks.to_vec(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curation::decision::REMOVED_SUBOPTIMAL;

    fn mask(pattern: &str) -> Vec<u8> {
        pattern.bytes().map(|b| if b == b'x' { REMOVED_SUBOPTIMAL } else { 0 }).collect()
    }

    fn ranges(segments: &[Segment]) -> Vec<(usize, usize)> {
        segments.iter().map(|s| (s.start, s.end)).collect()
    }

    #[test]
    fn without_context_removed_frames_split_the_episode() {
        let segs = plan_episode(0, "demo_0", &mask("..xx...x.."), Chunking::default());
        assert_eq!(ranges(&segs), vec![(0, 2), (4, 7), (8, 10)]);
        assert!(segs.iter().all(|s| s.roles.iter().all(|r| *r == FrameRole::Sample)));
    }

    #[test]
    fn history_and_horizon_keep_context_frames() {
        // H = 2 needs one frame before each sample, K = 3 two frames after.
        let c = Chunking { history: 2, horizon: 3, merge_gap: 0 };
        let segs = plan_episode(0, "d", &mask("xxxx.xxxxxx.xx"), c);
        assert_eq!(ranges(&segs), vec![(3, 7), (10, 14)]);
        use FrameRole::*;
        assert_eq!(segs[0].roles, vec![Context, Sample, Context, Context]);
        assert_eq!(segs[1].roles, vec![Context, Sample, Context, Context]);
    }

    #[test]
    fn segments_closer_than_the_needed_context_merge() {
        // Samples at 2 and 6; with K = 3 frame 2 needs 3..4, with H = 2 frame 6 needs 5:
        // the windows touch, so one segment.
        let c = Chunking { history: 2, horizon: 3, merge_gap: 0 };
        let segs = plan_episode(0, "d", &mask("xx.xxx.xx"), c);
        assert_eq!(ranges(&segs), vec![(1, 9)]);
        // A gap of one dropped frame splits unless merge_gap allows it.
        let split = plan_episode(0, "d", &mask(".xxx."), Chunking { history: 1, horizon: 2, merge_gap: 0 });
        assert_eq!(ranges(&split), vec![(0, 2), (4, 5)]);
        let merged = plan_episode(0, "d", &mask(".xxx."), Chunking { history: 1, horizon: 2, merge_gap: 2 });
        assert_eq!(ranges(&merged), vec![(0, 5)]);
        assert_eq!(merged[0].sample_count(), 2);
    }

    #[test]
    fn fully_removed_episodes_vanish_and_whole_ones_stay_whole() {
        assert!(plan_episode(0, "d", &mask("xxxx"), Chunking { history: 10, horizon: 10, merge_gap: 0 }).is_empty());
        let whole = plan_episode(0, "d", &mask("...."), Chunking::default());
        assert!(whole.len() == 1 && whole[0].is_whole_episode());
    }
}
