//! `prune IN OUT`: remove suboptimal and redundant transitions and write the rest in the
//! native format, with chunking before removal so every sample keeps its context.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::ValueEnum;
use scizor_episode::SinkOptions;
use serde_json::json;

use super::common::{
    gather_scores, human_bytes, ChunkingArgs, FeatureEditArgs, RuleArgs, ScoringArgs, SelectArgs, ShardArgs, Summary,
    ThresholdArgs, WriteArgs,
};
use super::{CliError, CliResult};
use crate::curation::decision::{self, DecisionSettings, OutputMode};
use crate::curation::scores::DatasetScores;
use crate::{pipeline, registry};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Write only the kept frames (and their context), one output episode per segment
    Cut,
    /// Keep every frame; write the removal mask and the scores into the output instead
    Mask,
}

#[derive(clap::Args, Clone)]
#[command(after_help = "\
Scores come from --scores (a Parquet table: episode, frame, any of subop_score, dedup_max_sim, keep),
or from the input itself (robomimic: data/<demo>/subop_score, max_sim, max_sim_idx); what the input
lacks is computed first, as `score` does (a progress model trained on the input, on the built-in
patch embedding or on --encoder dinov2-base, the chunk embedding, or --probs / --embeddings /
--model). Rules (--trim-idle, --drop-static, --remove-frames) remove frames for what they are;
with a rule nothing is computed: the rules combine with --scores or the input's stored scores
(--no-scores: the rules alone).

Examples:
  scizor-convert prune demos.hdf5 curated.hdf5
  scizor-convert prune demos.hdf5 curated.hdf5 --scores scores.parquet --preset paper
  scizor-convert prune demos.hdf5 curated.hdf5 --subop-remove 0.2 --dedup-threshold 0.99
  scizor-convert prune demos.hdf5 curated.hdf5 --chunking bc-transformer --plan-out plan.json
  scizor-convert prune demos.hdf5 annotated.hdf5 --mode mask --json
  scizor-convert prune lerobot_ds/ curated_ds/ --encoder dinov2-small
  scizor-convert prune demos.hdf5 trimmed.hdf5 --trim-idle --no-scores      # idle starts and ends only
  scizor-convert prune demos.hdf5 curated.hdf5 --trim-idle 1.0 --drop-static 2 --remove-frames bad.csv
  scizor-convert prune big/ out/part-03 --scores scores.parquet --shard 3/16   # then `merge`")]
pub struct Args {
    /// Dataset to prune
    pub(super) input: PathBuf,
    /// Where to write the pruned dataset (never the input; an existing output needs --force)
    pub(super) output: PathBuf,
    /// Sidecar score table (Parquet); default: the scores stored in the input. Given several
    /// times (or a folder), the shards' tables of one scoring run, thresholded together
    #[arg(long, value_name = "FILE|DIR")]
    pub(super) scores: Vec<PathBuf>,
    #[command(flatten)]
    pub(super) scoring: ScoringArgs,
    #[command(flatten)]
    pub(super) thresholds: ThresholdArgs,
    #[command(flatten)]
    pub(super) chunking: ChunkingArgs,
    #[command(flatten)]
    pub(super) rules: RuleArgs,
    /// cut: drop removed frames; mask: keep every frame and record the decision
    #[arg(long, value_enum, default_value = "cut")]
    pub(super) mode: Mode,
    /// Also write the plan (every output segment with its source range and sample mask) as JSON
    #[arg(long, value_name = "FILE")]
    pub(super) plan_out: Option<PathBuf>,
    /// Also apply a score table's `keep` column when the table has scores too (by default
    /// the decision is recomputed from the scores at these thresholds; a table with only
    /// `keep` is always applied)
    #[arg(long)]
    pub(super) use_keep: bool,
    #[command(flatten)]
    pub(super) shard: ShardArgs,
    #[command(flatten)]
    pub(super) select: SelectArgs,
    #[command(flatten)]
    pub(super) edit: FeatureEditArgs,
    #[command(flatten)]
    pub(super) write: WriteArgs,
}

pub fn run(args: Args) -> CliResult {
    execute(&args)?.print(&args.write.file);
    Ok(ExitCode::SUCCESS)
}

/// Prunes `args.input` into `args.output` and reports; printing is the caller's.
pub(super) fn execute(args: &Args) -> Result<Summary, CliError> {
    let started = Instant::now();
    let (in_driver, source) = args.write.file.open(&args.input)?;
    let out_driver = registry::for_output(&args.output, args.write.to.as_deref(), in_driver)?;
    // The output's options are checked before any scoring work.
    let layout = args.write.layout.sink_options(out_driver, SinkOptions::default())?;
    // The selection and the rules first: their errors (an episode that is not there, a range
    // outside an episode) come before any scoring work.
    let chosen = args.select.resolve(source.as_ref(), &args.shard)?;
    let feature_edits = args.edit.checked(source.as_ref(), in_driver, out_driver)?;
    let rules = args.rules.removal(source.as_ref())?;
    // A sidecar if given; else the dataset's own scores, with what it lacks computed (the
    // built-in progress model and embedding, unless tables or a saved model are named). With
    // rules nothing is computed: the stored scores combine with them, or none (--no-scores).
    let scores = if !args.scores.is_empty() {
        gather_scores(source.as_ref(), &args.scores)?
    } else if args.rules.no_scores {
        DatasetScores::none(source.as_ref(), "none (rules only)")
    } else if !rules.is_empty() {
        crate::curation::scores::from_source(source.as_ref())?
    } else if let Some(shard) = args.shard.shard {
        // A shard thresholds over every episode's scores, so it cannot compute them itself.
        let (settings, stored) = args.scoring.settings(source.as_ref())?;
        if settings.progress.is_some() || settings.embeddings.is_some() {
            return Err(CliError::usage(format!(
                "--shard {shard}: the input carries no scores for every episode; score the dataset first \
                 (sharded: score --shard, then score --reduce) and give the result with --scores"
            )));
        }
        stored
    } else {
        args.scoring.scores(source.as_ref(), args.write.file.quiet || args.write.file.json)?.0
    };
    let mut scores = scores;
    if let Some(chosen) = &chosen {
        // Thresholds are resolved over the selected episodes only.
        for (e, _) in scores.episodes.iter_mut().zip(chosen).filter(|(_, c)| !**c) {
            *e = Default::default();
        }
    }
    let thresholds = args.thresholds.resolve();
    let chunking = args.chunking.resolve();
    let mode = match args.mode {
        Mode::Cut => OutputMode::Cut,
        Mode::Mask => OutputMode::Mask,
    };
    let mut decided = decision::decide(
        &scores,
        source.episodes(),
        &DecisionSettings { thresholds: thresholds.clone(), chunking, mode, use_keep: args.use_keep, rules },
    );
    let owned = args.shard.range(source.as_ref());
    if args.shard.shard.is_some() {
        decided.restrict_to(owned.clone(), &scores);
    }
    if let Some(chosen) = &chosen {
        decided.keep_only(chosen, &scores);
    }
    let selected = |i: usize| owned.contains(&i) && chosen.as_ref().is_none_or(|c| c[i]);
    let (plan, counts, removal, keep_ignored) =
        (&decided.plan, &decided.counts, &decided.removal, decided.keep_column_ignored);

    let settings = json!({
        "tool": format!("scizor-convert {}", env!("CARGO_PKG_VERSION")),
        "command": "prune",
        "mode": args.mode,
        "scores": scores.origin,
        "thresholds": thresholds,
        "subop_threshold": removal.subop_threshold,
        "dedup_threshold": removal.dedup_threshold,
        "chunking": chunking,
        "rules": args.rules.settings(),
        "selection": args.select.selection(),
        "feature_edits": feature_edits,
    });
    let options = SinkOptions {
        keep_episode_keys: args.mode == Mode::Mask,
        record_provenance: args.mode == Mode::Cut,
        run_settings: Some(settings.to_string()),
        reference_scores: false,
        owned_episodes: args.shard.shard.map(|_| owned.clone()),
        feature_edits: feature_edits.clone(),
        ..layout
    };
    if decided.writes_nothing() && args.shard.shard.is_none() {
        return Err(CliError::new(format!(
            "{}: these thresholds and rules remove every transition; nothing to write",
            args.input.display()
        )));
    }
    let dest = args.write.file.destination(&args.output, "pruning");
    let written = pipeline::write_plan(source.as_ref(), out_driver, &options, plan, &dest)?;
    if let Some(path) = &args.plan_out {
        let segments: Vec<_> = plan
            .iter()
            .flatten()
            .zip(&written.keys)
            .map(|(s, key)| json!({
                "output": key, "source": s.source_key, "start": s.start, "end": s.end, "sample_mask": s.sample_mask(),
            }))
            .collect();
        let removed: Vec<_> = decided
            .removed_runs()
            .iter()
            .filter(|r| selected(r.episode))
            .map(|r| {
                json!({
                    "source": source.episodes()[r.episode].key, "start": r.start, "end": r.end,
                    "reasons": decision::reason_names(r.reasons), "context": r.context,
                })
            })
            .collect();
        let plan_json = json!({ "segments": segments, "removed": removed, "settings": settings });
        std::fs::write(path, serde_json::to_string(&plan_json)?)
            .map_err(|e| CliError::new(format!("{}: cannot write the plan: {e}", path.display())))?;
    }

    let elapsed = started.elapsed().as_secs_f64();
    let bytes_in = source.info().size_bytes;
    let summary = json!({
        "input": args.input, "output": written.path, "from": in_driver.name(), "to": out_driver.name(),
        "mode": args.mode,
        "transitions_in": counts.transitions_in, "transitions_kept": counts.transitions_kept,
        "removed_suboptimal": counts.removed_suboptimal, "removed_duplicate": counts.removed_duplicate,
        "removed_both": counts.removed_both, "removed_by_keep_mask": counts.removed_by_keep_mask,
        "removed_by_rule": counts.removed_by_rule, "rules": counts.rules,
        "context_frames": counts.context_frames, "frames_written": counts.frames_written,
        "episodes_in": owned.len(), "episodes_out": written.report.episodes,
        "episodes_selected": (0..source.episodes().len()).filter(|i| selected(*i)).count(),
        "episodes_scored": counts.episodes_scored,
        "shard": args.shard.shard.map(|s| s.to_string()),
        "episodes_copied_whole": written.report.episodes_copied_whole,
        "bytes_in": bytes_in, "bytes_out": written.bytes, "elapsed_s": elapsed,
        "subop_threshold": removal.subop_threshold, "dedup_threshold": removal.dedup_threshold,
        "scores": scores.origin, "keep_column_ignored": keep_ignored, "settings": settings,
    });
    let removed = counts.transitions_in - counts.transitions_kept;
    let thr = |v: Option<f64>| v.map(|t| format!("{t:.4}")).unwrap_or_else(|| "off".into());
    let text = [
        format!("pruned {} -> {} in {elapsed:.2} s", args.input.display(), written.path.display()),
        format!(
            "  scores       {}{}",
            scores.origin,
            if keep_ignored {
                " (its keep column ignored: decided here from the scores; --use-keep applies it)"
            } else {
                ""
            }
        ),
        format!(
            "  thresholds   mixed subop score > {}, dedup similarity > {} (alpha {})",
            thr(removal.subop_threshold),
            thr(removal.dedup_threshold),
            thresholds.alpha
        ),
        format!(
            "  transitions  {} in, {} kept, {removed} removed (suboptimal {}, duplicate {}, both {}, keep mask {})",
            counts.transitions_in,
            counts.transitions_kept,
            counts.removed_suboptimal,
            counts.removed_duplicate,
            counts.removed_both,
            counts.removed_by_keep_mask
        ),
        format!(
            "  rules        {}",
            if args.rules.settings().is_empty() {
                "none".to_string()
            } else {
                format!(
                    "trim idle {}, drop static {}, chosen ranges {} frames ({} removed by rules alone)",
                    counts.rules.trim_idle,
                    counts.rules.drop_static,
                    counts.rules.remove_frames,
                    counts.removed_by_rule
                )
            }
        ),
        format!(
            "  context      {} removed frames written as history/chunk context (H {}, K {})",
            counts.context_frames, chunking.history, chunking.horizon
        ),
        format!(
            "  episodes     {} in{}{}, {} out ({} copied whole)",
            owned.len(),
            chosen.as_ref().map(|c| format!(" ({} selected)", c.iter().filter(|v| **v).count())).unwrap_or_default(),
            args.shard
                .shard
                .map(|s| format!(" (shard {s} of {} episodes)", source.episodes().len()))
                .unwrap_or_default(),
            written.report.episodes,
            written.report.episodes_copied_whole
        ),
        format!("  bytes        {} in, {} out", human_bytes(bytes_in), human_bytes(written.bytes)),
    ]
    .join("\n");
    Ok(Summary { json: summary, text })
}
