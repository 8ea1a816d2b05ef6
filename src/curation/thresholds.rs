//! Thresholds and presets, as the SCIZOR reference applies them at load time
//! (../shared/reference/scizor-method.md §5-7).

use scizor_episode::ChunkSimilarity;

/// numpy's default `percentile` (linear interpolation): with sorted x and h = (n-1)q/100,
/// x[floor h] + (h - floor h)(x[floor h + 1] - x[floor h]). `q` in [0, 100].
pub fn percentile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 100.0) / 100.0;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

/// The α mix with the trajectory mean the reference applies before thresholding:
/// m_i = α·mean(S) + (1 − α)·S_i, the mean taken over the episode's unmixed scores.
pub fn alpha_mix(scores: &[f64], alpha: f64) -> Vec<f64> {
    if scores.is_empty() {
        return vec![];
    }
    let mean = scores.iter().sum::<f64>() / scores.len() as f64;
    scores.iter().map(|s| alpha * mean + (1.0 - alpha) * s).collect()
}

/// How a threshold is chosen.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    /// Remove values above this number.
    Absolute(f64),
    /// Remove this fraction of the values, the highest first.
    RemoveFraction(f64),
}

/// How a dedup removal fraction picks chunks: the robomimic fork ranks chunks and keeps
/// exactly int(keep_ratio·N); the Octo fork thresholds at a percentile.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FractionMethod {
    Rank,
    Percentile,
}

/// Thresholds for one run.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Thresholds {
    pub subop: Option<Rule>,
    pub dedup: Option<Rule>,
    pub dedup_method: FractionMethod,
    pub alpha: f64,
    /// Compute percentiles per dataset rather than over every input together.
    pub per_dataset: bool,
}

/// The reference configurations by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// robomimic fork `bc_curation.json`: remove the top 29.3% suboptimal transitions and
    /// 0.3% of dedup chunks, over the file.
    Robomimic,
    /// Octo fork README: 11.9% suboptimal and 4.5% dedup (percentile 0.955), per dataset.
    Oxe,
    /// The paper's absolute thresholds: eps_s = 0.58, eps_d = 0.99.
    Paper,
}

impl Preset {
    pub fn thresholds(self) -> Thresholds {
        match self {
            Preset::Robomimic => Thresholds {
                subop: Some(Rule::RemoveFraction(0.293)),
                dedup: Some(Rule::RemoveFraction(0.003)),
                dedup_method: FractionMethod::Rank,
                alpha: 0.5,
                per_dataset: false,
            },
            Preset::Oxe => Thresholds {
                subop: Some(Rule::RemoveFraction(0.119)),
                dedup: Some(Rule::RemoveFraction(0.045)),
                dedup_method: FractionMethod::Percentile,
                alpha: 0.5,
                per_dataset: true,
            },
            Preset::Paper => Thresholds {
                subop: Some(Rule::Absolute(0.58)),
                dedup: Some(Rule::Absolute(0.99)),
                dedup_method: FractionMethod::Rank,
                alpha: 0.5,
                per_dataset: false,
            },
        }
    }
}

/// The numeric suboptimality threshold for mixed scores: a transition is removed when its
/// mixed score is strictly above it (robomimic fork `dataset.py`, `m > thr`).
pub fn subop_threshold(rule: Rule, mixed: &[f64]) -> Option<f64> {
    match rule {
        Rule::Absolute(x) => Some(x),
        Rule::RemoveFraction(f) if f <= 0.0 => None,
        Rule::RemoveFraction(f) => percentile(mixed, 100.0 * (1.0 - f)),
    }
}

/// Flags dedup chunks for removal. NaN similarities (singleton clusters) count as 0 and are
/// kept, as Octo does. Returns one flag per chunk and the numeric threshold used (for rank
/// removal, the lowest removed similarity).
pub fn flag_duplicate_chunks(
    rule: Rule,
    method: FractionMethod,
    chunks: &[&ChunkSimilarity],
) -> (Vec<bool>, Option<f64>) {
    let sims: Vec<f64> = chunks.iter().map(|c| if c.max_sim.is_nan() { 0.0 } else { c.max_sim }).collect();
    match (rule, method) {
        (Rule::Absolute(x), _) => (sims.iter().map(|s| *s > x).collect(), Some(x)),
        (Rule::RemoveFraction(f), _) if f <= 0.0 || sims.is_empty() => (vec![false; sims.len()], None),
        (Rule::RemoveFraction(f), FractionMethod::Percentile) => {
            let thr = percentile(&sims, 100.0 * (1.0 - f));
            (sims.iter().map(|s| thr.is_some_and(|t| *s > t)).collect(), thr)
        }
        (Rule::RemoveFraction(f), FractionMethod::Rank) => {
            // Stable ascending sort by (similarity, chunk order): ties keep the earlier chunk,
            // where the reference's unstable argsort would choose arbitrarily.
            let mut order: Vec<usize> = (0..sims.len()).collect();
            order.sort_by(|a, b| sims[*a].total_cmp(&sims[*b]).then(a.cmp(b)));
            let keep = ((1.0 - f.min(1.0)) * sims.len() as f64 + 1e-9).floor() as usize;
            let mut flags = vec![false; sims.len()];
            // A chunk with no similar earlier chunk (similarity 0, or a singleton) is never
            // redundant, however the ranking falls.
            for &i in order[keep..].iter().filter(|i| sims[**i] > 0.0) {
                flags[i] = true;
            }
            let thr = order.get(keep).map(|&i| sims[i]);
            (flags, thr)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chunk(max_sim: f64) -> ChunkSimilarity {
        ChunkSimilarity { start: 0, end: 1, max_sim }
    }

    #[test]
    fn percentile_matches_numpy_linear_interpolation() {
        // numpy.percentile([1, 2, 3, 4], 70.7) == 3.121
        let p = percentile(&[4.0, 1.0, 3.0, 2.0], 70.7).unwrap();
        assert!((p - 3.121).abs() < 1e-12, "{p}");
        assert_eq!(percentile(&[5.0], 30.0), Some(5.0));
        assert_eq!(percentile(&[1.0, 9.0], 100.0), Some(9.0));
        assert_eq!(percentile(&[1.0, 9.0], 0.0), Some(1.0));
        assert_eq!(percentile(&[], 50.0), None);
    }

    #[test]
    fn alpha_mix_blends_with_the_trajectory_mean() {
        let m = alpha_mix(&[0.0, 0.0, 0.9], 0.5);
        assert!((m[0] - 0.15).abs() < 1e-12);
        assert!((m[2] - 0.6).abs() < 1e-12);
        assert_eq!(alpha_mix(&[0.2, 0.4], 0.0), vec![0.2, 0.4]);
    }

    #[test]
    fn absolute_and_fractional_subop_thresholds_differ() {
        let mixed: Vec<f64> = (0..100).map(|i| i as f64 / 100.0).collect();
        assert_eq!(subop_threshold(Rule::Absolute(0.58), &mixed), Some(0.58));
        let thr = subop_threshold(Rule::RemoveFraction(0.2), &mixed).unwrap();
        assert!((thr - 0.792).abs() < 1e-12, "{thr}");
        let removed = mixed.iter().filter(|m| **m > thr).count();
        assert_eq!(removed, 20);
        assert_eq!(subop_threshold(Rule::RemoveFraction(0.0), &mixed), None);
    }

    #[test]
    fn rank_dedup_removes_exactly_the_top_fraction_and_keeps_nan() {
        let chunks: Vec<ChunkSimilarity> =
            [0.5, f64::NAN, 0.99, 0.2, 0.999, 0.7, 0.1, 0.3, 0.4, 0.6].iter().map(|s| chunk(*s)).collect();
        let refs: Vec<&ChunkSimilarity> = chunks.iter().collect();
        let (flags, thr) = flag_duplicate_chunks(Rule::RemoveFraction(0.2), FractionMethod::Rank, &refs);
        assert_eq!(flags.iter().filter(|f| **f).count(), 2);
        assert!(flags[2] && flags[4] && !flags[1]);
        assert_eq!(thr, Some(0.99));
        let (abs, _) = flag_duplicate_chunks(Rule::Absolute(0.99), FractionMethod::Rank, &refs);
        assert_eq!(abs.iter().filter(|f| **f).count(), 1);
        assert!(abs[4]);
    }

    #[test]
    fn percentile_dedup_uses_a_strict_threshold() {
        let chunks: Vec<ChunkSimilarity> = (0..20).map(|i| chunk(i as f64 / 20.0)).collect();
        let refs: Vec<&ChunkSimilarity> = chunks.iter().collect();
        let (flags, thr) = flag_duplicate_chunks(Rule::RemoveFraction(0.1), FractionMethod::Percentile, &refs);
        assert!((thr.unwrap() - 0.855).abs() < 1e-12, "{thr:?}");
        assert_eq!(flags.iter().filter(|f| **f).count(), 2);
    }

    #[test]
    fn presets_follow_the_reference_configurations() {
        assert_eq!(Preset::Robomimic.thresholds().subop, Some(Rule::RemoveFraction(0.293)));
        assert_eq!(Preset::Oxe.thresholds().dedup_method, FractionMethod::Percentile);
        assert!(Preset::Oxe.thresholds().per_dataset);
        assert_eq!(Preset::Paper.thresholds().dedup, Some(Rule::Absolute(0.99)));
    }
}
