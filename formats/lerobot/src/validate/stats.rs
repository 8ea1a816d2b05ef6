//! Stored statistics against statistics recomputed from the data, feature by feature.
//!
//! Recomputed in f64 (episodes aggregated with lerobot's formula): the accurate values.
//! lerobot writes less accurate ones: before 0.4 numpy's std of the float32 column, from 0.4
//! a running E[x²] − E[x]² summed in float32, whose error on a near-constant dimension
//! reaches a few thousandths of its mean (a constant 2.27 got std 0.0057 in a real file).
//! The tolerance is therefore at each element's own scale, max(|mean|, max − min): both
//! writers' rounding passes, stale statistics (a trimmed or edited dataset) do not.

use std::collections::BTreeMap;

use scizor_episode::Finding;

use super::codes::*;
use super::episodes::Recomputed;
use crate::meta::{Version, EPISODES_DIR, EPISODES_STATS_JSONL, STATS_JSON};
use crate::source::LeRobotSource;
use crate::stats::{aggregate, FeatureStats};

/// A stored statistic passes when within this fraction of the element's scale
/// (max(|mean|, max − min) of the data) of the recomputed one, plus [`ABSOLUTE_TOLERANCE`].
pub(crate) const SCALE_TOLERANCE: f64 = 1e-2;
pub(crate) const ABSOLUTE_TOLERANCE: f64 = 1e-6;

/// How `stored` differs from `computed`, `None` when it does not (beyond the tolerance).
/// A stored `count` of 0 (v2.0 files have none) is not compared.
pub(crate) fn difference(stored: &FeatureStats, computed: &FeatureStats) -> Option<String> {
    if stored.min.len() != computed.min.len() {
        return Some(format!("{} values per statistic, the data have {}", stored.min.len(), computed.min.len()));
    }
    if stored.count != 0 && stored.count != computed.count {
        return Some(format!("count {}, the data have {}", stored.count, computed.count));
    }
    let pairs = [
        ("min", &stored.min, &computed.min),
        ("max", &stored.max, &computed.max),
        ("mean", &stored.mean, &computed.mean),
        ("std", &stored.std, &computed.std),
    ];
    for i in 0..computed.min.len() {
        let scale = computed.mean[i].abs().max(computed.max[i] - computed.min[i]);
        let tolerance = ABSOLUTE_TOLERANCE + SCALE_TOLERANCE * if scale.is_finite() { scale } else { 0.0 };
        for (name, s, c) in pairs {
            let same = (s[i].is_nan() && c[i].is_nan()) || (s[i] - c[i]).abs() <= tolerance;
            if !same {
                return Some(format!("{name}[{i}] is {} in the file, {} from the data", s[i], c[i]));
            }
        }
    }
    None
}

/// The numeric features' dataset stats from per-episode ones; `None` unless every episode
/// was read (stats of part of a dataset describe nothing stored).
pub(crate) fn global(recomputed: &Recomputed) -> Option<BTreeMap<String, FeatureStats>> {
    let episodes: Vec<&BTreeMap<String, FeatureStats>> =
        recomputed.iter().map(Option::as_ref).collect::<Option<_>>()?;
    let first = episodes.first()?;
    let mut out = BTreeMap::new();
    for name in first.keys() {
        let parts: Option<Vec<FeatureStats>> = episodes.iter().map(|e| e.get(name).cloned()).collect();
        let Some(parts) = parts else { continue };
        if parts.iter().all(|p| p.shape == parts[0].shape) {
            out.insert(name.clone(), aggregate(&parts));
        }
    }
    Some(out)
}

pub(super) fn compare(source: &LeRobotSource, recomputed: &Recomputed, out: &mut Vec<Finding>) {
    let episode_file = match source.info.version {
        Version::V21 => source.root.join(EPISODES_STATS_JSONL),
        _ => source.root.join(EPISODES_DIR),
    };
    for (meta, computed) in source.episodes.iter().zip(recomputed) {
        let Some(computed) = computed else { continue };
        for (name, stored) in &meta.stats {
            if let Some(what) = computed.get(name).and_then(|c| difference(stored, c)) {
                out.push(EPISODE_STATS.found(what).file(&episode_file).episode(meta.episode_index).key(name));
            }
        }
    }
    let (Some(stored), Some(computed)) = (&source.global_stats, global(recomputed)) else { return };
    for (name, c) in &computed {
        if let Some(what) = stored.get(name).and_then(|s| difference(s, c)) {
            out.push(GLOBAL_STATS.found(what).file(source.root.join(STATS_JSON)).key(name));
        }
    }
}
