//! The shared back half of every writing command: plan in, native output out, atomically.

use std::path::{Path, PathBuf};

use scizor_episode::{Driver, DriverError, Segment, SinkOptions, SinkReport, Source};

use crate::error::Error;
use crate::output::{size_on_disk, PendingOutput};
use crate::progress;

/// What a write produced.
#[derive(Debug)]
pub struct Written {
    pub report: SinkReport,
    /// Output episode keys, one per segment, in plan order.
    pub keys: Vec<String>,
    pub path: PathBuf,
    pub bytes: u64,
}

/// Where and how a command writes.
pub struct Destination<'a> {
    pub target: &'a Path,
    /// Replace an existing output.
    pub force: bool,
    /// No progress bar.
    pub quiet: bool,
    /// What the progress bar says is happening ("pruning").
    pub verb: &'a str,
}

/// Writes every segment of `plan` (one list per source episode, in source order) through
/// `driver`. The output appears only when everything succeeded.
pub fn write_plan(
    source: &dyn Source,
    driver: &dyn Driver,
    options: &SinkOptions,
    plan: &[Vec<Segment>],
    dest: &Destination,
) -> Result<Written, Error> {
    write_inputs(&[(source, plan)], driver, options, dest)
}

/// Writes every episode of each of `sources`, whole, one input after the other, through
/// `driver` into one output (`merge`); the sink is created with the first input.
pub fn merge_sources(
    sources: &[&dyn Source],
    driver: &dyn Driver,
    options: &SinkOptions,
    dest: &Destination,
) -> Result<Written, Error> {
    let plans: Vec<Vec<Vec<Segment>>> = sources
        .iter()
        .map(|s| s.episodes().iter().enumerate().map(|(i, e)| vec![Segment::whole(i, &e.key, e.len)]).collect())
        .collect();
    let inputs: Vec<(&dyn Source, &[Vec<Segment>])> =
        sources.iter().zip(&plans).map(|(s, p)| (*s, p.as_slice())).collect();
    write_inputs(&inputs, driver, options, dest)
}

/// The plans of one or more inputs through one sink, atomically.
fn write_inputs(
    inputs: &[(&dyn Source, &[Vec<Segment>])],
    driver: &dyn Driver,
    options: &SinkOptions,
    dest: &Destination,
) -> Result<Written, Error> {
    let (target, force, quiet, verb) = (dest.target, dest.force, dest.quiet, dest.verb);
    let Some((first, _)) = inputs.first() else { return Err(Error::NoInputs) };
    let paths: Vec<&Path> = inputs.iter().map(|(s, _)| s.info().path.as_path()).collect();
    let pending = PendingOutput::prepare(target, &paths, force)?;
    let temp_text = pending.temp_path().display().to_string();
    let target_text = target.display().to_string();
    let shown = |mut e: DriverError| {
        // Errors about the output name the target, not the temporary file behind it, and once.
        if let Ok(inside) = e.location.file.strip_prefix(pending.temp_path()) {
            if let Some(rest) = e.message.strip_prefix(&format!("{}: ", e.location.file.display())) {
                e.message = rest.to_string();
            }
            e.location.file = if inside.as_os_str().is_empty() { target.to_path_buf() } else { target.join(inside) };
        }
        e.message = e.message.replace(&temp_text, &target_text);
        e
    };
    let mut sink = driver.create(pending.temp_path(), *first, options).map_err(shown)?;
    let bar = progress::episodes_bar(inputs.iter().map(|(_, p)| p.len()).sum(), quiet, verb);
    let mut keys = Vec::new();
    for (n, (source, plan)) in inputs.iter().enumerate() {
        if n > 0 {
            sink.begin_source(*source).map_err(shown)?;
        }
        for segments in plan.iter() {
            if let Some(first) = segments.first() {
                let key = &source.episodes()[first.source_index].key;
                crate::supervise::reading_episode(key);
                let written =
                    crate::panic_boundary::catch(|| sink.write_episode(*source, segments)).map_err(|message| {
                        Error::Panicked {
                            input: source.info().path.display().to_string(),
                            episode: key.clone(),
                            message,
                        }
                    })?;
                keys.extend(written.map_err(shown)?);
                source.release_episode(first.source_index);
            }
            bar.inc(1);
        }
        sink.flush(*source).map_err(shown)?;
    }
    let report = sink.finish().map_err(shown)?;
    bar.finish_and_clear();
    let path = pending.commit()?;
    let bytes = size_on_disk(&path);
    Ok(Written { report, keys, path, bytes })
}
