//! The driver registry: the only place that lists formats, each with the options it declares
//! for itself. The CLI asks it to probe or name a driver and composes the drivers' options
//! from it; it never branches on a format itself. A new format is one line here.

use std::any::Any;
use std::path::Path;

use crate::error::Error;
use scizor_episode::{Driver, FormatOptions, Probe};
use scizor_lerobot::{LeRobotDriver, LeRobotWriteOptions};
use scizor_mcap::{McapDriver, McapOpenOptions};
use scizor_rlds::{RldsDriver, RldsWriteOptions};
use scizor_robomimic::RobomimicDriver;

/// A format: its driver and the options it declares for reading and for writing.
pub struct Registered {
    pub driver: &'static dyn Driver,
    pub open_options: Option<OptionSet>,
    pub write_options: Option<OptionSet>,
}

static REGISTRY: &[Registered] = &[
    Registered { driver: &RobomimicDriver, open_options: None, write_options: None },
    Registered { driver: &RldsDriver, open_options: None, write_options: Some(OptionSet::of::<RldsWriteOptions>()) },
    Registered {
        driver: &LeRobotDriver,
        open_options: None,
        write_options: Some(OptionSet::of::<LeRobotWriteOptions>()),
    },
    Registered { driver: &McapDriver, open_options: Some(OptionSet::of::<McapOpenOptions>()), write_options: None },
];

/// A driver's typed options as the CLI sees them: how to add their flags to a command and
/// how to read them back, without knowing their type.
#[derive(Clone, Copy)]
pub struct OptionSet {
    /// Adds the flags (under the driver's help heading).
    pub augment: fn(clap::Command) -> clap::Command,
    /// Reads the typed struct back from what was parsed.
    pub parse: fn(&clap::ArgMatches) -> Result<FormatOptions, clap::Error>,
}

impl OptionSet {
    pub const fn of<T: clap::Args + clap::FromArgMatches + Any + Send + Sync>() -> Self {
        OptionSet { augment: T::augment_args, parse: parse_typed::<T> }
    }

    /// Its flags: each argument's id and how a user types it (`--vcodec`).
    pub fn flags(&self) -> Vec<(String, String)> {
        (self.augment)(clap::Command::new("options"))
            .get_arguments()
            .map(|a| {
                let shown = a.get_long().map(|l| format!("--{l}")).unwrap_or_else(|| a.get_id().to_string());
                (a.get_id().to_string(), shown)
            })
            .collect()
    }
}

fn parse_typed<T: clap::FromArgMatches + Any + Send + Sync>(
    matches: &clap::ArgMatches,
) -> Result<FormatOptions, clap::Error> {
    Ok(FormatOptions::new(T::from_arg_matches(matches)?))
}

pub fn registered() -> &'static [Registered] {
    REGISTRY
}

pub fn drivers() -> impl Iterator<Item = &'static dyn Driver> {
    REGISTRY.iter().map(|r| r.driver)
}

pub fn names() -> Vec<&'static str> {
    drivers().map(|d| d.name()).collect()
}

pub fn by_name(name: &str) -> Result<&'static dyn Driver, Error> {
    drivers().find(|d| d.name() == name).ok_or_else(|| Error::UnknownFormat(name.to_string(), names().join(", ")))
}

/// The driver for an existing input: `--from` if given, else the best probe.
pub fn for_input(path: &Path, from: Option<&str>) -> Result<&'static dyn Driver, Error> {
    let driver = match from {
        Some(name) => by_name(name)?,
        None if !path.exists() => return Err(Error::Missing(path.display().to_string())),
        None => {
            best(path, Probe::Yes).ok_or_else(|| Error::Unrecognised(path.display().to_string(), names().join(", ")))?
        }
    };
    // What the supervisor names if native code dies from here on.
    crate::supervise::reading_input(path, driver.name());
    Ok(driver)
}

/// The driver for an output: `--to` if given, else what the name suggests, else the
/// input's own format.
pub fn for_output(path: &Path, to: Option<&str>, input: &'static dyn Driver) -> Result<&'static dyn Driver, Error> {
    if let Some(name) = to {
        return by_name(name);
    }
    Ok(best(path, Probe::Maybe).unwrap_or(input))
}

fn best(path: &Path, at_least: Probe) -> Option<&'static dyn Driver> {
    drivers().map(|d| (d.probe(path), d)).filter(|(p, _)| *p >= at_least).max_by_key(|(p, _)| *p).map(|(_, d)| d)
}
