//! `merge IN... --out OUT`: several datasets of one format, with the same features, as one,
//! each input's episodes whole and in order, copied as stored bytes (no re-encoding). The
//! outputs of a sharded run's shards, merged in shard order, are the single run's output; it
//! is also how datasets recorded on different days become one.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use scizor_episode::{DatasetInfo, Driver, SinkOptions, Source};
use serde_json::json;

use super::common::{human_bytes, FileOutputArgs, Summary};
use super::{CliError, CliResult};
use crate::pipeline;

#[derive(clap::Args, Clone)]
#[command(after_help = "\
Episode keys are kept when no two inputs share one; else they are numbered afresh in input order
(robomimic demo_0, demo_1, ...), as a single run over all of them would name them (--renumber
always does). Per format: robomimic demos are copied with H5Ocopy and the filter keys in /mask
merged; LeRobot episode and frame indices, tasks, stats and info.json are recomputed and the MP4
files reused, not decoded; RLDS episodes are copied as stored records with features.json and
the split lengths rewritten. Inputs whose features differ are refused, naming the first
difference.

Examples:
  scizor-convert merge monday.hdf5 tuesday.hdf5 --out week.hdf5
  scizor-convert merge parts/part-00 parts/part-01 parts/part-02 --out curated   # shards in order
  scizor-convert merge a_lerobot/ b_lerobot/ --out both/ --json")]
pub struct Args {
    /// Datasets to merge, in order (all of one format)
    #[arg(required = true, num_args = 1..)]
    inputs: Vec<PathBuf>,
    /// Where to write the merged dataset (never an input; an existing output needs --force)
    #[arg(long, value_name = "OUT")]
    out: PathBuf,
    /// Number the output episodes afresh even when the inputs' keys are all distinct
    #[arg(long)]
    renumber: bool,
    #[command(flatten)]
    file: FileOutputArgs,
}

pub fn run(args: Args) -> CliResult {
    execute(&args)?.print(&args.file);
    Ok(ExitCode::SUCCESS)
}

/// What differs between two inputs' features, the first difference only.
pub fn first_difference(a: &DatasetInfo, b: &DatasetInfo) -> Option<String> {
    if a.fps != b.fps {
        return Some(format!("fps {:?} against {:?}", a.fps, b.fps));
    }
    for f in &a.features {
        let Some(g) = b.features.iter().find(|g| g.key == f.key) else {
            return Some(format!("feature {} is missing", f.key));
        };
        if f.kind != g.kind || f.dtype != g.dtype || f.step_shape != g.step_shape {
            return Some(format!(
                "feature {}: {:?} {:?} {:?} against {:?} {:?} {:?}",
                f.key, f.kind, f.dtype, f.step_shape, g.kind, g.dtype, g.step_shape
            ));
        }
    }
    b.features
        .iter()
        .find(|g| !a.features.iter().any(|f| f.key == g.key))
        .map(|g| format!("feature {} is extra", g.key))
}

pub(super) fn execute(args: &Args) -> Result<Summary, CliError> {
    let started = Instant::now();
    let mut opened: Vec<(&'static dyn Driver, Box<dyn Source>)> = Vec::new();
    for input in &args.inputs {
        opened.push(args.file.open(input)?);
    }
    let (driver, first) = (opened[0].0, &opened[0].1);
    for ((d, source), input) in opened.iter().zip(&args.inputs).skip(1) {
        if d.name() != driver.name() {
            return Err(CliError::new(format!(
                "{}: a {} dataset, but {} is {}; merge takes inputs of one format (convert first)",
                input.display(),
                d.name(),
                args.inputs[0].display(),
                driver.name()
            )));
        }
        if let Some(diff) = first_difference(first.info(), source.info()) {
            return Err(CliError::new(format!(
                "{}: its features differ from those of {}: {diff}",
                input.display(),
                args.inputs[0].display()
            )));
        }
    }
    let mut keys = std::collections::HashSet::new();
    let distinct = opened.iter().flat_map(|(_, s)| s.episodes()).all(|e| keys.insert(e.key.clone()));
    let options = SinkOptions {
        keep_episode_keys: distinct && !args.renumber,
        merged_inputs: opened.len(),
        keep_source_version: true,
        ..Default::default()
    };
    let sources: Vec<&dyn Source> = opened.iter().map(|(_, s)| s.as_ref()).collect();
    let dest = args.file.destination(&args.out, "merging");
    let written = pipeline::merge_sources(&sources, driver, &options, &dest)?;
    let elapsed = started.elapsed().as_secs_f64();
    let episodes_in: usize = sources.iter().map(|s| s.episodes().len()).sum();
    let bytes_in: u64 = sources.iter().map(|s| s.info().size_bytes).sum();
    let json = json!({
        "inputs": args.inputs, "output": written.path, "format": driver.name(),
        "episodes_in": episodes_in, "episodes_out": written.report.episodes,
        "episodes_copied_whole": written.report.episodes_copied_whole,
        "steps": written.report.steps, "keys_kept": options.keep_episode_keys,
        "bytes_in": bytes_in, "bytes_out": written.bytes, "elapsed_s": elapsed,
    });
    let text = format!(
        "merged {} {} datasets -> {}: {} episodes ({}), {} steps, {} -> {} in {elapsed:.2} s",
        args.inputs.len(),
        driver.name(),
        written.path.display(),
        written.report.episodes,
        if options.keep_episode_keys { "keys kept" } else { "numbered afresh" },
        written.report.steps,
        human_bytes(bytes_in),
        human_bytes(written.bytes),
    );
    Ok(Summary { json, text })
}
