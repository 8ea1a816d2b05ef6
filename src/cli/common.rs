//! What several subcommands share: opening inputs, threshold and chunking options, the
//! gathering of scores, and output formatting.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use scizor_episode::{Driver, FeatureEdits, OpenOptions, SinkOptions, Source};

use super::driver_options::{OpenDriverArgs, WriteDriverArgs};
use super::CliError;
use crate::curation::plan::Chunking;
use crate::curation::progress::state::StateChoice;
use crate::curation::progress::ComputeDevice;
use crate::curation::progress::TrainSettings;
use crate::curation::rules::{self, RuleRemoval, RuleSettings};
use crate::curation::scores::{self, DatasetScores};
use crate::curation::scoring::{self, EmbeddingSource, MappedScores, ProgressSource, ScoringProgress, ScoringSettings};
use crate::curation::subopt::{ScoreVariant, SuboptSettings, REFERENCE_BIN_EDGES};
use crate::curation::thresholds::{Preset, Rule, Thresholds};
use crate::progress;
use crate::registry;
use crate::selection::{MinLength, Selection};
use crate::shard::ShardSpec;

/// Opens an input: the driver from `--from` or a probe, its own options checked against it
/// (another format's are a usage error), corrupt episodes skipped if asked (reported on stderr).
pub fn open_input(
    path: &Path,
    from: Option<&str>,
    skip_corrupt: bool,
    formats: &OpenDriverArgs,
) -> Result<(&'static dyn Driver, Box<dyn Source>), CliError> {
    let driver = registry::for_input(path, from)?;
    if skip_corrupt && !driver.skips_corrupt() {
        return Err(CliError::usage(format!(
            "--skip-corrupt: the {} input cannot leave corrupt episodes out (an error stops the run)",
            driver.name()
        )));
    }
    let options = OpenOptions { skip_corrupt, format: formats.for_driver(driver)? };
    let source = driver.open_with(path, &options)?;
    // A dataset with many damaged episodes names the first few; validate lists them all.
    const SHOWN: usize = 10;
    let skipped = source.skipped();
    for skipped in skipped.iter().take(SHOWN) {
        eprintln!("warning: skipped corrupt episode {}: {}", skipped.key, skipped.reason);
    }
    if skipped.len() > SHOWN {
        eprintln!(
            "warning: skipped {} more corrupt episodes ({} in all; `scizor-convert validate {}` lists every one)",
            skipped.len() - SHOWN,
            skipped.len(),
            path.display()
        );
    }
    Ok((driver, source))
}

/// What a writing command did: the `--json` object and the human summary, printed by the
/// caller (a batch command such as `oxe` gathers them instead).
pub struct Summary {
    pub json: serde_json::Value,
    pub text: String,
}

impl Summary {
    /// As the output flags ask: one JSON object, the text, or nothing.
    pub fn print(&self, flags: &FileOutputArgs) {
        if flags.json {
            print_json(&self.json);
        } else if !flags.quiet {
            println!("{}", self.text);
        }
    }
}

/// How a command that writes a dataset reads its input format, writes and reports.
#[derive(Args, Clone, Debug)]
pub struct WriteArgs {
    /// Format to write (default: from the output name, else the input's format)
    #[arg(long)]
    pub to: Option<String>,
    #[command(flatten)]
    pub file: FileOutputArgs,
    #[command(flatten)]
    pub layout: OutputLayoutArgs,
}

/// What the output holds beyond the source: options every format shares, and each output
/// driver's own (composed from the registry, under the format's heading in `--help`).
#[derive(Args, Clone, Debug, Default)]
pub struct OutputLayoutArgs {
    /// Language instruction to store with every episode (for sources without one)
    #[arg(long)]
    pub language: Option<String>,
    #[command(flatten)]
    pub formats: WriteDriverArgs,
}

impl OutputLayoutArgs {
    /// These settings over `base`, for `driver`; an option `driver` has no place for is a
    /// usage error.
    pub fn sink_options(&self, driver: &dyn Driver, base: SinkOptions) -> Result<SinkOptions, CliError> {
        if self.language.is_some() && !driver.writes_language() {
            return Err(CliError::usage(format!(
                "--language: the {} output has no place for a language instruction",
                driver.name()
            )));
        }
        Ok(SinkOptions {
            language_instruction: self.language.clone(),
            format: self.formats.for_driver(driver)?,
            ..base
        })
    }
}

/// `--shard K/N`: one shard of a sharded run (docs/scale.md).
#[derive(Args, Clone, Debug, Default)]
pub struct ShardArgs {
    /// Work on shard K of N only (K from 0): the K-th of N contiguous ranges of the episode
    /// order, so the shards' outputs taken in K order are the single run's (see `merge`)
    #[arg(long, value_name = "K/N")]
    pub shard: Option<ShardSpec>,
}

impl ShardArgs {
    /// The episodes of `source` this run owns: all of them without `--shard`.
    pub fn range(&self, source: &dyn Source) -> std::ops::Range<usize> {
        self.shard.unwrap_or(ShardSpec::WHOLE).range(source.episodes().len())
    }
}

/// A dataset to look at (`info`, `validate`).
#[derive(Args, Clone, Debug)]
pub struct ReadArgs {
    /// The dataset
    pub path: PathBuf,
    /// Format of the input when it cannot be told from the file
    #[arg(long)]
    pub from: Option<String>,
    /// Print one JSON object
    #[arg(long)]
    pub json: bool,
    /// Leave out and count what is corrupt (MCAP: messages that do not match their schema)
    #[arg(long, alias = "skip-bad-messages")]
    pub skip_corrupt: bool,
    #[command(flatten)]
    pub formats: OpenDriverArgs,
}

impl ReadArgs {
    pub fn open(&self) -> Result<(&'static dyn Driver, Box<dyn Source>), CliError> {
        open_input(&self.path, self.from.as_deref(), self.skip_corrupt, &self.formats)
    }
}

/// Threshold options, shared by `prune` and `score`.
#[derive(Args, Clone, Debug)]
pub struct ThresholdArgs {
    /// Reference configuration: robomimic (remove top 29.3% suboptimal, 0.3% dedup chunks),
    /// oxe (11.9% / 4.5% per dataset), paper (absolute 0.58 / 0.99)
    #[arg(long, value_enum, default_value = "robomimic")]
    pub preset: Preset,
    /// Remove transitions whose mixed suboptimality score is above X
    #[arg(long, value_name = "X", conflicts_with = "subop_remove")]
    pub subop_threshold: Option<f64>,
    /// Remove the fraction F of transitions with the highest mixed score (0.2 = 20%)
    #[arg(long, value_name = "F", value_parser = fraction)]
    pub subop_remove: Option<f64>,
    /// Remove dedup chunks whose similarity to an earlier chunk is above X
    #[arg(long, value_name = "X", conflicts_with = "dedup_remove")]
    pub dedup_threshold: Option<f64>,
    /// Remove the fraction F of dedup chunks with the highest similarity
    #[arg(long, value_name = "F", value_parser = fraction)]
    pub dedup_remove: Option<f64>,
    /// Compute percentiles per dataset instead of over every input together
    #[arg(long)]
    pub per_dataset: bool,
    /// Weight of the trajectory mean in the mixed score m = a*mean(S) + (1-a)*S
    #[arg(long, value_name = "A", value_parser = fraction)]
    pub alpha: Option<f64>,
}

fn fraction(text: &str) -> Result<f64, String> {
    let v: f64 = text.parse().map_err(|_| format!("{text:?} is not a number"))?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not between 0 and 1"))
    }
}

impl ThresholdArgs {
    pub fn resolve(&self) -> Thresholds {
        let mut th = self.preset.thresholds();
        if let Some(x) = self.subop_threshold {
            th.subop = Some(Rule::Absolute(x));
        }
        if let Some(f) = self.subop_remove {
            th.subop = Some(Rule::RemoveFraction(f));
        }
        if let Some(x) = self.dedup_threshold {
            th.dedup = Some(Rule::Absolute(x));
        }
        if let Some(f) = self.dedup_remove {
            th.dedup = Some(Rule::RemoveFraction(f));
        }
        if let Some(a) = self.alpha {
            th.alpha = a;
        }
        th.per_dataset |= self.per_dataset;
        th
    }
}

/// Named consumer windows (paper Table 4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ChunkingPreset {
    /// robomimic BC: history 1, action chunk 1
    Bc,
    /// BC-Transformer(-GMM): history 10, action chunk 10
    BcTransformer,
    /// Octo: history 2, action chunk 4
    Octo,
}

#[derive(Args, Clone, Debug)]
pub struct ChunkingArgs {
    /// Observation history the training consumer reads (frames kept before each sample)
    #[arg(long, value_name = "H", value_parser = clap::value_parser!(u32).range(1..))]
    pub history: Option<u32>,
    /// Action chunk the consumer predicts (frames kept after each sample, including it)
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..))]
    pub horizon: Option<u32>,
    /// Named history/horizon: bc (1/1), bc-transformer (10/10), octo (2/4)
    #[arg(long, value_enum)]
    pub chunking: Option<ChunkingPreset>,
    /// Write runs of at most G dropped frames between kept ones as context instead of
    /// splitting the episode there
    #[arg(long, value_name = "G", default_value_t = 0)]
    pub merge_gap: usize,
}

impl ChunkingArgs {
    pub fn resolve(&self) -> Chunking {
        let (h, k) = match self.chunking {
            None | Some(ChunkingPreset::Bc) => (1, 1),
            Some(ChunkingPreset::BcTransformer) => (10, 10),
            Some(ChunkingPreset::Octo) => (2, 4),
        };
        Chunking {
            history: self.history.map(|v| v as usize).unwrap_or(h),
            horizon: self.horizon.map(|v| v as usize).unwrap_or(k),
            merge_gap: self.merge_gap,
        }
    }
}

/// Rule-based removal, shared by `prune` and `report`: frames removed for what they are, with
/// or without scores beside them.
#[derive(Args, Clone, Debug, Default)]
#[command(next_help_heading = "Rules (removal without scores)")]
pub struct RuleArgs {
    /// Remove the still stretch at the start and at the end of each episode lasting S seconds
    /// or more (default 0.5): neither the commanded motion nor the robot state changes beyond
    /// --idle-tol / --idle-state-tol (a held gripper command is still)
    #[arg(long, value_name = "S", num_args = 0..=1, default_missing_value = "0.5", value_parser = seconds)]
    pub trim_idle: Option<f64>,
    /// Also remove still stretches inside an episode longer than S seconds
    #[arg(long, value_name = "S", value_parser = seconds)]
    pub drop_static: Option<f64>,
    /// Largest commanded motion of a still step, in the action's units (default: 0.01 for
    /// robosuite OSC_POSE inputs, 0.001 m / rad for 7-DoF deltas, 0.001 change for other vectors)
    #[arg(long, value_name = "X", value_parser = non_negative)]
    pub idle_tol: Option<f64>,
    /// Largest change of the robot state over a still step, in the state's units (default
    /// 0.001: 1 mm for an end-effector position in metres)
    #[arg(long, value_name = "X", value_parser = non_negative, default_value_t = rules::DEFAULT_STATE_TOLERANCE)]
    pub idle_state_tol: f64,
    /// Remove the frame ranges of a CSV (with a header) or Parquet table of `episode, start,
    /// end` (end exclusive; episode: its key, or a number as --episodes reads it)
    #[arg(long, value_name = "FILE")]
    pub remove_frames: Option<PathBuf>,
    /// With rules, leave out the scores stored in the input and decide from the rules alone
    #[arg(long)]
    pub no_scores: bool,
}

fn seconds(text: &str) -> Result<f64, String> {
    let v: f64 = text.parse().map_err(|_| format!("{text:?} is not a number of seconds"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not a positive number of seconds"))
    }
}

fn non_negative(text: &str) -> Result<f64, String> {
    let v: f64 = text.parse().map_err(|_| format!("{text:?} is not a number"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not a finite number >= 0"))
    }
}

impl RuleArgs {
    pub fn settings(&self) -> RuleSettings {
        RuleSettings {
            trim_idle: self.trim_idle,
            drop_static: self.drop_static,
            idle_tol: self.idle_tol,
            idle_state_tol: self.idle_state_tol,
            remove_frames: self.remove_frames.clone(),
        }
    }

    /// The rule bits of every episode; empty when no rule is given (so `--no-scores` alone is
    /// a usage error).
    pub fn removal(&self, source: &dyn Source) -> Result<RuleRemoval, CliError> {
        let settings = self.settings();
        if settings.is_empty() {
            if self.no_scores {
                return Err(CliError::usage("--no-scores needs a rule (--trim-idle, --drop-static, --remove-frames)"));
            }
            return Ok(vec![]);
        }
        Ok(rules::rule_removal(source, &settings)?)
    }
}

/// Episode selection, shared by `convert` and `prune`: which whole episodes are written.
#[derive(Args, Clone, Debug, Default)]
#[command(next_help_heading = "Episode selection")]
pub struct SelectArgs {
    /// Only these episodes: keys and numbers, comma-separated, with inclusive ranges (0-9,12);
    /// a number is LeRobot's episode_index, else the position from 0 in `info`'s order
    #[arg(long = "episodes", value_name = "LIST")]
    pub select_episodes: Option<String>,
    /// Leave out these episodes (same LIST syntax)
    #[arg(long, value_name = "LIST")]
    pub exclude_episodes: Option<String>,
    /// Only episodes at least this long: frames (120) or seconds (2.5s)
    #[arg(long, value_name = "N|Ss")]
    pub min_length: Option<MinLength>,
    /// Only the episodes of a named subset: a robomimic filter key (mask/KEY), an RLDS split,
    /// a LeRobot split of info.json
    #[arg(long, value_name = "KEY")]
    pub filter_key: Option<String>,
    /// Only episodes whose task (LeRobot) or language instruction (RLDS) contains TEXT,
    /// ignoring case
    #[arg(long, value_name = "TEXT")]
    pub task: Option<String>,
}

impl SelectArgs {
    pub fn selection(&self) -> Selection {
        Selection {
            episodes: self.select_episodes.clone(),
            exclude_episodes: self.exclude_episodes.clone(),
            min_length: self.min_length,
            filter_key: self.filter_key.clone(),
            task: self.task.clone(),
        }
    }

    /// Per episode: selected or not; None without selection flags. Refused beside `--shard`,
    /// whose ranges count the whole dataset's episodes.
    pub fn resolve(&self, source: &dyn Source, shard: &ShardArgs) -> Result<Option<Vec<bool>>, CliError> {
        let selection = self.selection();
        if selection.is_empty() {
            return Ok(None);
        }
        if shard.shard.is_some() {
            return Err(CliError::usage(
                "an episode selection with --shard: select first (convert with the selection), then shard its output",
            ));
        }
        Ok(Some(selection.resolve(source)?))
    }
}

/// Feature edits, shared by `convert` and `prune`: features left out or renamed on the way.
#[derive(Args, Clone, Debug, Default)]
#[command(next_help_heading = "Feature edits (within one format)")]
pub struct FeatureEditArgs {
    /// Leave this feature out (its key as `info` lists it); repeatable
    #[arg(long, value_name = "KEY")]
    pub drop_feature: Vec<String>,
    /// Write feature OLD (as `info` lists it) as NEW (in the format's own naming: robomimic
    /// obs/front_image, LeRobot observation.images.front, RLDS observation/front); repeatable
    #[arg(long, value_name = "OLD=NEW", value_parser = rename_pair)]
    pub rename_feature: Vec<(String, String)>,
}

fn rename_pair(text: &str) -> Result<(String, String), String> {
    match text.split_once('=') {
        Some((old, new)) if !old.trim().is_empty() && !new.trim().is_empty() => {
            Ok((old.trim().to_string(), new.trim().to_string()))
        }
        _ => Err(format!("{text:?}: expected OLD=NEW")),
    }
}

impl FeatureEditArgs {
    pub fn edits(&self) -> FeatureEdits {
        FeatureEdits { drop: self.drop_feature.clone(), rename: self.rename_feature.clone() }
    }

    /// The edits, checked against the input and the output driver's rules before anything is
    /// written: every key a feature of the input, the format's required features kept, new
    /// names valid and distinct. Within one format only.
    pub fn checked(
        &self,
        source: &dyn Source,
        input: &dyn Driver,
        output: &dyn Driver,
    ) -> Result<FeatureEdits, CliError> {
        let edits = self.edits();
        if edits.is_empty() {
            return Ok(edits);
        }
        if input.name() != output.name() {
            return Err(CliError::usage(format!(
                "--drop-feature / --rename-feature edit a dataset within its format ({} here, {} out): \
                 convert first, then edit",
                input.name(),
                output.name()
            )));
        }
        let info = source.info();
        let path = info.path.display();
        output.check_feature_edits(info, &edits).map_err(|e| CliError::new(format!("{path}: {e}")))?;
        let keys: Vec<&str> = info.features.iter().map(|f| f.key.as_str()).collect();
        for key in edits.drop.iter().chain(edits.rename.iter().map(|(old, _)| old)) {
            if !keys.contains(&key.as_str()) {
                return Err(CliError::new(format!("{path}: no feature {key} (it has: {})", keys.join(", "))));
            }
        }
        let mut seen = std::collections::HashSet::new();
        if let Some(twice) = edits.drop.iter().chain(edits.rename.iter().map(|(old, _)| old)).find(|k| !seen.insert(*k))
        {
            return Err(CliError::usage(format!("{twice}: edited twice (dropped and renamed, or renamed twice)")));
        }
        Ok(edits)
    }
}

fn parse_device(text: &str) -> Result<ComputeDevice, String> {
    match text {
        "cpu" => Ok(ComputeDevice::Cpu),
        "cuda" => Ok(ComputeDevice::Cuda(0)),
        _ => text
            .strip_prefix("cuda:")
            .and_then(|n| n.parse().ok())
            .map(ComputeDevice::Cuda)
            .ok_or_else(|| format!("{text:?}: expected cpu, cuda or cuda:N")),
    }
}

/// Where scores are computed from, shared by `score` and `prune`.
#[derive(Args, Clone, Debug)]
pub struct ScoringArgs {
    /// Progress-model probabilities per frame computed elsewhere (Parquet)
    #[arg(long, value_name = "FILE")]
    pub probs: Option<PathBuf>,
    /// Video embeddings per dedup chunk computed elsewhere (Parquet)
    #[arg(long, value_name = "FILE")]
    pub embeddings: Option<PathBuf>,
    /// A progress model trained before (a folder with model.safetensors and config.json)
    #[arg(long, value_name = "DIR", conflicts_with = "probs")]
    pub model: Option<PathBuf>,
    /// Train the built-in progress model on this dataset even if it carries subop scores
    #[arg(long, conflicts_with_all = ["probs", "model"])]
    pub train: bool,
    /// Save the model trained here (a folder), to score other datasets with --model
    #[arg(long, value_name = "DIR")]
    pub save_model: Option<PathBuf>,
    /// Training steps of the progress model
    #[arg(long, default_value_t = 6000)]
    pub train_steps: usize,
    /// Use the built-in chunk embedding (8 x 8 thumbnails of the chunk's 8 frames) even if
    /// the dataset carries dedup scores
    #[arg(long, conflicts_with = "embeddings")]
    pub builtin_embeddings: bool,
    /// The camera the built-in model and embedding watch (default: obs/agentview_image or the
    /// first camera)
    #[arg(long, value_name = "KEY")]
    pub camera: Option<String>,
    /// Frozen frame encoder for the progress model and the chunk embedding: dinov2-small,
    /// dinov2-base or dinov2-large (from the Hugging Face cache), a hub id, or a model folder
    /// with config.json and model.safetensors. Default: the built-in patch embedding
    #[arg(long, value_name = "NAME|DIR")]
    pub encoder: Option<String>,
    /// The robot state the progress model trained here watches beside the camera: auto (the
    /// end-effector position and gripper, or observation.state, when the dataset has them),
    /// none (the camera alone, as the reference), or comma-separated keys
    #[arg(long, value_name = "auto|none|KEYS", default_value = "auto")]
    pub progress_state: StateChoice,
    /// Frames are resized to this square before the frozen encoder
    #[arg(long, default_value_t = 224, requires = "encoder")]
    pub encoder_image_size: usize,
    /// The encoder's patch grid is average-pooled to N x N tokens for the progress model
    #[arg(long, default_value_t = 4, requires = "encoder", value_parser = clap::value_parser!(u16).range(1..=64))]
    pub encoder_pool: u16,
    /// Where the encoder and the progress model run: cpu, or cuda / cuda:N in a build with
    /// `--features cuda`
    #[arg(long, default_value = "cpu", value_parser = parse_device)]
    pub device: ComputeDevice,
    /// Which reference computation of the subop score to reproduce
    #[arg(long, value_enum, default_value = "reference")]
    pub score_variant: ScoreVariant,
    /// Discount per second
    #[arg(long, default_value_t = 0.5)]
    pub gamma: f64,
    /// Do not discount later scores back onto earlier frames (the reference OXE scorer's
    /// --no_discount): a stall then raises only the transitions whose 2 s windows cover it
    #[arg(long)]
    pub no_discount: bool,
    /// Give every frame its own window's lag: no averaging over covering windows and no
    /// discount (the reference OXE scorer's --no_assign)
    #[arg(long, alias = "no-assign")]
    pub no_aggregation: bool,
    /// Goal window in seconds
    #[arg(long, default_value_t = 2.0)]
    pub window_seconds: f64,
    /// Time-bin edges in seconds (comma separated, ascending from 0)
    #[arg(long, value_delimiter = ',', default_value = "0,0.5,1,2,5,10000")]
    pub bins: Vec<f64>,
    /// Dedup chunk length in seconds
    #[arg(long, default_value_t = 2.0)]
    pub chunk_seconds: f64,
    /// k of the spherical k-means (default: the square root of the number of chunks; the
    /// reference used 500 and 5000, clamped to the number of chunks)
    #[arg(long)]
    pub clusters: Option<usize>,
    /// Seed of training, k-means and the within-cluster order
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    /// Weight of the video embedding in the joint feature (the 7-DoF actions get the rest)
    #[arg(long, default_value_t = 0.8)]
    pub image_weight: f64,
    /// k-means of dedup trains on a seeded sample of at most this many chunks per cluster (as
    /// faiss), then assigns every chunk; with no more chunks than that it trains on all
    #[arg(long, default_value_t = 256, value_name = "N")]
    pub kmeans_points_per_centroid: usize,
    /// Chunk features the dedup step holds at once, in MB (the clusters are compared group by
    /// group within it); the result does not depend on it
    #[arg(long, default_value_t = 1024, value_name = "MB")]
    pub dedup_memory_mb: usize,
}

impl ScoringArgs {
    /// The settings these options and the dataset call for, with the scores the dataset
    /// stores (what is not computed comes from them).
    pub fn settings(&self, source: &dyn Source) -> Result<(ScoringSettings, DatasetScores), CliError> {
        let stored = scores::from_source(source)?;
        let stored_subop = stored.episodes.iter().any(|e| e.subop.is_some());
        let stored_dedup = stored.episodes.iter().any(|e| !e.dedup_chunks.is_empty());
        let progress = match (&self.probs, &self.model) {
            (Some(p), _) => Some(ProgressSource::Table(p.clone())),
            (None, Some(m)) => Some(ProgressSource::Model(m.clone())),
            // Asking for an encoder or for the model to be saved asks for a model to be trained.
            _ if self.train || self.save_model.is_some() || self.encoder.is_some() || !stored_subop => {
                Some(ProgressSource::Train { save: self.save_model.clone() })
            }
            _ => None,
        };
        let embeddings = match &self.embeddings {
            Some(e) => Some(EmbeddingSource::Table(e.clone())),
            None if self.builtin_embeddings => Some(EmbeddingSource::Thumbnails),
            None if self.encoder.is_some() => Some(EmbeddingSource::FrameEncoder),
            None if !stored_dedup => Some(EmbeddingSource::Thumbnails),
            None => None,
        };
        let settings = ScoringSettings {
            progress,
            embeddings,
            camera: self.camera.clone(),
            encoder: self.encoder.as_ref().map(|name| scoring::EncoderSettings {
                name: name.clone(),
                image_size: self.encoder_image_size,
                pool: self.encoder_pool as usize,
            }),
            state: self.progress_state.clone(),
            training: TrainSettings {
                steps: self.train_steps,
                seed: self.seed,
                device: self.device,
                ..Default::default()
            },
            subopt: SuboptSettings {
                variant: self.score_variant,
                gamma: self.gamma,
                window_seconds: self.window_seconds,
                bin_edges: if self.bins.is_empty() { REFERENCE_BIN_EDGES.to_vec() } else { self.bins.clone() },
                aggregate: !self.no_aggregation,
                discount: !self.no_discount,
            },
            chunk_seconds: self.chunk_seconds,
            clusters: self.clusters.unwrap_or(0),
            iterations: 100,
            seed: self.seed,
            image_weight: self.image_weight,
            kmeans_points_per_centroid: self.kmeans_points_per_centroid,
            dedup_memory_floats: self.dedup_memory_mb.max(1) << 18,
        };
        Ok((settings, stored))
    }

    /// Computes what the options and the dataset call for, and takes the rest from the
    /// dataset's stored scores. Returns the scores and the settings used.
    pub fn scores(&self, source: &dyn Source, quiet: bool) -> Result<(DatasetScores, ScoringSettings), CliError> {
        let (settings, stored) = self.settings(source)?;
        if settings.progress.is_none() && settings.embeddings.is_none() {
            return Ok((stored, settings));
        }
        let mut computed =
            with_scoring_bars(source, &settings, quiet, |report| scoring::score_dataset(source, &settings, report))?;
        computed.origin = take_stored(&mut computed, stored, &settings);
        Ok((computed, settings))
    }

    /// The episode-by-episode part of scoring on `view` (a shard), the rest taken from the
    /// dataset's stored scores: what `score --shard` writes as its partial result.
    pub fn mapped(&self, view: &dyn Source, quiet: bool) -> Result<(MappedScores, ScoringSettings), CliError> {
        let (settings, stored) = self.settings(view)?;
        let mut mapped =
            with_scoring_bars(view, &settings, quiet, |report| scoring::map_scores(view, &settings, report))?;
        mapped.scores.origin = mapped.origin.join("; ");
        let origin = take_stored(&mut mapped.scores, stored, &settings);
        mapped.origin = vec![origin];
        Ok((mapped, settings))
    }
}

/// Runs `work` with the progress bars of encoding and training.
fn with_scoring_bars<T>(
    source: &dyn Source,
    settings: &ScoringSettings,
    quiet: bool,
    work: impl FnOnce(&mut dyn FnMut(ScoringProgress)) -> Result<T, crate::error::Error>,
) -> Result<T, CliError> {
    let training = matches!(settings.progress, Some(ProgressSource::Train { .. }));
    let bar = progress::steps_bar(settings.training.steps, quiet || !training, "training the progress model");
    let encoding =
        progress::episodes_bar(source.episodes().len(), quiet || settings.encoder.is_none(), "encoding frames");
    let result = work(&mut |event| match event {
        ScoringProgress::Encoding { done, .. } => {
            encoding.set_position(done as u64);
        }
        ScoringProgress::Training { step, loss } => {
            encoding.finish_and_clear();
            bar.set_position(step as u64 + 1);
            bar.set_message(format!("loss {loss:.3}"));
        }
    });
    encoding.finish_and_clear();
    bar.finish_and_clear();
    Ok(result?)
}

/// What was not computed, from the stored scores; returns the origin saying so.
fn take_stored(computed: &mut DatasetScores, stored: DatasetScores, settings: &ScoringSettings) -> String {
    for (c, s) in computed.episodes.iter_mut().zip(stored.episodes) {
        if settings.progress.is_none() {
            c.subop = s.subop;
        }
        if settings.embeddings.is_none() {
            c.dedup_chunks = s.dedup_chunks;
        }
    }
    let mut origin = computed.origin.clone();
    if settings.progress.is_none() {
        origin = format!("{origin}; subop from the dataset");
    }
    if settings.embeddings.is_none() {
        origin = format!("{origin}; dedup from the dataset");
    }
    origin
}

/// How a command that writes one file reads its input format and reports.
#[derive(Args, Clone, Debug)]
pub struct FileOutputArgs {
    /// Format of the input when it cannot be told from the file
    #[arg(long)]
    pub from: Option<String>,
    /// Replace an existing output
    #[arg(long)]
    pub force: bool,
    /// Print one JSON summary instead of text
    #[arg(long)]
    pub json: bool,
    /// No progress bar, no summary
    #[arg(long, short)]
    pub quiet: bool,
    /// Skip what is corrupt and count it, instead of stopping at the first: RLDS episodes
    /// with a bad CRC or a malformed record, MCAP messages that do not match their schema
    #[arg(long, alias = "skip-bad-messages")]
    pub skip_corrupt: bool,
    #[command(flatten)]
    pub formats: OpenDriverArgs,
}

impl FileOutputArgs {
    /// Where a writing command writes, with these flags (JSON output silences the bar).
    pub fn destination<'a>(&self, target: &'a Path, verb: &'a str) -> crate::pipeline::Destination<'a> {
        crate::pipeline::Destination { target, force: self.force, quiet: self.quiet || self.json, verb }
    }

    /// Opens `path` with these reading flags.
    pub fn open(&self, path: &Path) -> Result<(&'static dyn Driver, Box<dyn Source>), CliError> {
        open_input(path, self.from.as_deref(), self.skip_corrupt, &self.formats)
    }
}

/// Scores from `--scores` if given (one table, or the shards' tables together), else from
/// inside the dataset; a clear message when there are none anywhere.
pub fn gather_scores(source: &dyn Source, sidecars: &[PathBuf]) -> Result<DatasetScores, CliError> {
    let found = match sidecars {
        [] => scores::from_source(source)?,
        paths => scores::from_sidecars(paths, source)?,
    };
    if !found.has_any() {
        let input = source.info().path.display();
        let tables = sidecars.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
        return Err(CliError::new(match sidecars {
            [_, ..] => format!("{tables}: the score table has no scores for any episode of {input}"),
            [] => format!(
                "{input}: no scores found. Give a sidecar table with --scores FILE.parquet \
                 (columns episode, frame and any of subop_score, dedup_max_sim, keep), or add the SCIZOR \
                 reference scores to the file (data/<demo>/subop_score, max_sim, max_sim_idx)"
            ),
        }));
    }
    Ok(found)
}

pub fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KB", "MB", "GB", "TB"];
    let mut value = bytes as f64;
    let mut unit = 0;
    while value >= 1000.0 && unit + 1 < UNITS.len() {
        value /= 1000.0;
        unit += 1;
    }
    if unit == 0 {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {}", UNITS[unit])
    }
}

pub fn print_json(value: &serde_json::Value) {
    println!("{}", serde_json::to_string_pretty(value).unwrap_or_default());
}
