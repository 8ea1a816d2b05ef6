//! `convert IN OUT`: every episode, whole. Within one format this is a lossless copy: the
//! same episode keys, values, dtypes, attributes, chunking and compression.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use scizor_episode::{Segment, SinkOptions};
use serde_json::json;

use super::common::{human_bytes, FeatureEditArgs, SelectArgs, ShardArgs, Summary, WriteArgs};
use super::{CliError, CliResult};
use crate::{pipeline, registry};

#[derive(clap::Args, Clone)]
#[command(
    after_help = "Examples:\n  scizor-convert convert demos.hdf5 copy.hdf5\n  scizor-convert convert demos.hdf5 copy.hdf5 --to robomimic --json\n  scizor-convert convert big/ part-03/ --shard 3/16   # then `merge` the parts\n  scizor-convert convert demos.hdf5 valid.hdf5 --filter-key valid\n  scizor-convert convert lerobot_ds/ subset/ --episodes 0-9 --exclude-episodes 4 --min-length 2s\n  scizor-convert convert bridge/1.0.0 pick/ --task \"pick up\"\n  scizor-convert convert demos.hdf5 lean.hdf5 --drop-feature obs/robot0_eye_in_hand_image\n  scizor-convert convert lerobot_ds/ out/ --rename-feature observation/cam_high=observation.images.front"
)]
pub struct Args {
    /// Dataset to read
    pub(super) input: PathBuf,
    /// Where to write (never the input; an existing output needs --force)
    pub(super) output: PathBuf,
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

/// Converts `args.input` into `args.output` and reports; printing is the caller's.
pub(super) fn execute(args: &Args) -> Result<Summary, CliError> {
    let started = Instant::now();
    let (in_driver, source) = args.write.file.open(&args.input)?;
    let out_driver = registry::for_output(&args.output, args.write.to.as_deref(), in_driver)?;
    let owned = args.shard.range(source.as_ref());
    let chosen = args.select.resolve(source.as_ref(), &args.shard)?;
    let feature_edits = args.edit.checked(source.as_ref(), in_driver, out_driver)?;
    let selected = |i: usize| owned.contains(&i) && chosen.as_ref().is_none_or(|c| c[i]);
    let plan: Vec<Vec<Segment>> = source
        .episodes()
        .iter()
        .enumerate()
        .map(|(i, e)| if selected(i) { vec![Segment::whole(i, &e.key, e.len)] } else { vec![] })
        .collect();
    let episodes_selected = (0..source.episodes().len()).filter(|i| selected(*i)).count();
    let base = SinkOptions {
        keep_episode_keys: in_driver.name() == out_driver.name(),
        owned_episodes: args.shard.shard.map(|_| owned.clone()),
        feature_edits: feature_edits.clone(),
        ..Default::default()
    };
    let options = args.write.layout.sink_options(out_driver, base)?;
    let dest = args.write.file.destination(&args.output, "converting");
    let written = pipeline::write_plan(source.as_ref(), out_driver, &options, &plan, &dest)?;
    let elapsed = started.elapsed().as_secs_f64();
    let bytes_in = source.info().size_bytes;
    let json = json!({
        "input": args.input, "output": written.path,
        "from": in_driver.name(), "to": out_driver.name(),
        "episodes_in": owned.len(), "episodes_selected": episodes_selected, "episodes_out": written.report.episodes,
        "selection": args.select.selection(), "feature_edits": feature_edits,
        "shard": args.shard.shard.map(|s| s.to_string()),
        "episodes_skipped_corrupt": source.skipped().len(),
        "episodes_copied_whole": written.report.episodes_copied_whole,
        "steps": written.report.steps, "bytes_in": bytes_in, "bytes_out": written.bytes, "elapsed_s": elapsed,
    });
    let text = format!(
        "converted {} -> {} ({} -> {}): {} episodes, {} steps, {} -> {} in {elapsed:.2} s{}",
        args.input.display(),
        written.path.display(),
        in_driver.name(),
        out_driver.name(),
        written.report.episodes,
        written.report.steps,
        human_bytes(bytes_in),
        human_bytes(written.bytes),
        match source.skipped().len() {
            0 => String::new(),
            n => format!(" ({n} corrupt episodes skipped)"),
        },
    ) + &match chosen {
        Some(_) => format!(" ({episodes_selected} of {} episodes selected)", source.episodes().len()),
        None => String::new(),
    };
    Ok(Summary { json, text })
}
