//! `report`: one self-contained HTML page that shows what a curation removes and why.
//!
//! The decision is the one `prune` makes: the same scores, `plan::decide` at the same
//! thresholds and `plan::plan_episode` with the same chunking (cut mode). This module turns
//! it into the numbers of the page ([`Curation`]), reads a few frames of the removed runs
//! ([`thumbs`]), and renders everything as HTML with inline SVG figures and PNG data URIs
//! ([`page`]), so the file opens anywhere with nothing beside it.

pub mod page;
pub mod svg;
pub mod thumbs;

use scizor_episode::driver::{ChunkSimilarity, EpisodeEntry};
use scizor_episode::{FrameRole, Segment};

use crate::curation::plan::{self, Chunking, Decisions, REMOVED_BY_KEEP_MASK, REMOVED_DUPLICATE, REMOVED_SUBOPTIMAL};
use crate::curation::scores::DatasetScores;
use crate::curation::thresholds::{self, Thresholds};

/// Episodes drawn as timelines: all of them up to this many, else this many with the most
/// removed frames.
pub const MAX_TIMELINES: usize = 50;

/// The deletion table: the counts `prune --json` prints for the same input and thresholds.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    pub transitions_in: usize,
    pub transitions_kept: usize,
    pub removed_suboptimal: usize,
    pub removed_duplicate: usize,
    pub removed_both: usize,
    pub removed_by_keep_mask: usize,
    pub context_frames: usize,
    pub frames_written: usize,
    pub episodes_in: usize,
    /// Output episodes: one per segment of written frames.
    pub episodes_out: usize,
    pub episodes_scored: usize,
    /// Episodes with no removed frame.
    pub episodes_untouched: usize,
    /// Episodes with no frame written.
    pub episodes_fully_removed: usize,
}

impl Counts {
    pub fn removed(&self) -> usize {
        self.removed_suboptimal + self.removed_duplicate + self.removed_both + self.removed_by_keep_mask
    }
}

/// A maximal run of removed frames `[start, end)` of one episode, with the union of the
/// removal reasons of its frames.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct RemovedRun {
    pub episode: usize,
    pub start: usize,
    pub end: usize,
    pub reasons: u8,
    /// Frames of the run written anyway as history / action-chunk context.
    pub context: usize,
}

impl RemovedRun {
    pub fn len(&self) -> usize {
        self.end - self.start
    }

    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }
}

/// Everything the page shows about the decision, per episode and in total.
#[derive(Clone, Debug)]
pub struct Curation {
    pub decisions: Decisions,
    /// The segments prune would write (cut mode), per episode.
    pub plan: Vec<Vec<Segment>>,
    /// Per episode, per frame: the written role, None when dropped.
    pub roles: Vec<Vec<Option<FrameRole>>>,
    /// Per episode, the mixed suboptimality score m per frame (None without scores).
    pub mixed: Vec<Option<Vec<f64>>>,
    /// Every dedup chunk's similarity (NaN for singletons) and whether it was flagged.
    pub dedup: Vec<(f64, bool)>,
    pub counts: Counts,
}

/// Decides at `th` and plans with `chunking` exactly as `prune` does, and counts the result.
pub fn curate(scores: &DatasetScores, episodes: &[EpisodeEntry], th: &Thresholds, chunking: Chunking) -> Curation {
    let lens: Vec<usize> = episodes.iter().map(|e| e.len).collect();
    let decisions = plan::decide(scores, &lens, th);
    let plan: Vec<Vec<Segment>> = episodes
        .iter()
        .enumerate()
        .map(|(i, e)| plan::plan_episode(i, &e.key, &decisions.removed[i], chunking))
        .collect();
    let roles: Vec<Vec<Option<FrameRole>>> = plan
        .iter()
        .zip(&lens)
        .map(|(segments, len)| {
            let mut roles = vec![None; *len];
            for s in segments {
                for (f, r) in (s.start..s.end).zip(&s.roles) {
                    roles[f] = Some(*r);
                }
            }
            roles
        })
        .collect();
    let mixed = scores.episodes.iter().map(|e| e.subop.as_ref().map(|s| thresholds::alpha_mix(s, th.alpha))).collect();
    // The flags decide() applied, from the same call on the same chunks in the same order.
    let chunks: Vec<&ChunkSimilarity> = scores.episodes.iter().flat_map(|e| e.dedup_chunks.iter()).collect();
    let flags = match th.dedup {
        Some(rule) => thresholds::flag_duplicate_chunks(rule, th.dedup_method, &chunks).0,
        None => vec![false; chunks.len()],
    };
    let dedup = chunks.iter().zip(flags).map(|(c, f)| (c.max_sim, f)).collect();

    let tally = plan::RemovalTally::of(&decisions.removed);
    let mut counts = Counts {
        transitions_in: lens.iter().sum(),
        transitions_kept: tally.kept,
        removed_suboptimal: tally.suboptimal,
        removed_duplicate: tally.duplicate,
        removed_both: tally.both,
        removed_by_keep_mask: tally.keep_mask,
        episodes_in: episodes.len(),
        episodes_scored: scores.scored_episodes(),
        ..Default::default()
    };
    for removed in &decisions.removed {
        if removed.iter().all(|r| *r == 0) {
            counts.episodes_untouched += 1;
        }
    }
    for segments in &plan {
        if segments.is_empty() {
            counts.episodes_fully_removed += 1;
        }
        for seg in segments {
            counts.episodes_out += 1;
            counts.frames_written += seg.len();
            counts.context_frames += seg.roles.iter().filter(|r| **r == FrameRole::Context).count();
        }
    }
    Curation { decisions, plan, roles, mixed, dedup, counts }
}

impl Curation {
    /// Every maximal run of removed frames, in dataset order.
    pub fn removed_runs(&self) -> Vec<RemovedRun> {
        let mut runs = Vec::new();
        for (ep, removed) in self.decisions.removed.iter().enumerate() {
            let mut f = 0;
            while f < removed.len() {
                if removed[f] == 0 {
                    f += 1;
                    continue;
                }
                let start = f;
                let mut reasons = 0;
                let mut context = 0;
                while f < removed.len() && removed[f] != 0 {
                    reasons |= removed[f];
                    context += usize::from(self.roles[ep][f] == Some(FrameRole::Context));
                    f += 1;
                }
                runs.push(RemovedRun { episode: ep, start, end: f, reasons, context });
            }
        }
        runs
    }

    pub fn removed_in(&self, episode: usize) -> usize {
        self.decisions.removed[episode].iter().filter(|r| **r != 0).count()
    }

    /// The episodes to draw as timelines: every one when there are at most `max`, in
    /// dataset order; else the `max` with the most removed frames, most first (ties in
    /// dataset order).
    pub fn timeline_episodes(&self, max: usize) -> Vec<usize> {
        let n = self.decisions.removed.len();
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
        let thr = self.decisions.subop_threshold;
        self.mixed.iter().flatten().flatten().map(|m| (*m, thr.is_some_and(|t| *m > t))).collect()
    }
}

/// Names for the bits of a removal reason, for labels.
pub fn reason_label(reasons: u8) -> String {
    let mut parts = Vec::new();
    if reasons & REMOVED_SUBOPTIMAL != 0 {
        parts.push("suboptimal");
    }
    if reasons & REMOVED_DUPLICATE != 0 {
        parts.push("duplicate");
    }
    if reasons & REMOVED_BY_KEEP_MASK != 0 {
        parts.push("keep mask");
    }
    if parts.is_empty() {
        "kept".into()
    } else {
        parts.join(" + ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curation::scores::EpisodeScoreSet;
    use crate::curation::thresholds::{FractionMethod, Rule};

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
