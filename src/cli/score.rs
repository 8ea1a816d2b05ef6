//! `score IN --out FILE`: the dataset's scores as a sidecar Parquet table, with `keep`
//! decided at the given (or default) thresholds.
//!
//! The built-in scorer (progress model and dedup embeddings) is not part of this version:
//! today `score` exports the scores a dataset already carries in the SCIZOR reference layout.

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::json;

use super::common::{gather_scores, open_input, print_json, ThresholdArgs};
use super::{CliError, CliResult};
use crate::curation::{plan, scores};
use crate::output::PendingOutput;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  scizor-convert score demos.hdf5 --out scores.parquet\n  scizor-convert score demos.hdf5 --out scores.parquet --preset paper --json")]
pub struct Args {
    /// Dataset to score
    input: PathBuf,
    /// The sidecar table to write (Parquet)
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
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
    let (_, source) = open_input(&args.input, args.from.as_deref())?;
    let found = gather_scores(source.as_ref(), None).map_err(|CliError(m)| {
        CliError(format!("{m}. The built-in scorer (progress model and dedup) is not in this version yet"))
    })?;
    let thresholds = args.thresholds.resolve();
    let lens: Vec<usize> = source.episodes().iter().map(|e| e.len).collect();
    let decisions = plan::decide(&found, &lens, &thresholds);
    let keep: Vec<Vec<bool>> = decisions.removed.iter().map(|r| r.iter().map(|v| *v == 0).collect()).collect();
    let settings = json!({
        "tool": format!("scizor-convert {}", env!("CARGO_PKG_VERSION")),
        "scores": found.origin,
        "thresholds": thresholds,
        "subop_threshold": decisions.subop_threshold,
        "dedup_threshold": decisions.dedup_threshold,
    });
    let pending = PendingOutput::prepare(&args.out, &[args.input.as_path()], args.force)?;
    scores::write_sidecar(
        pending.temp_path(), source.as_ref(), &found, Some(&keep),
        vec![("scizor.settings".into(), settings.to_string())],
    )?;
    let path = pending.commit()?;
    let kept: usize = keep.iter().flatten().filter(|k| **k).count();
    if args.json {
        print_json(&json!({ "output": path, "rows": lens.iter().sum::<usize>(), "kept": kept, "settings": settings }));
    } else {
        println!("{}: {} rows ({} kept at these thresholds) from {}", path.display(), lens.iter().sum::<usize>(), kept, found.origin);
    }
    Ok(ExitCode::SUCCESS)
}
