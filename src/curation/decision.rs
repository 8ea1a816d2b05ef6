//! The curation decision, made in one place: scores and settings in; the thresholds resolved,
//! each transition's removal reasons, the segments to write with their context, and the counts
//! out. `prune` writes the segments, `report` draws them, `score` stores the keep column, and
//! a sharded run's reduce step will call the same entry point, so none of them can disagree.

use scizor_episode::{ChunkSimilarity, EpisodeEntry, FrameRole, Segment};

use super::plan::{self, Chunking};
use super::rules::RuleRemoval;
use super::scores::DatasetScores;
use super::thresholds::{self, Thresholds};

pub const REMOVED_SUBOPTIMAL: u8 = 1;
pub const REMOVED_DUPLICATE: u8 = 2;
pub const REMOVED_BY_KEEP_MASK: u8 = 4;
/// `--trim-idle`: a still stretch at the start or the end of an episode.
pub const REMOVED_IDLE: u8 = 8;
/// `--drop-static`: a long still stretch inside an episode.
pub const REMOVED_STATIC: u8 = 16;
/// `--remove-frames`: a range a person chose.
pub const REMOVED_BY_RANGE: u8 = 32;
/// The bits set by rules rather than scores.
pub const REMOVED_BY_RULE: u8 = REMOVED_IDLE | REMOVED_STATIC | REMOVED_BY_RANGE;

/// Every removal reason: its bit, its name in JSON and plans, its label for people.
pub const REASONS: [(u8, &str, &str); 6] = [
    (REMOVED_SUBOPTIMAL, "suboptimal", "suboptimal"),
    (REMOVED_DUPLICATE, "duplicate", "duplicate"),
    (REMOVED_BY_KEEP_MASK, "keep_mask", "keep mask"),
    (REMOVED_IDLE, "trim_idle", "idle"),
    (REMOVED_STATIC, "drop_static", "static"),
    (REMOVED_BY_RANGE, "remove_frames", "chosen range"),
];

/// The JSON names of the reasons in `bits`.
pub fn reason_names(bits: u8) -> Vec<&'static str> {
    REASONS.iter().filter(|(bit, _, _)| bits & bit != 0).map(|(_, name, _)| *name).collect()
}

/// Removed transitions by reason: each counted once, under suboptimal only, duplicate only,
/// both, the imported keep mask alone, or rules alone.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RemovalTally {
    pub kept: usize,
    pub suboptimal: usize,
    pub duplicate: usize,
    pub both: usize,
    pub keep_mask: usize,
    pub rule: usize,
}

impl RemovalTally {
    pub fn of(removed: &[Vec<u8>]) -> Self {
        let mut t = Self::default();
        for r in removed.iter().flatten() {
            if *r == 0 {
                t.kept += 1;
                continue;
            }
            match (r & REMOVED_SUBOPTIMAL != 0, r & REMOVED_DUPLICATE != 0, r & REMOVED_BY_KEEP_MASK != 0) {
                (true, true, _) => t.both += 1,
                (true, false, _) => t.suboptimal += 1,
                (false, true, _) => t.duplicate += 1,
                (false, false, true) => t.keep_mask += 1,
                (false, false, false) => t.rule += 1,
            }
        }
        t
    }
}

/// What the output keeps of a removed frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OutputMode {
    /// Removed frames are dropped, but for the context a kept frame needs (chunking before
    /// removal): one output episode per segment.
    #[default]
    Cut,
    /// Every frame is kept, removed ones flagged, scores attached (`prune --mode mask`).
    Mask,
}

/// Everything a decision depends on besides the scores.
#[derive(Clone, Debug)]
pub struct DecisionSettings {
    pub thresholds: Thresholds,
    pub chunking: Chunking,
    pub mode: OutputMode,
    /// Apply a score table's `keep` column even where the table has scores to decide from.
    pub use_keep: bool,
    /// What the rules removed (`curation::rules`), per episode and frame; empty for none.
    pub rules: RuleRemoval,
}

/// Per-frame removal reasons and the numeric thresholds the rules resolved to.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Removal {
    /// Per episode, per frame: 0 = kept, else the REMOVED_* bits.
    pub removed: Vec<Vec<u8>>,
    pub subop_threshold: Option<f64>,
    pub dedup_threshold: Option<f64>,
}

/// The deletion table: the counts `prune --json` prints for the same input and thresholds.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    pub transitions_in: usize,
    pub transitions_kept: usize,
    pub removed_suboptimal: usize,
    pub removed_duplicate: usize,
    pub removed_both: usize,
    pub removed_by_keep_mask: usize,
    /// Removed by rules alone (no score or keep mask removed them too).
    pub removed_by_rule: usize,
    /// Frames each rule marked, whatever else removed them too.
    pub rules: RuleCounts,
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

/// Frames each rule marked for removal.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RuleCounts {
    pub trim_idle: usize,
    pub drop_static: usize,
    pub remove_frames: usize,
}

impl Counts {
    pub fn removed(&self) -> usize {
        self.removed_suboptimal
            + self.removed_duplicate
            + self.removed_both
            + self.removed_by_keep_mask
            + self.removed_by_rule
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

/// The decision: what is removed and why, what is written, and the numbers that say so.
#[derive(Clone, Debug)]
pub struct Decision {
    pub removal: Removal,
    /// Whether a score table's `keep` column was set aside, the scores deciding instead.
    pub keep_column_ignored: bool,
    /// The segments to write, per source episode, in source order.
    pub plan: Vec<Vec<Segment>>,
    /// Per episode, per frame: the written role, None when dropped.
    pub roles: Vec<Vec<Option<FrameRole>>>,
    /// Per episode, the mixed suboptimality score m per frame (None without scores).
    pub mixed: Vec<Option<Vec<f64>>>,
    /// Every dedup chunk's similarity (NaN for singletons) and whether it was flagged, in
    /// dataset order.
    pub dedup: Vec<(f64, bool)>,
    pub counts: Counts,
}

/// The decision for `scores` of `episodes` (the Source's list, in its order) at `settings`.
pub fn decide(scores: &DatasetScores, episodes: &[EpisodeEntry], settings: &DecisionSettings) -> Decision {
    let lens: Vec<usize> = episodes.iter().map(|e| e.len).collect();
    let th = &settings.thresholds;
    let keep_column_ignored = keep_column_set_aside(scores, settings.use_keep);
    let mixed: Vec<Option<Vec<f64>>> =
        scores.episodes.iter().map(|e| e.subop.as_ref().map(|s| thresholds::alpha_mix(s, th.alpha))).collect();
    let (mut removal, dedup) = remove(scores, &mixed, &lens, th, !keep_column_ignored);
    for (removed, rules) in removal.removed.iter_mut().zip(&settings.rules) {
        removed.iter_mut().zip(rules).for_each(|(r, bits)| *r |= bits);
    }
    let plan: Vec<Vec<Segment>> = episodes
        .iter()
        .enumerate()
        .map(|(i, e)| match settings.mode {
            OutputMode::Cut => plan::plan_episode(i, &e.key, &removal.removed[i], settings.chunking),
            OutputMode::Mask => vec![plan::mask_episode(
                i,
                &e.key,
                &removal.removed[i],
                scores.episodes.get(i).and_then(|s| s.subop.as_ref()),
                scores.episodes.get(i).map(|s| s.dedup_chunks.as_slice()).unwrap_or_default(),
            )],
        })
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
    let counts = Counts::of(&removal, &plan, &lens, scores.scored_episodes());
    Decision { removal, keep_column_ignored, plan, roles, mixed, dedup, counts }
}

/// A table written by `score` carries the decision made at score time; with scores in hand,
/// the thresholds of this run decide instead, unless `use_keep`. A table with only `keep` is
/// always applied.
fn keep_column_set_aside(scores: &DatasetScores, use_keep: bool) -> bool {
    let has_scores = scores.episodes.iter().any(|e| e.subop.is_some() || !e.dedup_chunks.is_empty());
    has_scores && !use_keep && scores.episodes.iter().any(|e| e.keep.is_some())
}

/// Applies the thresholds to every episode's scores (episodes without scores keep every
/// frame), and returns each dedup chunk's similarity with its flag.
fn remove(
    scores: &DatasetScores,
    mixed: &[Option<Vec<f64>>],
    lens: &[usize],
    th: &Thresholds,
    apply_keep: bool,
) -> (Removal, Vec<(f64, bool)>) {
    let mut removed: Vec<Vec<u8>> = lens.iter().map(|len| vec![0u8; *len]).collect();
    let all_mixed: Vec<f64> = mixed.iter().flatten().flatten().copied().collect();
    let subop_threshold = th.subop.and_then(|rule| thresholds::subop_threshold(rule, &all_mixed));
    if let Some(thr) = subop_threshold {
        for (ep, m) in mixed.iter().enumerate() {
            for (f, v) in m.iter().flatten().enumerate() {
                if *v > thr {
                    removed[ep][f] |= REMOVED_SUBOPTIMAL;
                }
            }
        }
    }
    let chunks: Vec<(usize, &ChunkSimilarity)> =
        scores.episodes.iter().enumerate().flat_map(|(ep, e)| e.dedup_chunks.iter().map(move |c| (ep, c))).collect();
    let refs: Vec<&ChunkSimilarity> = chunks.iter().map(|(_, c)| *c).collect();
    let (flags, dedup_threshold) = match th.dedup {
        Some(rule) => thresholds::flag_duplicate_chunks(rule, th.dedup_method, &refs),
        None => (vec![false; refs.len()], None),
    };
    for ((ep, chunk), flagged) in chunks.iter().zip(&flags) {
        if *flagged {
            for f in chunk.start..chunk.end.min(removed[*ep].len()) {
                removed[*ep][f] |= REMOVED_DUPLICATE;
            }
        }
    }
    if apply_keep {
        for (ep, e) in scores.episodes.iter().enumerate() {
            for (f, keep) in e.keep.iter().flatten().enumerate() {
                if !keep {
                    removed[ep][f] |= REMOVED_BY_KEEP_MASK;
                }
            }
        }
    }
    let dedup = refs.iter().zip(flags).map(|(c, f)| (c.max_sim, f)).collect();
    (Removal { removed, subop_threshold, dedup_threshold }, dedup)
}

impl Counts {
    fn of(removal: &Removal, plan: &[Vec<Segment>], lens: &[usize], episodes_scored: usize) -> Counts {
        let tally = RemovalTally::of(&removal.removed);
        let mut counts = Counts {
            transitions_in: lens.iter().sum(),
            transitions_kept: tally.kept,
            removed_suboptimal: tally.suboptimal,
            removed_duplicate: tally.duplicate,
            removed_both: tally.both,
            removed_by_keep_mask: tally.keep_mask,
            removed_by_rule: tally.rule,
            episodes_in: lens.len(),
            episodes_scored,
            ..Default::default()
        };
        counts.episodes_untouched = removal.removed.iter().filter(|r| r.iter().all(|v| *v == 0)).count();
        for r in removal.removed.iter().flatten() {
            counts.rules.trim_idle += usize::from(r & REMOVED_IDLE != 0);
            counts.rules.drop_static += usize::from(r & REMOVED_STATIC != 0);
            counts.rules.remove_frames += usize::from(r & REMOVED_BY_RANGE != 0);
        }
        for segments in plan {
            if segments.is_empty() {
                counts.episodes_fully_removed += 1;
            }
            for seg in segments {
                counts.episodes_out += 1;
                counts.frames_written += seg.len();
                counts.context_frames += seg.roles.iter().filter(|r| **r == FrameRole::Context).count();
            }
        }
        counts
    }
}

impl Decision {
    /// The decision of one shard of a sharded run: the thresholds and flags stay those of the
    /// whole dataset (they were resolved over every episode's scores), but only the episodes in
    /// `range` are written, and the counts are theirs.
    pub fn restrict_to(&mut self, range: std::ops::Range<usize>, scores: &DatasetScores) {
        let chosen: Vec<bool> = (0..self.plan.len()).map(|i| range.contains(&i)).collect();
        self.keep_only(&chosen, scores);
    }

    /// Only the `chosen` episodes are written, and the counts are theirs (an episode selection,
    /// or a shard's range).
    pub fn keep_only(&mut self, chosen: &[bool], scores: &DatasetScores) {
        let picked: Vec<usize> = (0..self.plan.len()).filter(|i| chosen.get(*i).copied().unwrap_or(false)).collect();
        for (i, segments) in self.plan.iter_mut().enumerate() {
            if !chosen.get(i).copied().unwrap_or(false) {
                segments.clear();
            }
        }
        let lens: Vec<usize> = picked.iter().map(|i| self.removal.removed[*i].len()).collect();
        let scored = picked.iter().filter(|i| scores.episodes.get(**i).is_some_and(|e| e.is_scored())).count();
        let removal = Removal {
            removed: picked.iter().map(|i| self.removal.removed[*i].clone()).collect(),
            ..self.removal.clone()
        };
        let plan: Vec<Vec<Segment>> = picked.iter().map(|i| self.plan[*i].clone()).collect();
        self.counts = Counts::of(&removal, &plan, &lens, scored);
    }

    /// Per episode, per frame: whether the transition is kept (the sidecar's `keep` column).
    pub fn keep_mask(&self) -> Vec<Vec<bool>> {
        self.removal.removed.iter().map(|r| r.iter().map(|v| *v == 0).collect()).collect()
    }

    /// True when nothing at all would be written.
    pub fn writes_nothing(&self) -> bool {
        self.plan.iter().all(Vec::is_empty)
    }

    /// Every maximal run of removed frames, in dataset order.
    pub fn removed_runs(&self) -> Vec<RemovedRun> {
        let mut runs = Vec::new();
        for (ep, removed) in self.removal.removed.iter().enumerate() {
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
        self.removal.removed[episode].iter().filter(|r| **r != 0).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curation::scores::EpisodeScoreSet;
    use crate::curation::thresholds::{FractionMethod, Rule};

    fn removal_at(scores: &DatasetScores, lens: &[usize], th: &Thresholds) -> Removal {
        let episodes: Vec<EpisodeEntry> =
            lens.iter().enumerate().map(|(i, len)| EpisodeEntry { key: format!("e{i}"), len: *len }).collect();
        let settings = DecisionSettings {
            thresholds: th.clone(),
            chunking: Chunking::default(),
            mode: OutputMode::Cut,
            use_keep: true,
            rules: vec![],
        };
        decide(scores, &episodes, &settings).removal
    }

    #[test]
    fn rules_add_their_reasons_and_count_alone_only_where_no_score_removed() {
        let scores = DatasetScores {
            origin: "test".into(),
            episodes: vec![EpisodeScoreSet { subop: Some(vec![0.0, 0.0, 1.0, 1.0]), ..Default::default() }],
        };
        let th = Thresholds {
            subop: Some(Rule::Absolute(0.7)),
            dedup: None,
            dedup_method: FractionMethod::Rank,
            alpha: 0.0,
            per_dataset: false,
        };
        let episodes = vec![EpisodeEntry { key: "e0".into(), len: 4 }];
        let rules = vec![vec![REMOVED_IDLE, 0, REMOVED_BY_RANGE, 0]];
        let settings = DecisionSettings {
            thresholds: th,
            chunking: Chunking::default(),
            mode: OutputMode::Cut,
            use_keep: false,
            rules,
        };
        let d = decide(&scores, &episodes, &settings);
        assert_eq!(
            d.removal.removed[0],
            vec![REMOVED_IDLE, 0, REMOVED_SUBOPTIMAL | REMOVED_BY_RANGE, REMOVED_SUBOPTIMAL]
        );
        assert_eq!((d.counts.removed_by_rule, d.counts.removed_suboptimal, d.counts.transitions_kept), (1, 2, 1));
        assert_eq!(d.counts.rules, RuleCounts { trim_idle: 1, drop_static: 0, remove_frames: 1 });
        assert_eq!(d.counts.removed() + d.counts.transitions_kept, 4);
        assert_eq!(reason_names(d.removal.removed[0][2]), vec!["suboptimal", "remove_frames"]);
    }

    #[test]
    fn decide_mixes_then_thresholds_and_flags_chunks() {
        let scores = DatasetScores {
            origin: "test".into(),
            episodes: vec![
                EpisodeScoreSet {
                    subop: Some(vec![0.0, 0.0, 1.0, 1.0]),
                    dedup_chunks: vec![
                        ChunkSimilarity { start: 0, end: 2, max_sim: 0.2 },
                        ChunkSimilarity { start: 2, end: 4, max_sim: 0.995 },
                    ],
                    ..Default::default()
                },
                EpisodeScoreSet { keep: Some(vec![true, false]), ..Default::default() },
            ],
        };
        let th = Thresholds {
            subop: Some(Rule::Absolute(0.7)),
            dedup: Some(Rule::Absolute(0.99)),
            dedup_method: FractionMethod::Rank,
            alpha: 0.5,
            per_dataset: false,
        };
        // mean 0.5 -> mixed [0.25, 0.25, 0.75, 0.75]
        let d = removal_at(&scores, &[4, 2], &th);
        assert_eq!(
            d.removed[0],
            vec![0, 0, REMOVED_SUBOPTIMAL | REMOVED_DUPLICATE, REMOVED_SUBOPTIMAL | REMOVED_DUPLICATE]
        );
        assert_eq!(d.removed[1], vec![0, REMOVED_BY_KEEP_MASK]);
        let no_alpha = removal_at(
            &scores,
            &[4, 2],
            &Thresholds { alpha: 0.0, subop: Some(Rule::Absolute(0.9)), dedup: None, ..th.clone() },
        );
        assert_eq!(no_alpha.removed[0], vec![0, 0, 1, 1]);
        let ratio =
            removal_at(&scores, &[4, 2], &Thresholds { subop: Some(Rule::RemoveFraction(0.5)), dedup: None, ..th });
        // percentile 50 of [0.25, 0.25, 0.75, 0.75] = 0.5 -> both 0.75 frames removed
        assert_eq!(ratio.subop_threshold, Some(0.5));
        assert_eq!(ratio.removed[0].iter().filter(|r| **r != 0).count(), 2);
    }
}
