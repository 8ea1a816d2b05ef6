//! `report IN --out FILE.html`: one self-contained HTML page showing what prune would remove
//! at these thresholds and why: settings and resolved thresholds, the deletion table, score
//! histograms, per-episode timelines and thumbnails of removed segments.

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::json;

use super::common::{
    gather_scores, human_bytes, print_json, ChunkingArgs, FileOutputArgs, RuleArgs, ShardArgs, ThresholdArgs,
};
use super::{CliError, CliResult};
use crate::curation::decision::{self, DecisionSettings, OutputMode};
use crate::curation::scores::DatasetScores;
use crate::output::PendingOutput;
use crate::report::{self, page, thumbs};

#[derive(clap::Args)]
#[command(after_help = "\
The decision is the one prune makes with the same options (cut mode): same scores, thresholds,
rules and chunking. The page needs nothing beside it: figures are inline SVG, thumbnails PNG data URIs.

Examples:
  scizor-convert report demos.hdf5 --out report.html
  scizor-convert report demos.hdf5 --scores scores.parquet --preset paper --out report.html
  scizor-convert report demos.hdf5 --subop-remove 0.2 --dedup-threshold 0.99 --out report.html
  scizor-convert report demos.hdf5 --chunking bc-transformer --thumbnails 24 --out report.html
  scizor-convert report demos.hdf5 --trim-idle --drop-static 2 --no-scores --out idle.html
  scizor-convert report demos.hdf5 --camera obs/robot0_eye_in_hand_image --out report.html --json")]
pub struct Args {
    /// Dataset to report on
    input: PathBuf,
    /// Where to write the report (one HTML file; an existing one needs --force)
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Sidecar score table (Parquet); default: the scores stored in the input. Given several
    /// times (or a folder), the shards' tables of one scoring run, thresholded together
    #[arg(long, value_name = "FILE|DIR")]
    scores: Vec<PathBuf>,
    #[command(flatten)]
    shard: ShardArgs,
    #[command(flatten)]
    thresholds: ThresholdArgs,
    #[command(flatten)]
    chunking: ChunkingArgs,
    #[command(flatten)]
    rules: RuleArgs,
    /// Also apply a score table's `keep` column when the table has scores too (as prune)
    #[arg(long)]
    use_keep: bool,
    /// How many removed segments to show as thumbnail strips (the first N in dataset order)
    #[arg(long, value_name = "N", default_value_t = 12)]
    thumbnails: usize,
    /// Camera (raw image feature) of the thumbnails; default: the dataset's first camera
    #[arg(long, value_name = "KEY")]
    camera: Option<String>,
    #[command(flatten)]
    output: FileOutputArgs,
}

pub fn run(args: Args) -> CliResult {
    let (_, source) = args.output.open(&args.input)?;
    // Check the target before any work, as the other writing commands do.
    let pending = PendingOutput::prepare(&args.out, &[args.input.as_path()], args.output.force)?;
    let rules = args.rules.removal(source.as_ref())?;
    let scores = if args.rules.no_scores && args.scores.is_empty() {
        DatasetScores::none(source.as_ref(), "none (rules only)")
    } else {
        gather_scores(source.as_ref(), &args.scores)?
    };
    let thresholds = args.thresholds.resolve();
    let chunking = args.chunking.resolve();
    // prune's decision, from the same entry point (cut mode).
    let settings = DecisionSettings {
        thresholds: thresholds.clone(),
        chunking,
        mode: OutputMode::Cut,
        use_keep: args.use_keep,
        rules,
    };
    let mut curation = decision::decide(&scores, source.episodes(), &settings);
    let owned = args.shard.range(source.as_ref());
    if args.shard.shard.is_some() {
        // The shard's episodes, at the thresholds of the whole dataset.
        curation.restrict_to(owned.clone(), &scores);
    }
    let keep_ignored = curation.keep_column_ignored;

    let camera = thumbs::pick_camera(source.as_ref(), args.camera.as_deref()).map_err(CliError::new)?;
    let runs: Vec<_> = curation.removed_runs().into_iter().filter(|r| owned.contains(&r.episode)).collect();
    let shown: Vec<_> = runs.iter().take(args.thumbnails).cloned().collect();
    let strips = match &camera {
        Some(key) => thumbs::strips(source.as_ref(), key, &shown)?,
        None => vec![],
    };
    let tool = format!("scizor-convert {}", env!("CARGO_PKG_VERSION"));
    let command = std::iter::once("scizor-convert".to_string())
        .chain(std::env::args().skip(1))
        .map(|a| if a.is_empty() || a.contains(char::is_whitespace) { format!("'{a}'") } else { a })
        .collect::<Vec<_>>()
        .join(" ");
    let ctx = page::Context {
        info: source.info(),
        episodes: source.episodes(),
        scores_origin: &scores.origin,
        keep_column_ignored: keep_ignored,
        preset: args.thresholds.preset,
        thresholds: &thresholds,
        chunking,
        command,
        tool: tool.clone(),
        camera: camera.as_deref(),
        strips: &strips,
        runs_total: runs.len(),
    };
    let html = page::render(&ctx, &curation);
    std::fs::write(pending.temp_path(), &html)
        .map_err(|e| CliError::new(format!("{}: cannot write the report: {e}", args.out.display())))?;
    let path = pending.commit()?;

    let k = &curation.counts;
    let timelines = curation.timeline_episodes(report::MAX_TIMELINES).len();
    let thumbnails: usize = strips.iter().map(|s| s.frames.len()).sum();
    if args.output.json {
        print_json(&json!({
            "input": args.input, "output": path, "bytes": html.len(),
            "transitions_in": k.transitions_in, "transitions_kept": k.transitions_kept,
            "removed_suboptimal": k.removed_suboptimal, "removed_duplicate": k.removed_duplicate,
            "removed_both": k.removed_both, "removed_by_keep_mask": k.removed_by_keep_mask,
            "removed_by_rule": k.removed_by_rule, "rules": k.rules,
            "context_frames": k.context_frames, "frames_written": k.frames_written,
            "episodes_in": k.episodes_in, "episodes_out": k.episodes_out, "episodes_scored": k.episodes_scored,
            "subop_threshold": curation.removal.subop_threshold,
            "dedup_threshold": curation.removal.dedup_threshold,
            "timelines": timelines, "removed_segments": runs.len(), "segments_shown": strips.len(),
            "thumbnails": thumbnails, "camera": camera,
            "scores": scores.origin, "keep_column_ignored": keep_ignored,
            "settings": { "tool": tool, "thresholds": thresholds, "chunking": chunking, "rules": args.rules.settings() },
        }));
    } else if !args.output.quiet {
        let thr =
            |name: &str, v: Option<f64>| v.map(|t| format!("{name} > {t:.4}")).unwrap_or_else(|| format!("{name} off"));
        println!(
            "report {} ({}): {} transitions, {} kept, {} removed, {} context; episodes {} -> {}; \
             thresholds {}, {}; {timelines} timelines, {} of {} removed segments shown",
            path.display(),
            human_bytes(html.len() as u64),
            k.transitions_in,
            k.transitions_kept,
            k.removed(),
            k.context_frames,
            k.episodes_in,
            k.episodes_out,
            thr("subop", curation.removal.subop_threshold),
            thr("dedup", curation.removal.dedup_threshold),
            strips.len(),
            runs.len()
        );
    }
    Ok(ExitCode::SUCCESS)
}
