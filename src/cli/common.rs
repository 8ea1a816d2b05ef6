//! What several subcommands share: opening inputs, threshold and chunking options, the
//! gathering of scores, and output formatting.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use scizor_episode::{Driver, Source};

use super::CliError;
use crate::curation::plan::Chunking;
use crate::curation::scores::{self, DatasetScores};
use crate::curation::thresholds::{Preset, Rule, Thresholds};
use crate::registry;

pub fn open_input(path: &Path, from: Option<&str>) -> Result<(&'static dyn Driver, Box<dyn Source>), CliError> {
    let driver = registry::for_input(path, from)?;
    let source = driver.open(path)?;
    Ok((driver, source))
}

/// How a writing command reads its input format, writes and reports.
#[derive(Args, Clone, Debug)]
pub struct WriteArgs {
    /// Format of the input when it cannot be told from the file
    #[arg(long)]
    pub from: Option<String>,
    /// Format to write (default: from the output name, else the input's format)
    #[arg(long)]
    pub to: Option<String>,
    /// Replace an existing output
    #[arg(long)]
    pub force: bool,
    /// Print one JSON summary instead of text
    #[arg(long)]
    pub json: bool,
    /// No progress bar, no summary
    #[arg(long, short)]
    pub quiet: bool,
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

/// Scores from `--scores` if given, else from inside the dataset; a clear message when
/// there are none anywhere.
pub fn gather_scores(source: &dyn Source, sidecar: Option<&PathBuf>) -> Result<DatasetScores, CliError> {
    let found = match sidecar {
        Some(path) => scores::from_sidecar(path, source)?,
        None => scores::from_source(source)?,
    };
    if !found.has_any() {
        let input = source.info().path.display();
        return Err(CliError(match sidecar {
            Some(path) => format!("{}: the score table has no scores for any episode of {input}", path.display()),
            None => format!(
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
