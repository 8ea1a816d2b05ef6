//! `report`: one self-contained HTML page that shows what a curation removes and why.
//!
//! The decision is the one `prune` makes, from the same entry point
//! ([`crate::curation::decision::decide`], cut mode). This module adds what only the page
//! needs (which timelines to draw, the mixed scores against their threshold), reads a few
//! frames of the removed runs ([`thumbs`]), and renders everything as HTML with inline SVG
//! figures and PNG data URIs ([`page`]), so the file opens anywhere with nothing beside it.

pub mod page;
pub mod svg;
pub mod thumbs;

use crate::curation::decision::REASONS;
pub use crate::curation::decision::{Counts, Decision, RemovedRun};

/// Episodes drawn as timelines: all of them up to this many, else this many with the most
/// removed frames.
pub const MAX_TIMELINES: usize = 50;

/// What the page shows of a decision beyond the decision itself.
impl Decision {
    /// The episodes to draw as timelines: every one when there are at most `max`, in
    /// dataset order; else the `max` with the most removed frames, most first (ties in
    /// dataset order).
    pub fn timeline_episodes(&self, max: usize) -> Vec<usize> {
        let n = self.removal.removed.len();
        if n <= max {
            return (0..n).collect();
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&i| (std::cmp::Reverse(self.removed_in(i)), i));
        order.truncate(max);
        order
    }

    /// Every mixed score of the dataset and whether it is above the suboptimality threshold.
    pub fn mixed_values(&self) -> Vec<(f64, bool)> {
        let thr = self.removal.subop_threshold;
        self.mixed.iter().flatten().flatten().map(|m| (*m, thr.is_some_and(|t| *m > t))).collect()
    }
}

/// Names for the bits of a removal reason, for labels.
pub fn reason_label(reasons: u8) -> String {
    let parts: Vec<&str> =
        REASONS.iter().filter(|(bit, _, _)| reasons & bit != 0).map(|(_, _, label)| *label).collect();
    if parts.is_empty() {
        "kept".into()
    } else {
        parts.join(" + ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curation::decision::{decide, DecisionSettings, OutputMode, REMOVED_DUPLICATE, REMOVED_SUBOPTIMAL};
    use crate::curation::plan::Chunking;
    use crate::curation::scores::{DatasetScores, EpisodeScoreSet};
    use crate::curation::thresholds::{FractionMethod, Rule, Thresholds};
    use scizor_episode::{ChunkSimilarity, EpisodeEntry};

    fn curate(scores: &DatasetScores, episodes: &[EpisodeEntry], th: &Thresholds, chunking: Chunking) -> Decision {
        let settings = DecisionSettings {
            thresholds: th.clone(),
            chunking,
            mode: OutputMode::Cut,
            use_keep: false,
            rules: vec![],
        };
        decide(scores, episodes, &settings)
    }

    fn entry(key: &str, len: usize) -> EpisodeEntry {
        EpisodeEntry { key: key.into(), len }
    }

    fn absolute(subop: f64) -> Thresholds {
        Thresholds {
            subop: Some(Rule::Absolute(subop)),
            dedup: Some(Rule::Absolute(0.9)),
            dedup_method: FractionMethod::Rank,
            alpha: 0.0,
            per_dataset: false,
        }
    }

    #[test]
    fn counts_runs_and_roles_follow_the_plan() {
        let scores = DatasetScores {
            origin: "test".into(),
            episodes: vec![
                EpisodeScoreSet {
                    subop: Some(vec![0.0, 0.9, 0.9, 0.0, 0.0, 0.0, 0.9, 0.0]),
                    dedup_chunks: vec![
                        ChunkSimilarity { start: 0, end: 4, max_sim: 0.5 },
                        ChunkSimilarity { start: 4, end: 8, max_sim: 0.95 },
                    ],
                    ..Default::default()
                },
                EpisodeScoreSet { subop: Some(vec![0.9, 0.9]), ..Default::default() },
                EpisodeScoreSet::default(),
            ],
        };
        let eps = [entry("a", 8), entry("b", 2), entry("c", 3)];
        let c = curate(&scores, &eps, &absolute(0.5), Chunking { history: 2, horizon: 1, merge_gap: 0 });
        // a: removed 1, 2 (subop), 4..8 (dup; 6 both). Samples 0, 3: frame 2 is context of 3.
        assert_eq!(c.counts.transitions_in, 13);
        assert_eq!(c.counts.transitions_kept, 2 + 3);
        assert_eq!(c.counts.removed_suboptimal, 2 + 2);
        assert_eq!(c.counts.removed_duplicate, 3);
        assert_eq!(c.counts.removed_both, 1);
        assert_eq!(c.counts.context_frames, 1);
        assert_eq!(c.counts.episodes_out, 3, "a: [0,1) and [2,4); c whole");
        assert_eq!(c.counts.episodes_fully_removed, 1);
        assert_eq!(c.counts.episodes_untouched, 1);
        assert_eq!(c.counts.removed() + c.counts.transitions_kept, c.counts.transitions_in);
        let runs = c.removed_runs();
        assert_eq!(runs.len(), 3);
        assert_eq!((runs[0].start, runs[0].end, runs[0].context), (1, 3, 1));
        assert_eq!((runs[1].start, runs[1].end, runs[1].reasons), (4, 8, REMOVED_SUBOPTIMAL | REMOVED_DUPLICATE));
        assert_eq!((runs[2].episode, runs[2].len()), (1, 2));
        assert_eq!(c.dedup, vec![(0.5, false), (0.95, true)]);
        assert_eq!(c.mixed_values().iter().filter(|(_, r)| *r).count(), 5);
        assert_eq!(reason_label(runs[1].reasons), "suboptimal + duplicate");
    }

    #[test]
    fn many_episodes_show_the_most_removed_first() {
        let scores = |n: usize| DatasetScores {
            origin: "t".into(),
            episodes: (0..n)
                .map(|i| EpisodeScoreSet {
                    subop: Some((0..10).map(|f| if f < i % 7 { 1.0 } else { 0.0 }).collect()),
                    ..Default::default()
                })
                .collect(),
        };
        let n = 60;
        let eps: Vec<EpisodeEntry> = (0..n).map(|i| entry(&format!("d{i}"), 10)).collect();
        let c = curate(&scores(n), &eps, &absolute(0.5), Chunking::default());
        let shown = c.timeline_episodes(MAX_TIMELINES);
        assert_eq!(shown.len(), MAX_TIMELINES);
        assert_eq!(shown[0], 6, "6 removed frames, the first such episode");
        let removed: Vec<usize> = shown.iter().map(|&i| c.removed_in(i)).collect();
        assert!(removed.windows(2).all(|w| w[0] >= w[1]), "{removed:?}");
        // The 10 left out have the fewest removed frames.
        let min_shown = *removed.last().unwrap();
        assert!((0..n).filter(|i| !shown.contains(i)).all(|i| c.removed_in(i) <= min_shown));
        let few = curate(&scores(5), &eps[..5], &absolute(0.5), Chunking::default());
        assert_eq!(few.timeline_episodes(MAX_TIMELINES), vec![0, 1, 2, 3, 4]);
    }
}
