//! Scoring a dataset: suboptimality from progress probabilities and redundancy from chunk
//! embeddings plus the chunk's 7-DoF actions, into the same `DatasetScores` that imported
//! scores become, so `prune` and the sidecar treat both alike.

use std::path::PathBuf;

use scizor_episode::driver::ChunkSimilarity;
use scizor_episode::{ActionConvention, Column, Source};

use super::dedup;
use super::external;
use super::scores::{DatasetScores, EpisodeScoreSet, ScoreError};
use super::subopt::{self, SuboptSettings};
use crate::normalize::{actions, timeline};

/// Everything `score` needs besides the dataset.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ScoringSettings {
    pub probabilities: Option<PathBuf>,
    pub embeddings: Option<PathBuf>,
    pub subopt: SuboptSettings,
    /// Dedup chunk length in seconds (2 s for robomimic files, the reference OXE run used 3).
    pub chunk_seconds: f64,
    pub clusters: usize,
    pub iterations: usize,
    pub seed: u64,
    /// Weight of the video embedding in the joint feature; the actions get the rest.
    pub image_weight: f64,
}

fn error(source: &dyn Source, message: String) -> ScoreError {
    ScoreError::Table { file: source.info().path.display().to_string(), message }
}

/// The 7-DoF delta end-effector actions of the 8 frames the reference samples from a chunk,
/// flattened (56 values).
fn chunk_actions(all: &[[f64; 7]], start: usize, end: usize) -> Result<Vec<f32>, String> {
    let picks = timeline::chunk_frame_indices(end - start).map_err(|e| e.to_string())?;
    Ok(picks.iter().flat_map(|i| all[start + i].iter().map(|v| *v as f32)).collect())
}

fn delta_eef_actions(source: &dyn Source, index: usize) -> Result<Vec<[f64; 7]>, ScoreError> {
    let info = source.info().action.clone().ok_or_else(|| error(source, "the dataset declares no action feature".into()))?;
    let episode = source.read_columns(index, &[info.key.as_str()])?;
    let key = &source.episodes()[index].key;
    let Some(Column::Numeric(col)) = episode.steps.get(&info.key) else {
        return Err(error(source, format!("episode {key}: no numeric {}", info.key)));
    };
    let dims = col.step_shape.iter().product::<usize>();
    let values = col.to_f64();
    let converted = match info.convention {
        ActionConvention::OscPoseDelta => {
            actions::oxe_actions_from_osc_pose_buffer(&values, dims, &actions::OscPoseOptions::default())
        }
        ActionConvention::DeltaEef if dims == 7 => {
            Ok(values.chunks_exact(7).map(|c| [c[0], c[1], c[2], c[3], c[4], c[5], c[6]]).collect())
        }
        ActionConvention::DeltaEef => return Err(error(source, format!("episode {key}: {} has {dims} values per step, expected 7", info.key))),
    };
    converted.map_err(|e| error(source, format!("episode {key}: key {}: {e}", info.key)))
}

/// Scores the dataset from the external inputs named in `settings`.
pub fn score_dataset(source: &dyn Source, settings: &ScoringSettings) -> Result<DatasetScores, ScoreError> {
    let n = source.episodes().len();
    let mut episodes = vec![EpisodeScoreSet::default(); n];
    let fps = source.info().fps.ok_or_else(|| error(source, "the dataset has no control frequency".into()))?;
    let mut origin = Vec::new();
    if let Some(path) = &settings.probabilities {
        let probs = external::read_probabilities(path, source)?;
        let scored: Vec<usize> = (0..n).filter(|i| probs[*i].is_some()).collect();
        let inputs: Vec<Vec<Vec<f64>>> = scored.iter().map(|i| probs[*i].clone().unwrap()).collect();
        let result = subopt::subopt_detailed(&inputs, fps, &settings.subopt).map_err(|e| error(source, e.to_string()))?;
        for ((i, window), s) in scored.iter().zip(result.window).zip(result.scores) {
            episodes[*i].subop = Some(s);
            episodes[*i].window = Some(window);
        }
        origin.push(format!("subop from {} ({:?} variant)", path.display(), settings.subopt.variant));
    }
    if let Some(path) = &settings.embeddings {
        let embeddings = external::read_embeddings(path, source)?;
        let steps = timeline::steps_for_seconds(settings.chunk_seconds, fps).map_err(|e| error(source, e.to_string()))?;
        // (episode, start, end) of every chunk with an embedding, in dataset order.
        let mut chunks = Vec::new();
        let (mut images, mut acts) = (Vec::new(), Vec::new());
        for (i, mut table) in embeddings.into_iter().enumerate() {
            if table.is_empty() {
                continue;
            }
            let entry = &source.episodes()[i];
            let moves = delta_eef_actions(source, i)?;
            for range in timeline::dedup_chunks(entry.len, steps).map_err(|e| error(source, e.to_string()))? {
                let image = table.remove(&range.start).ok_or_else(|| {
                    error(source, format!("{}: episode {}: no embedding for the chunk starting at frame {} ({} steps per chunk)", path.display(), entry.key, range.start, steps))
                })?;
                images.push(image.iter().map(|v| *v as f32).collect::<Vec<f32>>());
                acts.push(chunk_actions(&moves, range.start, range.end).map_err(|e| error(source, e))?);
                chunks.push((i, range.start, range.end));
            }
            if let Some(extra) = table.keys().min() {
                return Err(error(source, format!("{}: episode {}: frame {extra} is not the start of a {steps}-step chunk", path.display(), entry.key)));
            }
        }
        let w = settings.image_weight;
        let features = dedup::joint_features(&[(&images, w), (&acts, 1.0 - w)]).map_err(|e| error(source, e.to_string()))?;
        let clusters = dedup::spherical_kmeans(&features, settings.clusters, settings.iterations, settings.seed);
        let sims = dedup::max_similarity_to_earlier(&features, &clusters, settings.seed);
        let id = |c: usize| {
            let (ep, s, e) = chunks[c];
            format!("{}-{s}-{e}", source.episodes()[ep].key)
        };
        for (c, (ep, start, end)) in chunks.iter().enumerate() {
            episodes[*ep].dedup_chunks.push(ChunkSimilarity { start: *start, end: *end, max_sim: sims[c].max_sim });
            episodes[*ep].dedup_most_similar.push(sims[c].most_similar.map(id));
        }
        origin.push(format!(
            "dedup from {} ({} chunks of {} steps, {} clusters)",
            path.display(),
            chunks.len(),
            steps,
            clusters.centroids.len()
        ));
    }
    Ok(DatasetScores { origin: origin.join("; "), episodes })
}
