//! Training the progress predictor on a dataset's own frames, and predicting with it.

use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use scizor_episode::{DriverError, Source};

use super::dinov2::{self, Dinov2};
use super::frames::{self, EpisodeFrames};
use super::model::{patchify_into, FrozenEncoder, ProgressConfig, ProgressModel};
use crate::curation::dedup::SplitMix64;
use crate::curation::subopt::goal_distances;
use candle_core::Tensor;

/// Every episode's frames of one camera, resized, in memory (bytes: 12 KB a frame at 64 px),
/// and with a frozen encoder each frame's pooled tokens (17 x 384 floats, 26 KB a frame, for
/// DINOv2-small with a 4 x 4 pool).
pub struct FrameStore {
    pub episodes: Vec<EpisodeFrames>,
    /// [episode][frame] -> tokens x hidden values, when a frozen encoder made the inputs.
    pub features: Option<Vec<Vec<Vec<f32>>>>,
    /// Values per token of `features` (the encoder's hidden size); 0 without features.
    pub token_width: usize,
    /// [episode][frame] -> the normalised robot state, when the model watches it.
    pub states: Option<Vec<Vec<Vec<f32>>>>,
    pub fps: f64,
}

impl FrameStore {
    /// Frames already in memory, with no encoder tokens and no state.
    pub fn from_frames(episodes: Vec<EpisodeFrames>, fps: f64) -> Self {
        Self { episodes, features: None, token_width: 0, states: None, fps }
    }

    pub fn read(source: &dyn Source, camera: &str, size: usize) -> Result<Self, DriverError> {
        let fps = source.info().fps.unwrap_or(20.0);
        let episodes = (0..source.episodes().len())
            .map(|i| frames::read_episode_frames(source, i, camera, size))
            .collect::<Result<_, _>>()?;
        Ok(Self::from_frames(episodes, fps))
    }

    /// Reads every episode once: frames at `thumb_size` for the built-in embedding and the
    /// report, and the encoder's pooled tokens of each frame at the encoder's size. Memory
    /// holds one episode's full-size frames at a time. `report(done, total)` counts episodes.
    pub fn read_encoded(
        source: &dyn Source,
        camera: &str,
        thumb_size: usize,
        encoder: &Dinov2,
        setup: &FrozenEncoder,
        mut report: impl FnMut(usize, usize),
    ) -> Result<Self, DriverError> {
        let fps = source.info().fps.unwrap_or(20.0);
        let n = source.episodes().len();
        let (mut episodes, mut features) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for i in 0..n {
            let mut sized = frames::read_episode_frames_sized(source, i, camera, &[thumb_size, setup.image_size])?;
            let full = sized.pop().expect("two sizes");
            let tokens = encode_frames(encoder, &full.frames, setup).map_err(|e| {
                DriverError::new(&source.info().path, format!("DINOv2 encoder: {e}"))
                    .episode(source.episodes()[i].key.clone())
                    .key(camera)
            })?;
            episodes.push(sized.pop().expect("two sizes"));
            features.push(tokens);
            report(i + 1, n);
        }
        Ok(Self { features: Some(features), token_width: setup.dinov2.hidden_size, ..Self::from_frames(episodes, fps) })
    }

    /// The model's input for the frames `picks` (episode, frame), batch-major: each frame's
    /// image tokens, then its state when the model has one.
    fn inputs(&self, picks: &[(usize, usize)], config: &ProgressConfig) -> Vec<f32> {
        let mut out = Vec::with_capacity(picks.len() * config.frame_width());
        for &(episode, frame) in picks {
            match &self.features {
                Some(features) => out.extend_from_slice(&features[episode][frame]),
                None => patchify_into(&self.episodes[episode].frames[frame], config, &mut out),
            }
            if let (Some(states), true) = (&self.states, config.state.is_some()) {
                out.extend_from_slice(&states[episode][frame]);
            }
        }
        out
    }

    /// Adds the robot state the model watches, normalised with the model's statistics.
    pub fn with_states(
        mut self,
        mut states: Vec<Vec<Vec<f32>>>,
        input: &super::state::StateInput,
    ) -> Result<Self, String> {
        for (e, (episode, frames)) in states.iter().zip(&self.episodes).enumerate() {
            if episode.len() != frames.frames.len() {
                return Err(format!(
                    "episode {e}: {} state steps and {} camera frames",
                    episode.len(),
                    frames.frames.len()
                ));
            }
            if let Some(row) = episode.iter().find(|r| r.len() != input.dims()) {
                return Err(format!(
                    "episode {e}: the state has {} values a step, the model expects {}",
                    row.len(),
                    input.dims()
                ));
            }
        }
        super::state::normalise(&mut states, input);
        self.states = Some(states);
        Ok(self)
    }
}

/// Frames through the frozen encoder, in batches, to pooled tokens per frame.
pub fn encode_frames(
    encoder: &Dinov2,
    frames: &[Vec<u8>],
    setup: &FrozenEncoder,
) -> candle_core::Result<Vec<Vec<f32>>> {
    const BATCH: usize = 16;
    let size = setup.image_size;
    let mut out = Vec::with_capacity(frames.len());
    for batch in frames.chunks(BATCH) {
        let refs: Vec<&[u8]> = batch.iter().map(Vec::as_slice).collect();
        let pixels =
            Tensor::from_vec(dinov2::pixel_values(&refs, size), (refs.len(), 3, size, size), encoder.device())?;
        out.extend(dinov2::pooled_tokens(&encoder.forward(&pixels)?, setup.pool)?);
    }
    Ok(out)
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct TrainSettings {
    pub steps: usize,
    pub batch: usize,
    /// Peak learning rate of the one-cycle schedule (AdamW).
    pub learning_rate: f64,
    pub weight_decay: f64,
    pub seed: u64,
    pub device: super::ComputeDevice,
}

impl Default for TrainSettings {
    fn default() -> Self {
        // Tuned on synthetic progress videos and the defect benchmark: smaller or shorter runs
        // stall near chance; 6000 steps beat 3000 there (loss 1.17 against 1.30 at 64 px).
        Self {
            steps: 6000,
            batch: 32,
            learning_rate: 3e-3,
            weight_decay: 1e-3,
            seed: 0,
            device: super::ComputeDevice::Cpu,
        }
    }
}

/// The reference's class of a time gap: `bucketize(dt, inner_edges, right=False)`, i.e. the
/// number of inner edges strictly below dt (training bins are right-closed, a quirk the
/// reference has too: scizor-method.md §3.1).
pub fn gap_class(dt: f64, edges: &[f64]) -> usize {
    edges[1..edges.len() - 1].iter().filter(|b| dt > **b).count()
}

/// One training pair from an episode of `len` frames, as the reference robomimic loader draws
/// it (`get_rand_dist`): a bin k, a gap uniform inside it (capped by the episode's duration),
/// a start uniform where the gap fits.
pub fn sample_pair(rng: &mut SplitMix64, len: usize, fps: f64, edges: &[f64]) -> (usize, usize, usize) {
    let bins = edges.len() - 1;
    let k = rng.below(bins);
    let a = rng.next_f64();
    let hi = edges[k + 1].min(len as f64 / fps);
    let t = edges[k] * a + hi * (1.0 - a);
    let d = (t * fps).round().max(0.0) as usize;
    let start = rng.below(len.saturating_sub(1).saturating_sub(d).max(1));
    let end = (start + d).min(len.saturating_sub(1));
    (start, end, gap_class((end - start) as f64 / fps, edges))
}

fn one_cycle(step: usize, steps: usize, peak: f64) -> f64 {
    // torch OneCycleLR defaults: 10% warm-up from peak/25, cosine down to peak/25/1e4.
    let warm = ((steps as f64) * 0.1).max(1.0);
    let cos =
        |from: f64, to: f64, x: f64| to + (from - to) * (1.0 + (std::f64::consts::PI * x.clamp(0.0, 1.0)).cos()) / 2.0;
    let s = step as f64;
    if s < warm {
        cos(peak / 25.0, peak, s / warm)
    } else {
        cos(peak, peak / 25.0 / 1e4, (s - warm) / (steps as f64 - warm).max(1.0))
    }
}

/// Trains a new model; `report(step, loss)` is called every 50 steps.
pub fn train(
    store: &FrameStore,
    mut config: ProgressConfig,
    settings: &TrainSettings,
    mut report: impl FnMut(usize, f32),
) -> Result<ProgressModel, String> {
    let lengths: Vec<usize> = store.episodes.iter().map(|e| e.frames.len()).collect();
    let total: usize = lengths.iter().sum();
    if total < 2 {
        return Err("the dataset has too few frames to train a progress model".into());
    }
    config.fps = store.fps;
    config.steps = settings.steps;
    let device = settings.device.candle()?;
    let model = ProgressModel::seeded(config, settings.seed, &device).map_err(|e| e.to_string())?;
    let mut optimizer = AdamW::new(
        model.vars.all_vars(),
        ParamsAdamW { lr: settings.learning_rate, weight_decay: settings.weight_decay, ..Default::default() },
    )
    .map_err(|e| e.to_string())?;
    let mut rng = SplitMix64::new(settings.seed);
    let edges = model.config.bin_edges.clone();
    for step in 0..settings.steps {
        let mut current = Vec::with_capacity(settings.batch);
        let mut goal = Vec::with_capacity(settings.batch);
        let mut classes = Vec::with_capacity(settings.batch);
        for _ in 0..settings.batch {
            // Episodes in proportion to their length: the reference samples transitions.
            let mut at = rng.below(total);
            let ep = lengths.iter().position(|l| {
                if at < *l {
                    true
                } else {
                    at -= l;
                    false
                }
            });
            let ep = ep.unwrap_or(0);
            let (s, e, class) = sample_pair(&mut rng, lengths[ep], store.fps, &edges);
            current.push((ep, s));
            goal.push((ep, e));
            classes.push(class as u32);
        }
        let a = store.inputs(&current, &model.config);
        let b = store.inputs(&goal, &model.config);
        let mut run = || -> candle_core::Result<f32> {
            let logits = model.logits(&a, &b, settings.batch)?;
            let targets = candle_core::Tensor::from_slice(&classes, settings.batch, &device)?;
            let loss = candle_nn::loss::cross_entropy(&logits, &targets)?;
            optimizer.set_learning_rate(one_cycle(step, settings.steps, settings.learning_rate));
            optimizer.backward_step(&loss)?;
            loss.to_scalar::<f32>()
        };
        let loss = run().map_err(|e| e.to_string())?;
        if step % 50 == 0 || step + 1 == settings.steps {
            report(step, loss);
        }
    }
    Ok(model)
}

/// Bin probabilities for every frame against its goal frame min(i + W, L - 1).
pub fn predict_probabilities(
    model: &ProgressModel,
    store: &FrameStore,
    window: usize,
) -> Result<Vec<Vec<Vec<f64>>>, String> {
    const BATCH: usize = 256;
    store
        .episodes
        .iter()
        .enumerate()
        .map(|(ep, episode)| {
            let len = episode.frames.len();
            let goals = goal_distances(len, window);
            let mut out = Vec::with_capacity(len);
            for start in (0..len).step_by(BATCH) {
                let end = (start + BATCH).min(len);
                let current: Vec<(usize, usize)> = (start..end).map(|i| (ep, i)).collect();
                let goal: Vec<(usize, usize)> = (start..end).map(|i| (ep, i + goals[i])).collect();
                let probs = model
                    .probabilities(
                        &store.inputs(&current, &model.config),
                        &store.inputs(&goal, &model.config),
                        end - start,
                    )
                    .map_err(|e| e.to_string())?;
                out.extend(probs.into_iter().map(|p| p.into_iter().map(f64::from).collect()));
            }
            Ok(out)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curation::subopt::{subopt_scores, SuboptSettings, REFERENCE_BIN_EDGES};

    #[test]
    fn gap_classes_are_right_closed_like_the_reference() {
        let e = &REFERENCE_BIN_EDGES;
        assert_eq!(gap_class(0.0, e), 0);
        assert_eq!(gap_class(0.5, e), 0);
        assert_eq!(gap_class(0.55, e), 1);
        assert_eq!(gap_class(2.0, e), 2);
        assert_eq!(gap_class(7.0, e), 4);
    }

    #[test]
    fn pairs_fit_the_episode_and_cover_every_bin() {
        let mut rng = SplitMix64::new(3);
        let mut seen = [0usize; 5];
        for _ in 0..2000 {
            let (s, e, c) = sample_pair(&mut rng, 200, 20.0, &REFERENCE_BIN_EDGES);
            assert!(s <= e && e < 200);
            seen[c] += 1;
        }
        assert!(seen.iter().all(|n| *n > 100), "{seen:?}");
    }

    /// Frames whose picture shows progress: a bar that grows with time, its last pixel
    /// partly lit so that progress is visible between whole pixels.
    fn bar_frame(progress: f64, size: usize) -> Vec<u8> {
        let filled = progress * size as f64;
        let mut f = vec![30u8; size * size * 3];
        for y in 0..size {
            for x in 0..size {
                let cover = (filled - x as f64).clamp(0.0, 1.0);
                let at = (y * size + x) * 3;
                for (c, full) in [220.0, 180.0, 40.0].iter().enumerate() {
                    f[at + c] = (30.0 + cover * (full - 30.0)).round() as u8;
                }
            }
        }
        f
    }

    /// `steady` with a pause: the robot stops for 2 s at frame 60, then carries on as before.
    fn with_pause<T: Clone>(steady: &[T]) -> Vec<T> {
        let mut paused = steady[..60].to_vec();
        paused.extend(std::iter::repeat_n(steady[60].clone(), 40));
        paused.extend_from_slice(&steady[60..]);
        paused
    }

    /// `test` holds a paused episode and its steady twin: the pause's frames must score higher
    /// than the same frames of the twin, and the model must predict the same once saved and
    /// loaded. Returns the loaded model.
    fn assert_the_pause_scores_higher(model: &ProgressModel, test: &FrameStore) -> ProgressModel {
        let probs = predict_probabilities(model, test, 40).unwrap();
        let scores = subopt_scores(&probs, 20.0, &SuboptSettings::default()).unwrap();
        let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;
        let (inside, steady_same_frames) = (mean(&scores[0][60..100]), mean(&scores[1][60..100]));
        assert!(inside > steady_same_frames + 0.1, "pause {inside:.3} vs steady {steady_same_frames:.3}");
        let dir = tempfile::tempdir().unwrap();
        model.save(dir.path()).unwrap();
        let loaded = ProgressModel::load(dir.path(), &candle_core::Device::Cpu).unwrap();
        assert_eq!(predict_probabilities(&loaded, test, 40).unwrap(), probs);
        loaded
    }

    /// The camera shows nothing (every frame the same); only the state moves. A model that
    /// watches the state must still see a pause, and must be saved with its statistics.
    #[test]
    fn the_state_alone_shows_a_pause() {
        use crate::curation::progress::state;
        let size = 8;
        let blank = vec![90u8; size * size * 3];
        let pose = |t: usize| vec![t as f32 / 159.0 * 0.6 - 0.3, 0.05, 0.04];
        let steady: Vec<Vec<f32>> = (0..160).map(pose).collect();
        let paused = with_pause(&steady);
        let store_of = |states: Vec<Vec<Vec<f32>>>| {
            FrameStore::from_frames(
                states.iter().map(|s| EpisodeFrames { size, frames: vec![blank.clone(); s.len()] }).collect(),
                20.0,
            )
        };
        let training_states = vec![steady.clone(); 6];
        let input = state::statistics(vec!["eef_position".into()], &training_states);
        let store = store_of(training_states.clone()).with_states(training_states, &input).unwrap();
        let config = ProgressConfig {
            image_size: size,
            state: Some(input.clone()),
            ..ProgressConfig::small(REFERENCE_BIN_EDGES.to_vec())
        };
        let settings = TrainSettings { steps: 1500, batch: 32, ..Default::default() };
        let mut last = f32::MAX;
        let model = train(&store, config, &settings, |_, loss| last = loss).unwrap();
        assert!(last < 1.3, "the loss should fall well below ln 5 = 1.61: {last}");
        let test_states = vec![paused, steady];
        let test = store_of(test_states.clone()).with_states(test_states, &input).unwrap();
        let loaded = assert_the_pause_scores_higher(&model, &test);
        assert_eq!(loaded.config.state, Some(input), "the saved model keeps its state statistics");
    }

    #[test]
    fn a_trained_model_sees_a_pause_as_suboptimal() {
        let size = 16;
        let steady: Vec<Vec<u8>> = (0..160).map(|t| bar_frame(t as f64 / 159.0, size)).collect();
        let store = FrameStore::from_frames(vec![EpisodeFrames { size, frames: steady.clone() }; 6], 20.0);
        let paused = with_pause(&steady);
        let config = ProgressConfig { image_size: size, ..ProgressConfig::small(REFERENCE_BIN_EDGES.to_vec()) };
        let settings = TrainSettings { steps: 3000, batch: 32, ..Default::default() };
        let mut last = f32::MAX;
        let model = train(&store, config, &settings, |_, loss| last = loss).unwrap();
        assert!(last < 1.2, "the loss should fall well below ln 5 = 1.61: {last}");
        let test = FrameStore::from_frames(
            vec![EpisodeFrames { size, frames: paused }, EpisodeFrames { size, frames: steady }],
            20.0,
        );
        assert_the_pause_scores_higher(&model, &test);
    }
}
