//! `score IN --out FILE`: scores for every transition as a sidecar Parquet table, with `keep`
//! decided at the given (or default) thresholds.
//!
//! Suboptimality comes from progress-model probabilities (a table, a saved model, or a model
//! trained on the dataset, on the built-in patch embedding or frozen DINOv2), redundancy from
//! chunk embeddings (a table, DINOv2 CLS tokens or the built-in thumbnails) plus the dataset's
//! own actions; what is not computed comes from
//! the scores the dataset already carries in the SCIZOR reference layout.

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::json;

use super::common::{print_json, FileOutputArgs, ScoringArgs, ThresholdArgs};
use super::{CliError, CliResult};
use crate::curation::decision::{self, DecisionSettings, OutputMode};
use crate::curation::plan::Chunking;
use crate::curation::scores;
use crate::output::PendingOutput;

#[derive(clap::Args)]
#[command(after_help = "\
Where the scores come from, in order: --probs / --embeddings tables; --model (a model trained
before); the progress model trained on this dataset (--train, --encoder, --save-model, or when the
dataset carries no subop_score) and chunk embeddings from --encoder or built-in thumbnails
(--builtin-embeddings, or when it carries no max_sim); else the scores stored in the dataset.
--encoder dinov2-base reads facebook/dinov2-base from the Hugging Face cache (nothing is
downloaded); the default is the built-in patch embedding. A model trained here also watches the
robot's end-effector position and gripper (or observation.state) when the dataset has them;
--progress-state none watches the camera alone, as the reference. Scores follow the reference
robomimic scorer; --no-discount keeps a stall from raising the 2 s before it (sharper removal,
docs/benchmarks.md).

Tables computed elsewhere:
  --probs       episode (utf8), frame (int64), probs (list of 5 floats: the progress model's
                bin probabilities for frame i against frame min(i + W, L - 1))
  --embeddings  episode (utf8), start (int64, first frame of the chunk), embedding (list of floats)

Examples:
  scizor-convert score demos.hdf5 --out scores.parquet
  scizor-convert score demos.hdf5 --out scores.parquet --train --save-model model/
  scizor-convert score other.hdf5 --out other.parquet --model model/
  scizor-convert score demos.hdf5 --out sharp.parquet --model model/ --no-discount --alpha 0
  scizor-convert score demos.hdf5 --out scores.parquet --progress-state none
  scizor-convert score bridge/1.0.0 --out scores.parquet --encoder dinov2-base --save-model dino-model/
  scizor-convert score demos.hdf5 --out scores.parquet --probs probs.parquet --embeddings cosmos.parquet")]
pub struct Args {
    /// Dataset to score
    input: PathBuf,
    /// The sidecar table to write (Parquet)
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    #[command(flatten)]
    scoring: ScoringArgs,
    /// Also write a copy of the input with the scores in the format's SCIZOR reference layout
    /// (robomimic: data/<demo>/subop_score, max_sim, max_sim_idx; RLDS: OUT/<name>/scores.npy
    /// and traj_meta.pkl beside the copied dataset), for the reference trainers
    #[arg(long, value_name = "OUT")]
    write_native: Option<PathBuf>,
    #[command(flatten)]
    thresholds: ThresholdArgs,
    #[command(flatten)]
    output: FileOutputArgs,
}

pub fn run(args: Args) -> CliResult {
    let (driver, source) = args.output.open(&args.input)?;
    let (found, settings) = args.scoring.scores(source.as_ref(), args.output.quiet || args.output.json)?;
    let thresholds = args.thresholds.resolve();
    // The keep column is the decision prune makes from these scores at these thresholds.
    let decision_settings = DecisionSettings {
        thresholds: thresholds.clone(),
        chunking: Chunking::default(),
        mode: OutputMode::Cut,
        use_keep: true,
    };
    let decided = decision::decide(&found, source.episodes(), &decision_settings);
    let keep = decided.keep_mask();
    let meta = json!({
        "tool": format!("scizor-convert {}", env!("CARGO_PKG_VERSION")),
        "scores": found.origin,
        "scoring": settings,
        "thresholds": thresholds,
        "subop_threshold": decided.removal.subop_threshold,
        "dedup_threshold": decided.removal.dedup_threshold,
    });
    let pending = PendingOutput::prepare(&args.out, &[args.input.as_path()], args.output.force)?;
    scores::write_sidecar(
        pending.temp_path(),
        source.as_ref(),
        &found,
        Some(&keep),
        vec![("scizor.settings".into(), meta.to_string())],
    )?;
    let path = pending.commit()?;
    let native = match &args.write_native {
        Some(target) => Some(write_native(source.as_ref(), driver, &found, target, args.output.force)?),
        None => None,
    };
    let kept: usize = keep.iter().flatten().filter(|k| **k).count();
    let rows = decided.counts.transitions_in;
    if args.output.json {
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
    use scizor_episode::{Segment, SinkOptions};
    let plan: Vec<Vec<Segment>> = source
        .episodes()
        .iter()
        .zip(&found.episodes)
        .enumerate()
        .map(|(i, (e, s))| {
            vec![Segment {
                scores: Some(SegmentScores {
                    subop: s.subop.clone(),
                    dedup_max_sim: None,
                    removal_reason: vec![],
                    dedup_chunks: s.dedup_chunks.clone(),
                }),
                ..Segment::whole(i, &e.key, e.len)
            }]
        })
        .collect();
    let options = SinkOptions { keep_episode_keys: true, reference_scores: true, ..Default::default() };
    let dest = crate::pipeline::Destination { target, force, quiet: true, verb: "writing" };
    Ok(crate::pipeline::write_plan(source, driver, &options, &plan, &dest)?.path)
}
