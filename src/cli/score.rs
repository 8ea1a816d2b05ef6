//! `score IN --out FILE`: scores for every transition as a sidecar Parquet table, with `keep`
//! decided at the given (or default) thresholds.
//!
//! Suboptimality is computed from progress-model probabilities (`--probs`), redundancy from
//! chunk embeddings and the dataset's own actions (`--embeddings`); what is not computed comes
//! from the scores the dataset already carries in the SCIZOR reference layout. The built-in
//! progress model and frame encoder are not part of this version.

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::json;

use super::common::{gather_scores, open_input, print_json, ThresholdArgs};
use super::{CliError, CliResult};
use crate::curation::scoring::{self, ScoringSettings};
use crate::curation::subopt::{ScoreVariant, SuboptSettings, REFERENCE_BIN_EDGES};
use crate::curation::{plan, scores};
use crate::output::PendingOutput;

#[derive(clap::Args)]
#[command(after_help = "\
Tables computed elsewhere:
  --probs       episode (utf8), frame (int64), probs (list of 5 floats: the progress model's
                bin probabilities for frame i against frame min(i + W, L - 1))
  --embeddings  episode (utf8), start (int64, first frame of the chunk), embedding (list of floats)

Examples:
  scizor-convert score demos.hdf5 --out scores.parquet
  scizor-convert score demos.hdf5 --out scores.parquet --probs probs.parquet --embeddings cosmos.parquet
  scizor-convert score demos.hdf5 --out scores.parquet --probs probs.parquet --score-variant oxe-compat --json")]
pub struct Args {
    /// Dataset to score
    input: PathBuf,
    /// The sidecar table to write (Parquet)
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Progress-model probabilities per frame (Parquet), to compute suboptimality
    #[arg(long, value_name = "FILE")]
    probs: Option<PathBuf>,
    /// Video embeddings per dedup chunk (Parquet), to compute redundancy
    #[arg(long, value_name = "FILE")]
    embeddings: Option<PathBuf>,
    /// Which reference computation to reproduce
    #[arg(long, value_enum, default_value = "reference")]
    score_variant: ScoreVariant,
    /// Discount per second
    #[arg(long, default_value_t = 0.5)]
    gamma: f64,
    /// Goal window in seconds
    #[arg(long, default_value_t = 2.0)]
    window_seconds: f64,
    /// Time-bin edges in seconds (comma separated, ascending from 0)
    #[arg(long, value_delimiter = ',', default_value = "0,0.5,1,2,5,10000")]
    bins: Vec<f64>,
    /// Dedup chunk length in seconds
    #[arg(long, default_value_t = 2.0)]
    chunk_seconds: f64,
    /// k of the spherical k-means (clamped to the number of chunks)
    #[arg(long, default_value_t = 500)]
    clusters: usize,
    /// Seed of the k-means initialisation and of the within-cluster order
    #[arg(long, default_value_t = 42)]
    seed: u64,
    /// Weight of the video embedding in the joint feature (the 7-DoF actions get the rest)
    #[arg(long, default_value_t = 0.8)]
    image_weight: f64,
    /// Also write a copy of the input with the scores in the format's SCIZOR reference layout
    /// (robomimic: data/<demo>/subop_score, max_sim, max_sim_idx), for the reference trainers
    #[arg(long, value_name = "OUT")]
    write_native: Option<PathBuf>,
    #[command(flatten)]
    thresholds: ThresholdArgs,
    /// Format of the input when it cannot be told from the file
    #[arg(long)]
    from: Option<String>,
    /// Replace an existing output
    #[arg(long)]
    force: bool,
    /// Print one JSON summary
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult {
    let (driver, source) = open_input(&args.input, args.from.as_deref())?;
    let settings = ScoringSettings {
        probabilities: args.probs.clone(),
        embeddings: args.embeddings.clone(),
        subopt: SuboptSettings {
            variant: args.score_variant,
            gamma: args.gamma,
            window_seconds: args.window_seconds,
            bin_edges: if args.bins.is_empty() { REFERENCE_BIN_EDGES.to_vec() } else { args.bins.clone() },
        },
        chunk_seconds: args.chunk_seconds,
        clusters: args.clusters,
        iterations: 100,
        seed: args.seed,
        image_weight: args.image_weight,
    };
    let computing = args.probs.is_some() || args.embeddings.is_some();
    let found = if computing {
        let mut computed = scoring::score_dataset(source.as_ref(), &settings)?;
        // What was not computed comes from the dataset, when it has it.
        if let Ok(stored) = scores::from_source(source.as_ref()) {
            for (c, s) in computed.episodes.iter_mut().zip(stored.episodes) {
                if args.probs.is_none() {
                    c.subop = s.subop;
                }
                if args.embeddings.is_none() {
                    c.dedup_chunks = s.dedup_chunks;
                }
            }
        }
        computed
    } else {
        gather_scores(source.as_ref(), None).map_err(|CliError(m)| {
            CliError(format!(
                "{m}. Or compute them: --probs (progress-model probabilities) and --embeddings (chunk embeddings); \
                 the built-in progress model and encoder are not in this version yet"
            ))
        })?
    };
    let thresholds = args.thresholds.resolve();
    let lens: Vec<usize> = source.episodes().iter().map(|e| e.len).collect();
    let decisions = plan::decide(&found, &lens, &thresholds);
    let keep: Vec<Vec<bool>> = decisions.removed.iter().map(|r| r.iter().map(|v| *v == 0).collect()).collect();
    let meta = json!({
        "tool": format!("scizor-convert {}", env!("CARGO_PKG_VERSION")),
        "scores": found.origin,
        "scoring": if computing { json!(settings) } else { json!(null) },
        "thresholds": thresholds,
        "subop_threshold": decisions.subop_threshold,
        "dedup_threshold": decisions.dedup_threshold,
    });
    let pending = PendingOutput::prepare(&args.out, &[args.input.as_path()], args.force)?;
    scores::write_sidecar(
        pending.temp_path(), source.as_ref(), &found, Some(&keep),
        vec![("scizor.settings".into(), meta.to_string())],
    )?;
    let path = pending.commit()?;
    let native = match &args.write_native {
        Some(target) => Some(write_native(source.as_ref(), driver, &found, target, args.force)?),
        None => None,
    };
    let kept: usize = keep.iter().flatten().filter(|k| **k).count();
    let rows: usize = lens.iter().sum();
    if args.json {
        print_json(&json!({
            "output": path, "native_output": native, "rows": rows, "kept": kept,
            "episodes_scored": found.scored_episodes(), "settings": meta,
        }));
    } else {
        println!("{}: {rows} rows ({kept} kept at these thresholds) from {}", path.display(), found.origin);
        if let Some(native) = native {
            println!("{}: the input with the scores in the reference layout", native.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// A copy of the input, every episode whole, with the scores written in the format's
/// reference layout.
fn write_native(
    source: &dyn scizor_episode::Source,
    driver: &'static dyn scizor_episode::Driver,
    found: &scores::DatasetScores,
    target: &std::path::Path,
    force: bool,
) -> Result<PathBuf, CliError> {
    use scizor_episode::segment::SegmentScores;
    use scizor_episode::{FrameRole, Segment, SinkOptions};
    let plan: Vec<Vec<Segment>> = source
        .episodes()
        .iter()
        .zip(&found.episodes)
        .enumerate()
        .map(|(i, (e, s))| {
            vec![Segment {
                source_index: i,
                source_key: e.key.clone(),
                start: 0,
                end: e.len,
                roles: vec![FrameRole::Sample; e.len],
                source_len: e.len,
                scores: Some(SegmentScores {
                    subop: s.subop.clone(),
                    dedup_max_sim: None,
                    removal_reason: vec![],
                    dedup_chunks: s.dedup_chunks.clone(),
                }),
            }]
        })
        .collect();
    let options = SinkOptions { keep_episode_keys: true, reference_scores: true, ..Default::default() };
    let dest = crate::pipeline::Destination { target, force, quiet: true, verb: "writing" };
    Ok(crate::pipeline::write_plan(source, driver, &options, &plan, &dest)?.path)
}
