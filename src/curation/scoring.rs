//! Scoring a dataset: suboptimality from progress probabilities and redundancy from chunk
//! embeddings plus the chunk's 7-DoF actions, into the same `DatasetScores` that imported
//! scores become, so `prune` and the sidecar treat both alike.

use std::path::PathBuf;

use scizor_episode::ChunkSimilarity;
use scizor_episode::{ActionConvention, Column, EpisodeEntry, Source};

use super::dedup;
use super::dedup::streamed::{DedupLimits, FeatureRows};
use super::external;
use super::progress::dinov2::{self, Dinov2};
use super::progress::frames::{self, resize};
use super::progress::state::{self, StateChoice, StateInput};
use super::progress::{
    self as progress_model, FrameStore, FrozenEncoder, ProgressConfig, ProgressModel, TrainSettings,
};
use super::scores::{DatasetScores, EpisodeScoreSet};
use super::subopt::{self, SuboptSettings};
use crate::error::Error;
use crate::normalize::{actions, timeline};

/// Where suboptimality comes from.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProgressSource {
    /// Probabilities computed elsewhere (a Parquet table).
    Table(PathBuf),
    /// A progress model trained before (safetensors + config.json in a folder).
    Model(PathBuf),
    /// Train the built-in model on this dataset (optionally saving it).
    Train { save: Option<PathBuf> },
}

/// Where chunk embeddings come from.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EmbeddingSource {
    /// Embeddings computed elsewhere (a Parquet table).
    Table(PathBuf),
    /// The built-in embedding: the chunk's 8 frames as 8 x 8 colour thumbnails.
    Thumbnails,
    /// The frozen frame encoder's CLS tokens of the chunk's 8 frames, concatenated.
    FrameEncoder,
}

/// A frozen frame encoder for the progress model and the chunk embedding.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EncoderSettings {
    /// `dinov2-small|base|large`, a hub id, or a model folder (see `dinov2::locate`).
    pub name: String,
    /// Frames are resized to this square first (224: the DINOv2 processor's crop size).
    pub image_size: usize,
    /// The patch grid is average-pooled to pool x pool tokens.
    pub pool: usize,
}

/// What `score_dataset` reports while it works.
pub enum ScoringProgress {
    Encoding { done: usize, total: usize },
    Training { step: usize, loss: f32 },
}

/// Everything `score` needs besides the dataset.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ScoringSettings {
    pub progress: Option<ProgressSource>,
    pub embeddings: Option<EmbeddingSource>,
    /// The camera the built-in model and embedding watch (default: `frames::default_camera`).
    pub camera: Option<String>,
    /// None: the built-in patch embedding, learned with the predictor.
    pub encoder: Option<EncoderSettings>,
    /// The robot state a newly trained progress model watches beside the frames.
    pub state: StateChoice,
    pub training: TrainSettings,
    pub subopt: SuboptSettings,
    /// Dedup chunk length in seconds (2 s for robomimic files, the reference OXE run used 3).
    pub chunk_seconds: f64,
    /// 0 chooses the square root of the number of chunks.
    pub clusters: usize,
    pub iterations: usize,
    pub seed: u64,
    /// Weight of the video embedding in the joint feature; the actions get the rest.
    pub image_weight: f64,
    /// k-means trains on at most this many chunks per centroid (faiss's default, 256).
    pub kmeans_points_per_centroid: usize,
    /// Chunk features the dedup step holds at once, in floats; no effect on the result.
    #[serde(skip)]
    pub dedup_memory_floats: usize,
}

fn error(source: &dyn Source, message: String) -> Error {
    Error::Table { file: source.info().path.display().to_string(), message }
}

/// The actions (7-DoF delta end effector where the format's convention allows, else the raw
/// vector) of the 8 frames the reference samples from a chunk, flattened (56 values for 7-DoF).
fn chunk_actions(all: &[Vec<f64>], start: usize, end: usize) -> Result<Vec<f32>, String> {
    let picks = timeline::chunk_frame_indices(end - start).map_err(|e| e.to_string())?;
    Ok(picks.iter().flat_map(|i| all[start + i].iter().map(|v| *v as f32)).collect())
}

fn dedup_actions(source: &dyn Source, index: usize) -> Result<Vec<Vec<f64>>, Error> {
    let info =
        source.info().action.clone().ok_or_else(|| error(source, "the dataset declares no action feature".into()))?;
    crate::supervise::reading_episode(&source.episodes()[index].key);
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
                .map(|rows| rows.into_iter().map(|r| r.to_vec()).collect())
        }
        ActionConvention::DeltaEef if dims == 7 => Ok(values.chunks_exact(7).map(<[f64]>::to_vec).collect()),
        ActionConvention::DeltaEef => {
            return Err(error(source, format!("episode {key}: {} has {dims} values per step, expected 7", info.key)))
        }
        ActionConvention::Raw if dims > 0 => Ok(values.chunks_exact(dims).map(<[f64]>::to_vec).collect()),
        ActionConvention::Raw => return Err(error(source, format!("episode {key}: {} has no values", info.key))),
    };
    converted.map_err(|e| error(source, format!("episode {key}: key {}: {e}", info.key)))
}

fn scoring_camera(source: &dyn Source, settings: &ScoringSettings) -> Result<String, Error> {
    match &settings.camera {
        Some(c) => Ok(c.clone()),
        None => frames::default_camera(source)
            .ok_or_else(|| error(source, "the dataset has no camera images to score".into())),
    }
}

/// Frames of the scoring camera, read once for training, prediction and thumbnails.
fn frame_store(source: &dyn Source, settings: &ScoringSettings, size: usize) -> Result<(FrameStore, String), Error> {
    let camera = scoring_camera(source, settings)?;
    Ok((FrameStore::read(source, &camera, size)?, camera))
}

/// Loads the frozen encoder `name` (for a saved model, checked against the one it was
/// trained on).
fn load_encoder(
    source: &dyn Source,
    settings: &ScoringSettings,
    name: &str,
    expected: Option<&FrozenEncoder>,
) -> Result<Dinov2, Error> {
    let folder = dinov2::locate(name).map_err(|e| error(source, format!("--encoder {e}")))?;
    let device = settings.training.device.candle().map_err(|e| error(source, e))?;
    let encoder = Dinov2::load(&folder, &device).map_err(|e| error(source, e))?;
    if let Some(expected) = expected {
        if expected.dinov2 != encoder.config {
            return Err(error(
                source,
                format!(
                    "the progress model was trained on the encoder in {}, and {} has another shape",
                    expected.folder,
                    folder.display()
                ),
            ));
        }
    }
    Ok(encoder)
}

/// The encoder `choice` names, with the setup a model trained on its tokens records.
fn new_encoder(
    source: &dyn Source,
    settings: &ScoringSettings,
    choice: &EncoderSettings,
) -> Result<(Dinov2, FrozenEncoder), Error> {
    let encoder = load_encoder(source, settings, &choice.name, None)?;
    let setup = FrozenEncoder {
        folder: encoder.folder.display().to_string(),
        dinov2: encoder.config.clone(),
        image_size: choice.image_size,
        pool: choice.pool,
    };
    Ok((encoder, setup))
}

/// Frames of the scoring camera with the encoder's tokens of each, and 32 px thumbnails.
fn encoded_store(
    source: &dyn Source,
    settings: &ScoringSettings,
    encoder: &Dinov2,
    setup: &FrozenEncoder,
    report: &mut impl FnMut(ScoringProgress),
) -> Result<(FrameStore, String), Error> {
    let camera = scoring_camera(source, settings)?;
    let store = FrameStore::read_encoded(source, &camera, 32, encoder, setup, |done, total| {
        report(ScoringProgress::Encoding { done, total })
    })?;
    Ok((store, camera))
}

/// The store with the robot state `states` (read from this dataset), normalised as `input` says.
fn with_states(
    source: &dyn Source,
    frames: FrameStore,
    states: Vec<Vec<Vec<f32>>>,
    input: &StateInput,
) -> Result<FrameStore, Error> {
    frames
        .with_states(states, input)
        .map_err(|e| error(source, format!("progress state {}: {e}", input.keys.join(","))))
}

/// What the model watches beside the camera, for the summary: `, state a + b`, or nothing.
fn watched_state(config: &ProgressConfig) -> String {
    match &config.state {
        Some(input) => format!(", state {}", input.keys.join(" + ")),
        None => String::new(),
    }
}

fn describe(setup: &FrozenEncoder) -> String {
    let d = &setup.dinov2;
    format!(
        "frozen DINOv2 from {} ({} layers, hidden {}, {} px frames, CLS + {}x{} pooled tokens)",
        setup.folder, d.num_hidden_layers, d.hidden_size, setup.image_size, setup.pool, setup.pool
    )
}

/// What scoring computes episode by episode, before the dataset-wide dedup step: a shard of a
/// sharded run computes this for its episodes, and the reduce step finishes it for all.
#[derive(Debug, Default)]
pub struct MappedScores {
    /// Subop (and window) scores, filled; dedup still empty.
    pub scores: DatasetScores,
    /// Per episode, the progress model's bin probabilities per frame, where a model or a table
    /// gave them (the reduce step recomputes subop from them over every episode).
    pub probs: Vec<Option<Vec<Vec<f64>>>>,
    /// The joint feature of every dedup chunk, when dedup is computed.
    pub chunks: Option<ChunkFeatures>,
    /// Where the parts came from, for the summary.
    pub origin: Vec<String>,
}

/// The joint (video + actions) feature of every dedup chunk, in dataset order.
#[derive(Debug, Default)]
pub struct ChunkFeatures {
    /// What the video part was computed from, for the summary.
    pub from: String,
    /// Steps per chunk.
    pub steps: usize,
    /// (episode index, start, end) of every chunk.
    pub chunks: Vec<(usize, usize, usize)>,
    /// One unit-length feature per chunk.
    pub features: Features,
}

/// Where the chunk features are: computed here, or in the shards' partial results on disk
/// (the reduce step reads them in passes, never all at once).
#[derive(Debug)]
pub enum Features {
    Memory(Vec<Vec<f32>>),
    Partials(super::partial::PartialRows),
}

impl Default for Features {
    fn default() -> Self {
        Features::Memory(Vec::new())
    }
}

impl Features {
    pub fn rows(&self) -> &dyn FeatureRows {
        match self {
            Features::Memory(rows) => rows,
            Features::Partials(rows) => rows,
        }
    }
}

/// Scores the dataset from the inputs named in `settings`; `report` follows the encoding of
/// frames and the training of the progress model.
pub fn score_dataset(
    source: &dyn Source,
    settings: &ScoringSettings,
    report: impl FnMut(ScoringProgress),
) -> Result<DatasetScores, Error> {
    let mut mapped = map_scores(source, settings, report)?;
    if let Some(chunks) = mapped.chunks.take() {
        let said = reduce_dedup(source.episodes(), &mut mapped.scores, &chunks, settings)?;
        mapped.origin.push(said);
    }
    mapped.scores.origin = mapped.origin.join("; ");
    Ok(mapped.scores)
}

/// Suboptimality from every scored episode's probabilities, together (the OXE-compatible
/// variant runs across episode boundaries), into `scores`.
pub fn subop_from_probs(
    probs: &[Option<Vec<Vec<f64>>>],
    fps: f64,
    settings: &SuboptSettings,
    scores: &mut DatasetScores,
) -> Result<(), Error> {
    let scored: Vec<usize> = (0..probs.len()).filter(|i| probs[*i].is_some()).collect();
    let inputs: Vec<Vec<Vec<f64>>> = scored.iter().map(|i| probs[*i].clone().unwrap_or_default()).collect();
    let result = subopt::subopt_detailed(&inputs, fps, settings)?;
    for ((i, window), s) in scored.iter().zip(result.window).zip(result.scores) {
        scores.episodes[*i].subop = Some(s);
        scores.episodes[*i].window = Some(window);
    }
    Ok(())
}

/// The dataset-wide dedup step: spherical k-means over every chunk's feature, then each
/// chunk's largest similarity to an earlier member of its cluster, into `scores`. Returns
/// what the summary says of it.
pub fn reduce_dedup(
    episodes: &[EpisodeEntry],
    scores: &mut DatasetScores,
    chunks: &ChunkFeatures,
    settings: &ScoringSettings,
) -> Result<String, Error> {
    let rows = chunks.features.rows();
    let k = match settings.clusters {
        0 => ((rows.len() as f64).sqrt().round() as usize).max(1),
        k => k,
    };
    let limits = DedupLimits {
        points_per_centroid: settings.kmeans_points_per_centroid,
        budget_floats: settings.dedup_memory_floats,
    };
    let found = dedup::streamed::dedup_rows(rows, k, settings.iterations, settings.seed, limits)?;
    let sims = &found.similarities;
    let id = |c: usize| {
        let (ep, s, e) = chunks.chunks[c];
        format!("{}-{s}-{e}", episodes[ep].key)
    };
    for (c, (ep, start, end)) in chunks.chunks.iter().enumerate() {
        let episode = &mut scores.episodes[*ep];
        episode.dedup_chunks.push(ChunkSimilarity { start: *start, end: *end, max_sim: sims[c].max_sim });
        episode.dedup_most_similar.push(sims[c].most_similar.map(id));
    }
    let sample = match found.sample {
        s if s == chunks.chunks.len() => String::new(),
        s => format!(", k-means trained on {s}"),
    };
    Ok(format!(
        "dedup from {} ({} chunks of {} steps, {} clusters{sample})",
        chunks.from,
        chunks.chunks.len(),
        chunks.steps,
        found.clusters
    ))
}

/// Trains the built-in progress model on every episode of `source` (a sharded run trains on
/// the whole dataset or a seeded sample of it, once): the model and the frames it read.
pub fn train_progress_model(
    source: &dyn Source,
    settings: &ScoringSettings,
    mut report: impl FnMut(ScoringProgress),
) -> Result<(ProgressModel, FrameStore, String), Error> {
    let mut config = ProgressConfig::small(settings.subopt.bin_edges.clone());
    let (frames, camera) = match &settings.encoder {
        Some(choice) => {
            let (encoder, setup) = new_encoder(source, settings, choice)?;
            let read = encoded_store(source, settings, &encoder, &setup, &mut report)?;
            config.encoder = describe(&setup);
            config.frozen_encoder = Some(setup);
            read
        }
        None => frame_store(source, settings, config.image_size)?,
    };
    let state_keys = state::resolve_keys(source, &settings.state);
    let (frames, state) = if state_keys.is_empty() {
        (frames, None)
    } else {
        let states = state::read_states(source, &state_keys)?;
        let input = state::statistics(state_keys, &states);
        (with_states(source, frames, states, &input)?, Some(input))
    };
    let config = ProgressConfig {
        trained_on: source.info().path.display().to_string(),
        camera: camera.clone(),
        state,
        ..config
    };
    let model = progress_model::train(&frames, config, &settings.training, |step, loss| {
        report(ScoringProgress::Training { step, loss })
    })
    .map_err(|e| error(source, e))?;
    Ok((model, frames, camera))
}

/// Everything of scoring that is computed episode by episode: the progress model's
/// probabilities and the subop scores, and the chunk features. The model is trained here when
/// `settings` say so (on every episode of `source`).
pub fn map_scores(
    source: &dyn Source,
    settings: &ScoringSettings,
    mut report: impl FnMut(ScoringProgress),
) -> Result<MappedScores, Error> {
    let n = source.episodes().len();
    let mut mapped = MappedScores {
        scores: DatasetScores { origin: String::new(), episodes: vec![EpisodeScoreSet::default(); n] },
        probs: vec![None; n],
        ..Default::default()
    };
    let fps = source.info().fps.ok_or_else(|| error(source, "the dataset has no control frequency".into()))?;
    let origin = &mut mapped.origin;
    let mut store: Option<(FrameStore, String)> = None;
    // The goal window of a model's predictions, in steps.
    let window =
        || timeline::steps_for_seconds(settings.subopt.window_seconds, fps).map_err(|e| error(source, e.to_string()));
    let model_probs = match &settings.progress {
        Some(ProgressSource::Model(dir)) => {
            let device = settings.training.device.candle().map_err(|e| error(source, e))?;
            let model = ProgressModel::load(dir, &device).map_err(|e| error(source, e))?;
            let (frames, _) = match &model.config.frozen_encoder {
                Some(setup) => {
                    let name =
                        settings.encoder.as_ref().map(|e| e.name.clone()).unwrap_or_else(|| setup.folder.clone());
                    let encoder = load_encoder(source, settings, &name, Some(setup))?;
                    encoded_store(source, settings, &encoder, setup, &mut report)?
                }
                None => frame_store(source, settings, model.config.image_size)?,
            };
            let frames = match &model.config.state {
                Some(input) => with_states(source, frames, state::read_states(source, &input.keys)?, input)?,
                None => frames,
            };
            let probs =
                progress_model::predict_probabilities(&model, &frames, window()?).map_err(|e| error(source, e))?;
            origin.push(format!(
                "progress model {} ({}{})",
                dir.display(),
                model.config.encoder,
                watched_state(&model.config)
            ));
            store = Some((frames, model.config.camera.clone()));
            Some(probs.into_iter().map(Some).collect::<Vec<_>>())
        }
        Some(ProgressSource::Train { save }) => {
            let (model, frames, camera) = train_progress_model(source, settings, &mut report)?;
            if let Some(dir) = save {
                model.save(dir).map_err(|e| error(source, e))?;
            }
            let probs =
                progress_model::predict_probabilities(&model, &frames, window()?).map_err(|e| error(source, e))?;
            origin.push(format!(
                "progress model trained here ({} steps, {}, camera {camera}{})",
                settings.training.steps,
                model.config.encoder,
                watched_state(&model.config)
            ));
            store = Some((frames, camera));
            Some(probs.into_iter().map(Some).collect::<Vec<_>>())
        }
        Some(ProgressSource::Table(path)) => {
            origin.push(format!("subop from {} ({:?} variant)", path.display(), settings.subopt.variant));
            Some(external::read_probabilities(path, source)?)
        }
        None => None,
    };
    if let Some(probs) = model_probs {
        subop_from_probs(&probs, fps, &settings.subopt, &mut mapped.scores)
            .map_err(|e| error(source, e.to_string()))?;
        mapped.probs = probs;
    }
    let thumbnails = matches!(settings.embeddings, Some(EmbeddingSource::Thumbnails));
    if thumbnails && store.is_none() {
        store = Some(frame_store(source, settings, 32)?);
    }
    let by_encoder = matches!(settings.embeddings, Some(EmbeddingSource::FrameEncoder));
    if by_encoder && store.as_ref().is_none_or(|(s, _)| s.features.is_none()) {
        let choice = settings
            .encoder
            .as_ref()
            .ok_or_else(|| error(source, "the frame-encoder chunk embedding needs --encoder".into()))?;
        let (encoder, setup) = new_encoder(source, settings, choice)?;
        store = Some(encoded_store(source, settings, &encoder, &setup, &mut report)?);
    }
    if let Some(embedding_source) = &settings.embeddings {
        let steps =
            timeline::steps_for_seconds(settings.chunk_seconds, fps).map_err(|e| error(source, e.to_string()))?;
        let (path, embeddings) = match embedding_source {
            EmbeddingSource::Table(path) => {
                (path.display().to_string(), external::read_embeddings(path, source, steps)?)
            }
            EmbeddingSource::Thumbnails => {
                let (frames, camera) = store.as_ref().expect("frames read above");
                (
                    format!("built-in thumbnails of {camera}"),
                    thumbnail_embeddings(frames, steps).map_err(|e| error(source, e))?,
                )
            }
            EmbeddingSource::FrameEncoder => {
                let (frames, camera) = store.as_ref().expect("frames read above");
                (
                    format!("frame-encoder CLS tokens of {camera}"),
                    encoder_embeddings(frames, steps).map_err(|e| error(source, e))?,
                )
            }
        };
        // (episode, start, end) of every chunk with an embedding, in dataset order.
        let mut chunks = Vec::new();
        let (mut images, mut acts) = (Vec::new(), Vec::new());
        for (i, mut table) in embeddings.into_iter().enumerate() {
            if table.is_empty() {
                continue;
            }
            let entry = &source.episodes()[i];
            let moves = dedup_actions(source, i)?;
            for range in timeline::dedup_chunks(entry.len, steps).map_err(|e| error(source, e.to_string()))? {
                let image = table.remove(&range.start).ok_or_else(|| {
                    error(
                        source,
                        format!(
                            "{path}: episode {}: no embedding for the chunk starting at frame {} ({} steps per chunk)",
                            entry.key, range.start, steps
                        ),
                    )
                })?;
                images.push(image.iter().map(|v| *v as f32).collect::<Vec<f32>>());
                acts.push(chunk_actions(&moves, range.start, range.end).map_err(|e| error(source, e))?);
                chunks.push((i, range.start, range.end));
            }
            if let Some(extra) = table.keys().min() {
                return Err(error(
                    source,
                    format!("{path}: episode {}: frame {extra} is not the start of a {steps}-step chunk", entry.key),
                ));
            }
        }
        let w = settings.image_weight;
        let features =
            dedup::joint_features(&[(&images, w), (&acts, 1.0 - w)]).map_err(|e| error(source, e.to_string()))?;
        mapped.chunks = Some(ChunkFeatures { from: path, steps, chunks, features: Features::Memory(features) });
    }
    Ok(mapped)
}

/// The frame-encoder chunk embedding: the CLS tokens (the first token of each frame) of the 8 frames the reference samples from each chunk, concatenated.
fn encoder_embeddings(
    store: &FrameStore,
    steps: usize,
) -> Result<Vec<std::collections::HashMap<usize, Vec<f64>>>, String> {
    let features = store.features.as_ref().ok_or("no encoder tokens were computed")?;
    features
        .iter()
        .map(|episode| {
            let mut out = std::collections::HashMap::new();
            for range in timeline::dedup_chunks(episode.len(), steps).map_err(|e| e.to_string())? {
                let picks = timeline::chunk_frame_indices(range.len()).map_err(|e| e.to_string())?;
                let vector: Vec<f64> = picks
                    .iter()
                    .flat_map(|i| episode[range.start + i][..store.token_width].iter().copied())
                    .map(f64::from)
                    .collect();
                out.insert(range.start, vector);
            }
            Ok(out)
        })
        .collect()
}

/// The built-in chunk embedding: the 8 frames the reference samples from each chunk, as
/// 8 x 8 colour thumbnails scaled to [0, 1], concatenated (1536 values).
fn thumbnail_embeddings(
    store: &FrameStore,
    steps: usize,
) -> Result<Vec<std::collections::HashMap<usize, Vec<f64>>>, String> {
    store
        .episodes
        .iter()
        .map(|episode| {
            let mut out = std::collections::HashMap::new();
            for range in timeline::dedup_chunks(episode.frames.len(), steps).map_err(|e| e.to_string())? {
                let picks = timeline::chunk_frame_indices(range.len()).map_err(|e| e.to_string())?;
                let vector: Vec<f64> = picks
                    .iter()
                    .flat_map(|i| resize(&episode.frames[range.start + i], episode.size, episode.size, 3, 8))
                    .map(|v| v as f64 / 255.0)
                    .collect();
                out.insert(range.start, vector);
            }
            Ok(out)
        })
        .collect()
}
