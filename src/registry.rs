//! The driver registry: the only place that lists formats. The CLI asks it to probe or
//! name a driver and never branches on a format itself; a new format is one line here.

use std::path::Path;

use scizor_episode::{Driver, Probe};
use scizor_lerobot::LeRobotDriver;
use scizor_mcap::McapDriver;
use scizor_rlds::RldsDriver;
use scizor_robomimic::RobomimicDriver;

static DRIVERS: &[&dyn Driver] = &[&RobomimicDriver, &RldsDriver, &LeRobotDriver, &McapDriver];

pub fn drivers() -> &'static [&'static dyn Driver] {
    DRIVERS
}

pub fn names() -> Vec<&'static str> {
    DRIVERS.iter().map(|d| d.name()).collect()
}

#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    #[error("unknown format {0:?}; known formats: {1}")]
    UnknownFormat(String, String),
    #[error("{0}: no such file or directory")]
    Missing(String),
    #[error("{0}: not a format scizor-convert reads (known formats: {1}); name one with --from")]
    Unrecognised(String, String),
    #[error("{0}: cannot tell the output format from the name; name one with --to ({1})")]
    UnknownOutput(String, String),
}

pub fn by_name(name: &str) -> Result<&'static dyn Driver, RegistryError> {
    DRIVERS
        .iter()
        .copied()
        .find(|d| d.name() == name)
        .ok_or_else(|| RegistryError::UnknownFormat(name.to_string(), names().join(", ")))
}

/// The driver for an existing input: `--from` if given, else the best probe.
pub fn for_input(path: &Path, from: Option<&str>) -> Result<&'static dyn Driver, RegistryError> {
    if let Some(name) = from {
        return by_name(name);
    }
    if !path.exists() {
        return Err(RegistryError::Missing(path.display().to_string()));
    }
    best(path, Probe::Yes).ok_or_else(|| RegistryError::Unrecognised(path.display().to_string(), names().join(", ")))
}

/// The driver for an output: `--to` if given, else what the name suggests, else the
/// input's own format.
pub fn for_output(
    path: &Path,
    to: Option<&str>,
    input: &'static dyn Driver,
) -> Result<&'static dyn Driver, RegistryError> {
    if let Some(name) = to {
        return by_name(name);
    }
    Ok(best(path, Probe::Maybe).unwrap_or(input))
}

fn best(path: &Path, at_least: Probe) -> Option<&'static dyn Driver> {
    DRIVERS
        .iter()
        .copied()
        .map(|d| (d.probe(path), d))
        .filter(|(p, _)| *p >= at_least)
        .max_by_key(|(p, _)| *p)
        .map(|(_, d)| d)
}
