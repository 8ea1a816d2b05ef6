//! `split IN OUT --val F`: a seeded, episode-level train / validation split written in the
//! format's own way (robomimic `mask/train` and `mask/valid`, RLDS `train` and `val` splits,
//! LeRobot info.json `splits`), every episode otherwise copied as it is stored.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use scizor_episode::{Segment, SinkOptions, Source};
use serde_json::json;

use super::common::{human_bytes, Summary, WriteArgs};
use super::{CliError, CliResult};
use crate::curation::dedup::SplitMix64;
use crate::{pipeline, registry};

#[derive(clap::Args, Clone)]
#[command(after_help = "\
The validation episodes are round(F x episodes) (at least one, and at least one left for training),
drawn with --seed; --by-task draws that share from each task's episodes, so both splits keep the
task balance. The same input, F and seed give the same split.

Examples:
  scizor-convert split demos.hdf5 split.hdf5 --val 0.1                 # mask/train, mask/valid
  scizor-convert split lerobot_ds/ lerobot_split/ --val 0.2 --seed 3   # info.json splits
  scizor-convert split bridge/1.0.0 bridge_split/ --val 0.1 --by-task   # RLDS train / val")]
pub struct Args {
    /// Dataset to split
    input: PathBuf,
    /// Where to write the split dataset, in the input's format (never the input)
    output: PathBuf,
    /// Share of the episodes that goes to validation (0 < F < 1)
    #[arg(long, value_name = "F", value_parser = open_fraction)]
    val: f64,
    /// Seed of the draw
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Draw the validation share from each task's episodes (LeRobot tasks, RLDS instructions)
    #[arg(long)]
    by_task: bool,
    #[command(flatten)]
    write: WriteArgs,
}

fn open_fraction(text: &str) -> Result<f64, String> {
    let v: f64 = text.parse().map_err(|_| format!("{text:?} is not a number"))?;
    if v > 0.0 && v < 1.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not between 0 and 1 (exclusive)"))
    }
}

pub fn run(args: Args) -> CliResult {
    execute(&args)?.print(&args.write.file);
    Ok(ExitCode::SUCCESS)
}

/// Per episode: whether it goes to validation. `groups` are the episodes of each task (one
/// group without --by-task); each gives round(share x its size) episodes, drawn seeded.
pub fn draw_validation(groups: &[Vec<usize>], episodes: usize, share: f64, seed: u64) -> Vec<bool> {
    let mut validation = vec![false; episodes];
    let mut rng = SplitMix64::new(seed ^ 0x5317_7A11);
    for group in groups {
        let mut members = group.clone();
        let take = ((share * members.len() as f64).round() as usize).min(members.len());
        for i in 0..take {
            let j = i + rng.below(members.len() - i);
            members.swap(i, j);
        }
        members[..take].iter().for_each(|&e| validation[e] = true);
    }
    validation
}

fn task_groups(source: &dyn Source) -> Result<Vec<Vec<usize>>, CliError> {
    let mut by_task: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for i in 0..source.episodes().len() {
        let task = source.episode_tasks(i)?.into_iter().next().unwrap_or_default();
        by_task.entry(task).or_default().push(i);
    }
    if by_task.keys().all(String::is_empty) {
        return Err(CliError::new(format!(
            "{}: --by-task: the dataset stores no task or instruction",
            source.info().path.display()
        )));
    }
    Ok(by_task.into_values().collect())
}

pub(super) fn execute(args: &Args) -> Result<Summary, CliError> {
    let started = Instant::now();
    let (in_driver, source) = args.write.file.open(&args.input)?;
    let out_driver = registry::for_output(&args.output, args.write.to.as_deref(), in_driver)?;
    if out_driver.name() != in_driver.name() {
        return Err(CliError::usage(format!(
            "split writes the input's format ({}), not {}: convert first, then split",
            in_driver.name(),
            out_driver.name()
        )));
    }
    let n = source.episodes().len();
    if n < 2 {
        return Err(CliError::new(format!("{}: {n} episode(s): a split needs at least two", args.input.display())));
    }
    let groups = if args.by_task { task_groups(source.as_ref())? } else { vec![(0..n).collect()] };
    let mut validation = draw_validation(&groups, n, args.val, args.seed);
    // At least one episode on each side.
    let count = validation.iter().filter(|v| **v).count();
    if count == 0 {
        validation[SplitMix64::new(args.seed).below(n)] = true;
    } else if count == n {
        validation[SplitMix64::new(args.seed).below(n)] = false;
    }
    // Training episodes first, each side in the source's order: a LeRobot split is a range.
    let plan: Vec<Vec<Segment>> = (0..n)
        .filter(|i| !validation[*i])
        .chain((0..n).filter(|i| validation[*i]))
        .map(|i| vec![Segment::whole(i, &source.episodes()[i].key, source.episodes()[i].len)])
        .collect();
    let base = SinkOptions {
        keep_episode_keys: true,
        keep_source_version: true,
        validation: Some(validation.clone()),
        ..Default::default()
    };
    let options = args.write.layout.sink_options(out_driver, base)?;
    let dest = args.write.file.destination(&args.output, "splitting");
    let written = pipeline::write_plan(source.as_ref(), out_driver, &options, &plan, &dest)?;
    let elapsed = started.elapsed().as_secs_f64();
    let keys = |v: bool| -> Vec<&str> {
        (0..n).filter(|i| validation[*i] == v).map(|i| source.episodes()[i].key.as_str()).collect()
    };
    let (train, val) = (keys(false), keys(true));
    let json = json!({
        "input": args.input, "output": written.path, "format": out_driver.name(),
        "episodes": n, "train_episodes": train.len(), "val_episodes": val.len(),
        "val_share": args.val, "seed": args.seed, "by_task": args.by_task, "task_groups": groups.len(),
        "val_keys": val, "steps": written.report.steps,
        "bytes_in": source.info().size_bytes, "bytes_out": written.bytes, "elapsed_s": elapsed,
    });
    let text = format!(
        "split {} -> {} ({}): {} episodes, {} train, {} validation (seed {}{}), {} in {elapsed:.2} s",
        args.input.display(),
        written.path.display(),
        out_driver.name(),
        n,
        train.len(),
        val.len(),
        args.seed,
        if args.by_task { format!(", balanced over {} tasks", groups.len()) } else { String::new() },
        human_bytes(written.bytes),
    );
    Ok(Summary { json, text })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_draw_is_seeded_and_takes_the_share_of_each_group() {
        let a = draw_validation(&[(0..10).collect()], 10, 0.3, 7);
        assert_eq!(a, draw_validation(&[(0..10).collect()], 10, 0.3, 7));
        assert_eq!(a.iter().filter(|v| **v).count(), 3);
        assert_ne!(a, draw_validation(&[(0..10).collect()], 10, 0.3, 8));
        let groups = vec![vec![0, 1, 2, 3], vec![4, 5, 6, 7, 8, 9, 10, 11]];
        let b = draw_validation(&groups, 12, 0.25, 1);
        assert_eq!(b[..4].iter().filter(|v| **v).count(), 1);
        assert_eq!(b[4..].iter().filter(|v| **v).count(), 2);
    }
}
