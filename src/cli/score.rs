//! `score IN --out FILE`: scores for every transition as a sidecar Parquet table, with `keep`
//! decided at the given (or default) thresholds.
//!
//! Suboptimality comes from progress-model probabilities (a table, a saved model, or a model
//! trained on the dataset, on the built-in patch embedding or frozen DINOv2), redundancy from
//! chunk embeddings (a table, DINOv2 CLS tokens or the built-in thumbnails) plus the dataset's
//! own actions; what is not computed comes from
//! the scores the dataset already carries in the SCIZOR reference layout.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde_json::json;

use scizor_episode::Source;

use super::common::{print_json, FileOutputArgs, ScoringArgs, ShardArgs, ThresholdArgs};
use super::{CliError, CliResult};
use crate::curation::decision::{self, DecisionSettings, OutputMode};
use crate::curation::partial::{self, PartialHeader};
use crate::curation::plan::Chunking;
use crate::curation::scores;
use crate::curation::scoring::{self, ProgressSource, ScoringProgress};
use crate::output::PendingOutput;
use crate::shard::{EpisodeSubset, ShardSpec};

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
  scizor-convert score demos.hdf5 --out scores.parquet --probs probs.parquet --embeddings cosmos.parquet

Sharded (map, then reduce; docs/scale.md). Train once, score each shard, reduce:
  scizor-convert score big/ --train-only --save-model model/ --train-episodes 2000
  scizor-convert score big/ --model model/ --shard 3/16 --out parts/part-03.parquet
  scizor-convert score big/ --model model/ --reduce parts/ --out scores.parquet
The reduced sidecar equals the single run's (score big/ --model model/ --out scores.parquet).")]
pub struct Args {
    /// Dataset to score
    input: PathBuf,
    /// The sidecar table to write (Parquet); with --shard, the shard's partial result
    #[arg(long, value_name = "FILE", required_unless_present = "train_only")]
    out: Option<PathBuf>,
    #[command(flatten)]
    shard: ShardArgs,
    /// The reduce step of a sharded run: the shards' partial results (files, or folders of
    /// them), finished into the sidecar; give the options the shards were scored with
    #[arg(long, value_name = "PARTIAL", num_args = 1.., conflicts_with_all = ["shard", "train_only"])]
    reduce: Vec<PathBuf>,
    /// Only train the progress model and save it (--save-model), for `score --model` on the
    /// shards of a sharded run
    #[arg(long, requires = "save_model", conflicts_with = "shard")]
    train_only: bool,
    /// Train on a seeded sample of this many episodes (memory bounded by the sample)
    #[arg(long, value_name = "N", requires = "train_only")]
    train_episodes: Option<usize>,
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
    let quiet = args.output.quiet || args.output.json;
    if args.train_only {
        return train_only(&args, source.as_ref(), quiet);
    }
    let out = args.out.clone().expect("clap requires --out");
    if let Some(shard) = args.shard.shard {
        return map_shard(&args, source.as_ref(), shard, &out, quiet);
    }
    let (found, settings) = if args.reduce.is_empty() {
        args.scoring.scores(source.as_ref(), quiet)?
    } else {
        let (settings, _) = args.scoring.settings(source.as_ref())?;
        let gathered = partial::gather(&args.reduce, source.as_ref())?;
        (partial::reduce(gathered, source.as_ref(), &settings)?, settings)
    };
    let thresholds = args.thresholds.resolve();
    // The keep column is the decision prune makes from these scores at these thresholds.
    let decision_settings = DecisionSettings {
        thresholds: thresholds.clone(),
        chunking: Chunking::default(),
        mode: OutputMode::Cut,
        use_keep: true,
        rules: vec![],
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
    let pending = PendingOutput::prepare(&out, &[args.input.as_path()], args.output.force)?;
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
    } else if !args.output.quiet {
        println!("{}: {rows} rows ({kept} kept at these thresholds) from {}", path.display(), found.origin);
        if let Some(native) = native {
            println!("{}: the input with the scores in the reference layout", native.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `score --shard K/N`: the episode-by-episode part of scoring on the shard's episodes, as a
/// partial result for the reduce step.
fn map_shard(args: &Args, source: &dyn Source, shard: ShardSpec, out: &Path, quiet: bool) -> CliResult {
    let (settings, _) = args.scoring.settings(source)?;
    if matches!(settings.progress, Some(ProgressSource::Train { .. })) {
        return Err(CliError::usage(format!(
            "--shard {shard}: the progress model is trained once for the whole dataset, not per shard: \
             first `score {} --train-only --save-model DIR`, then `score --model DIR --shard {shard}` \
             (or give --probs)",
            args.input.display()
        )));
    }
    let n = source.episodes().len();
    let view = EpisodeSubset::range(source, shard.range(n));
    let (mapped, settings) = args.scoring.mapped(&view, quiet)?;
    let said = serde_json::to_value(&settings)?;
    let header = PartialHeader::new(shard, n, said, &mapped);
    let pending = PendingOutput::prepare(out, &[args.input.as_path()], args.output.force)?;
    partial::write_partial(pending.temp_path(), &view, &mapped, &header)?;
    let path = pending.commit()?;
    let rows: usize = view.episodes().iter().map(|e| e.len).sum();
    let chunks = mapped.chunks.as_ref().map_or(0, |c| c.chunks.len());
    if args.output.json {
        print_json(&json!({
            "output": path, "shard": shard.to_string(), "episodes": view.episodes().len(),
            "first_episode": header.first_episode, "end_episode": header.end_episode,
            "rows": rows, "dedup_chunks": chunks, "needs_reduce": header.needs_reduce(), "settings": &header.settings,
        }));
    } else if !args.output.quiet {
        println!(
            "{}: shard {shard}, episodes {}..{} of {n} ({rows} rows, {chunks} dedup chunks){}",
            path.display(),
            header.first_episode,
            header.end_episode,
            if header.needs_reduce() { "; finish with score --reduce" } else { "" }
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `score --train-only --save-model DIR`: the progress model for a sharded run, trained once.
fn train_only(args: &Args, source: &dyn Source, quiet: bool) -> CliResult {
    let dir = args.scoring.save_model.clone().expect("clap requires --save-model");
    let (settings, _) = args.scoring.settings(source)?;
    let sample = match args.train_episodes {
        Some(count) => EpisodeSubset::sample(source, count, settings.training.seed),
        None => EpisodeSubset::range(source, 0..source.episodes().len()),
    };
    let started = std::time::Instant::now();
    let bar = crate::progress::steps_bar(settings.training.steps, quiet, "training the progress model");
    let (model, _, camera) = scoring::train_progress_model(&sample, &settings, |event| {
        if let ScoringProgress::Training { step, loss } = event {
            bar.set_position(step as u64 + 1);
            bar.set_message(format!("loss {loss:.3}"));
        }
    })?;
    bar.finish_and_clear();
    model.save(&dir).map_err(|e| CliError::new(format!("{}: cannot save the model: {e}", dir.display())))?;
    let elapsed = started.elapsed().as_secs_f64();
    if args.output.json {
        print_json(&json!({
            "model": dir, "episodes_trained_on": sample.episodes().len(), "camera": camera,
            "steps": settings.training.steps, "elapsed_s": elapsed,
        }));
    } else if !args.output.quiet {
        println!(
            "{}: progress model trained on {} of {} episodes ({} steps, camera {camera}) in {elapsed:.1} s",
            dir.display(),
            sample.episodes().len(),
            source.episodes().len(),
            settings.training.steps
        );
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
