//! Per-transition suboptimality from progress-model probabilities, as the SCIZOR reference
//! computes it (`Evaluator.rank_prob_to_score`, scizor-method.md §4).
//!
//! For frame i the model looks at frame i and its goal frame min(i + W, L - 1) and says, as
//! probabilities over five time bins, how much time it thinks separates them. Where the
//! predicted progress lags the elapsed time, the frame scores high; scores are then averaged
//! over the windows covering each transition and discounted backwards in time, so the frames
//! leading into a stall are raised too.

use crate::error::Error;
use crate::normalize::timeline;

/// The reference's five time bins in seconds: [0, 0.5), [0.5, 1), [1, 2), [2, 5), [5, 10000).
pub const REFERENCE_BIN_EDGES: [f64; 6] = [0.0, 0.5, 1.0, 2.0, 5.0, 10000.0];

/// Which of the reference's score computations to reproduce.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScoreVariant {
    /// robomimic / HDF5 scorer (`suboptimal_hdf5.py`): per trajectory, lag clipped to [0, 1]
    /// before aggregation, backward discount that never updates frame 0, no final clip.
    Reference,
    /// OXE / RLDS scorer (`suboptimal.py`): lag not clipped, all trajectories of a dataset
    /// concatenated before aggregation and discount (windows leak across trajectories), final
    /// clip to [0, 1].
    OxeCompat,
    /// The paper's formula: per trajectory, lag clipped to [0, 1], the discount accumulates
    /// the past (S_i = V_i + lambda * S_{i-1}), every frame included.
    Paper,
}

/// Settings of the score computation.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SuboptSettings {
    pub variant: ScoreVariant,
    /// Discount per second (the reference's hard-coded 0.5).
    pub gamma: f64,
    /// Goal window in seconds (T_g = 2).
    pub window_seconds: f64,
    /// Bin edges in seconds, ascending; bins are [edge_k, edge_k+1).
    pub bin_edges: Vec<f64>,
    /// Average the window scores covering each transition (the reference's default; its OXE
    /// scorer's `--no_assign` turns this and the discount off, leaving each frame its own
    /// window's lag).
    pub aggregate: bool,
    /// Discount later scores back onto earlier frames (off: the OXE scorer's `--no_discount`).
    /// The discount is what spreads a stall's score over the ~2 s before it.
    pub discount: bool,
}

impl Default for SuboptSettings {
    fn default() -> Self {
        Self {
            variant: ScoreVariant::Reference,
            gamma: 0.5,
            window_seconds: 2.0,
            bin_edges: REFERENCE_BIN_EDGES.to_vec(),
            aggregate: true,
            discount: true,
        }
    }
}

/// Steps from frame i to its goal frame: min(i + W, L - 1) - i.
pub fn goal_distances(len: usize, window: usize) -> Vec<usize> {
    (0..len).map(|i| (i + window).min(len.saturating_sub(1)) - i).collect()
}

/// The bin coordinate a model that sees the true elapsed time `seconds` should predict:
/// k - 0.5 at a bin's lower edge, rising linearly through the bin, clipped to [0, B - 1].
pub fn expected_bin(seconds: f64, edges: &[f64]) -> f64 {
    let bins = edges.len() - 1;
    let k = (0..bins).find(|&k| edges[k] <= seconds && seconds < edges[k + 1]).unwrap_or(bins - 1);
    let (lo, hi) = (edges[k], edges[k + 1]);
    ((seconds - lo) / (hi - lo) + k as f64 - 0.5).clamp(0.0, (bins - 1) as f64)
}

/// The per-frame lag v_i = (g_i - sum_k k p_ik) / max(d_i, 1), before any clip.
fn frame_lags(probs: &[Vec<f64>], fps: f64, window: usize, edges: &[f64], episode: usize) -> Result<Vec<f64>, Error> {
    let bins = edges.len() - 1;
    let distances = goal_distances(probs.len(), window);
    probs
        .iter()
        .zip(distances)
        .enumerate()
        .map(|(frame, (p, d))| {
            if p.len() != bins {
                return Err(Error::WrongBins { episode, frame, found: p.len(), expected: bins });
            }
            let target = expected_bin(d as f64 / fps, edges);
            let predicted: f64 = p.iter().enumerate().map(|(k, pk)| k as f64 * pk).sum();
            Ok((target - predicted) / d.max(1) as f64)
        })
        .collect()
}

/// Mean of the (at most W) window scores starting in [j - W + 1, j], for every j.
fn trailing_mean(values: &[f64], window: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(values.len());
    let mut sum = 0.0;
    for j in 0..values.len() {
        sum += values[j];
        if j >= window {
            sum -= values[j - window];
        }
        out.push(sum / (j + 1).min(window) as f64);
    }
    out
}

fn discount_backward_skipping_first(values: &mut [f64], lambda: f64) {
    // The reference loop runs j = L-1 down to 2 updating S[j-1], so S[0] keeps its value.
    for j in (1..values.len().saturating_sub(1)).rev() {
        values[j] += lambda * values[j + 1];
    }
}

fn discount_forward(values: &mut [f64], lambda: f64) {
    for j in 1..values.len() {
        values[j] += lambda * values[j - 1];
    }
}

/// Scores every transition of every episode of one dataset from per-frame probabilities.
/// `episodes[e][i]` is the probability vector of frame i of episode e (frame i against its
/// goal frame). Returns one score per frame.
pub fn subopt_scores(episodes: &[Vec<Vec<f64>>], fps: f64, settings: &SuboptSettings) -> Result<Vec<Vec<f64>>, Error> {
    Ok(subopt_detailed(episodes, fps, settings)?.scores)
}

/// Scores with the per-frame window score v_i (the lag over one goal window, after the
/// variant's clip) they were aggregated from.
#[derive(Clone, Debug, PartialEq)]
pub struct SuboptResult {
    pub window: Vec<Vec<f64>>,
    pub scores: Vec<Vec<f64>>,
}

pub fn subopt_detailed(episodes: &[Vec<Vec<f64>>], fps: f64, settings: &SuboptSettings) -> Result<SuboptResult, Error> {
    let edges = &settings.bin_edges;
    if edges.len() < 3 || edges[0] != 0.0 || edges.windows(2).any(|w| w[1] <= w[0]) {
        return Err(Error::BadBins(edges.clone()));
    }
    let window =
        timeline::steps_for_seconds(settings.window_seconds, fps).map_err(|e| Error::Timeline(e.to_string()))?;
    if window < 2 {
        return Err(Error::WindowTooShort { steps: window, fps });
    }
    let lambda = settings.gamma.powf(1.0 / fps);
    let discount = settings.aggregate && settings.discount;
    let aggregate = |values: &[f64]| if settings.aggregate { trailing_mean(values, window) } else { values.to_vec() };
    let mut lags = episodes
        .iter()
        .enumerate()
        .map(|(e, p)| frame_lags(p, fps, window, edges, e))
        .collect::<Result<Vec<_>, _>>()?;
    match settings.variant {
        ScoreVariant::Reference | ScoreVariant::Paper => {
            let mut scores = Vec::with_capacity(lags.len());
            for lag in &mut lags {
                lag.iter_mut().for_each(|v| *v = v.clamp(0.0, 1.0));
                let mut s = aggregate(lag);
                match settings.variant {
                    _ if !discount => {}
                    ScoreVariant::Reference => discount_backward_skipping_first(&mut s, lambda),
                    _ => discount_forward(&mut s, lambda),
                }
                scores.push(s);
            }
            Ok(SuboptResult { window: lags, scores })
        }
        ScoreVariant::OxeCompat => {
            let all: Vec<f64> = lags.iter().flatten().copied().collect();
            let mut s = aggregate(&all);
            if discount {
                discount_backward_skipping_first(&mut s, lambda);
            }
            let mut offset = 0;
            let scores = lags
                .iter()
                .map(|lag| {
                    let part: Vec<f64> = s[offset..offset + lag.len()].iter().map(|v| v.clamp(0.0, 1.0)).collect();
                    offset += lag.len();
                    part
                })
                .collect();
            Ok(SuboptResult { window: lags, scores })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curation::thresholds::alpha_mix;
    use std::path::PathBuf;

    /// Two-hot probabilities whose expectation is exactly the bin coordinate g, as the golden
    /// vectors' "perfect" classifier (../shared/fixtures/README.md §5).
    fn perfect(g: f64) -> Vec<f64> {
        let mut p = vec![0.0; 5];
        let k = g.floor() as usize;
        let frac = g - k as f64;
        p[k] += 1.0 - frac;
        if frac > 0.0 {
            p[k + 1] += frac;
        }
        p
    }

    fn golden_inputs(len: usize, fps: f64, stall: Option<(usize, usize)>) -> Vec<Vec<f64>> {
        let window = (2.0 * fps) as usize;
        goal_distances(len, window)
            .into_iter()
            .enumerate()
            .map(|(i, d)| match stall {
                Some((a, b)) if (a..b).contains(&i) => vec![1.0, 0.0, 0.0, 0.0, 0.0],
                _ => perfect(expected_bin(d as f64 / fps, &REFERENCE_BIN_EDGES)),
            })
            .collect()
    }

    fn golden() -> serde_json::Value {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/fixtures/scizor/golden_scores.json");
        let text = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{} is needed (../shared/fixtures beside the project): {e}", path.display()));
        serde_json::from_str(&text).unwrap()
    }

    fn round4(v: f64) -> f64 {
        (v * 1e4).round() / 1e4
    }

    #[test]
    fn reproduces_the_reference_golden_vectors() {
        let golden = golden();
        for (case, fps) in [("20Hz", 20.0), ("3Hz", 3.0)] {
            let g = &golden[case];
            let len = g["L"].as_u64().unwrap() as usize;
            let stall = (g["stall"][0].as_u64().unwrap() as usize, g["stall"][1].as_u64().unwrap() as usize);
            let settings = SuboptSettings::default();
            let perfect_scores = subopt_scores(&[golden_inputs(len, fps, None)], fps, &settings).unwrap();
            let max = perfect_scores[0].iter().copied().fold(f64::MIN, f64::max);
            assert_eq!(max, g["perfect_max"].as_f64().unwrap(), "{case}");
            let scores = subopt_scores(&[golden_inputs(len, fps, Some(stall))], fps, &settings).unwrap().remove(0);
            let expected: Vec<f64> =
                g["stall_scores"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            assert_eq!(scores.len(), expected.len());
            for (i, (got, want)) in scores.iter().zip(&expected).enumerate() {
                assert_eq!(round4(*got), *want, "{case} frame {i}: {got}");
            }
            let mixed = alpha_mix(&scores, 0.5);
            let expected: Vec<f64> = g["mixed"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            for (i, (got, want)) in mixed.iter().zip(&expected).enumerate() {
                assert_eq!(round4(*got), *want, "{case} mixed frame {i}: {got}");
            }
        }
    }

    #[test]
    fn expected_bins_follow_the_reference_examples() {
        let e = &REFERENCE_BIN_EDGES;
        assert_eq!(expected_bin(2.0, e), 2.5);
        assert_eq!(expected_bin(1.0, e), 1.5);
        assert_eq!(expected_bin(0.5, e), 0.5);
        assert_eq!(expected_bin(0.2, e), 0.0);
        assert_eq!(expected_bin(0.0, e), 0.0);
        assert_eq!(goal_distances(5, 2), vec![2, 2, 2, 1, 0]);
    }

    #[test]
    fn variants_differ_where_the_reference_code_does() {
        let fps = 20.0;
        let a = golden_inputs(120, fps, Some((30, 60)));
        let b = golden_inputs(80, fps, Some((0, 10)));
        let reference = subopt_scores(&[a.clone(), b.clone()], fps, &SuboptSettings::default()).unwrap();
        // Per trajectory: the first trajectory alone scores the same.
        assert_eq!(reference[0], subopt_scores(std::slice::from_ref(&a), fps, &SuboptSettings::default()).unwrap()[0]);
        assert_eq!(reference[0][0], 0.0, "frame 0 is never discounted");
        let oxe = SuboptSettings { variant: ScoreVariant::OxeCompat, ..Default::default() };
        let leaked = subopt_scores(&[a.clone(), b.clone()], fps, &oxe).unwrap();
        // Concatenated: the stall at the start of b raises the end of a.
        assert!(leaked[0][119] > reference[0][119] + 0.1, "{} vs {}", leaked[0][119], reference[0][119]);
        assert!(leaked.iter().flatten().all(|v| (0.0..=1.0).contains(v)));
        let paper = SuboptSettings { variant: ScoreVariant::Paper, ..Default::default() };
        let past = subopt_scores(&[a], fps, &paper).unwrap().remove(0);
        // Accumulating the past: frames before the stall stay at 0, frames after it carry it.
        assert_eq!(past[10], 0.0);
        assert!(past[70] > reference[0][70]);
    }

    #[test]
    fn without_the_discount_a_stall_raises_only_the_windows_that_cover_it() {
        let fps = 20.0;
        let stalled = [golden_inputs(120, fps, Some((60, 80)))];
        let reference = subopt_scores(&stalled, fps, &SuboptSettings::default()).unwrap().remove(0);
        let undiscounted = SuboptSettings { discount: false, ..Default::default() };
        let windowed = subopt_scores(&stalled, fps, &undiscounted).unwrap().remove(0);
        // The model says the windows starting at frames 60 .. 80 make no progress. Frame i
        // averages the windows starting in i - 39 ..= i, so nothing before 60 is raised.
        assert!(reference[40] > 0.1, "the discount raises frame 40: {}", reference[40]);
        assert!(windowed[..60].iter().all(|v| *v == 0.0), "{:?}", &windowed[..60]);
        assert!(windowed[60] > 0.0);
        // The trailing mean of the window lags: frame 79 averages windows 40 .. 79, all lagging.
        let lags = subopt_detailed(&stalled, fps, &undiscounted).unwrap().window.remove(0);
        let mean: f64 = lags[40..80].iter().sum::<f64>() / 40.0;
        assert!((windowed[79] - mean).abs() < 1e-12);
        let unassigned = SuboptSettings { aggregate: false, ..Default::default() };
        let own = subopt_scores(&stalled, fps, &unassigned).unwrap().remove(0);
        assert_eq!(own, lags, "without aggregation a frame keeps its own window's lag");
        // The plateau: frames 79 ..= 99 average all twenty lagging windows.
        assert!((79..100).all(|i| (windowed[i] - windowed[79]).abs() < 1e-12));
        assert!(windowed[100] < windowed[99] && windowed[119] == 0.0);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let settings = SuboptSettings::default();
        let err = subopt_scores(&[vec![vec![1.0, 0.0]]], 20.0, &settings).unwrap_err();
        assert!(matches!(err, Error::WrongBins { episode: 0, frame: 0, found: 2, expected: 5 }), "{err}");
        assert!(matches!(subopt_scores(&[], 0.5, &settings), Err(Error::WindowTooShort { .. })));
        let bad = SuboptSettings { bin_edges: vec![0.0, 1.0, 0.5], ..Default::default() };
        assert!(matches!(subopt_scores(&[], 20.0, &bad), Err(Error::BadBins(_))));
    }
}
