//! Every driver's own options, composed from the registry into the commands that read or
//! write: each driver's flags appear in `--help` under its format's heading, are parsed into
//! its typed struct, and reach only that driver. A flag of a format the command does not read
//! (or write) is a usage error naming the flag and the format, never silently dropped.

use clap::parser::ValueSource;
use scizor_episode::{Driver, FormatOptions};

use super::CliError;
use crate::registry::{self, OptionSet, Registered};

/// One driver's parsed options and the flags the user gave for it.
#[derive(Clone, Debug)]
struct Parsed {
    driver: &'static str,
    options: FormatOptions,
    given: Vec<String>,
}

/// The parsed options of every driver that declares some on one side (reading or writing).
#[derive(Clone, Debug, Default)]
struct Composed(Vec<Parsed>);

impl Composed {
    fn augment(cmd: clap::Command, side: fn(&Registered) -> Option<OptionSet>) -> clap::Command {
        let cmd = registry::registered().iter().filter_map(side).fold(cmd, |cmd, set| (set.augment)(cmd));
        // The drivers' headings end here: what the command declares next is under the default
        // heading again (no command's own options have a heading).
        cmd.next_help_heading(None::<&str>)
    }

    fn parse(matches: &clap::ArgMatches, side: fn(&Registered) -> Option<OptionSet>) -> Result<Self, clap::Error> {
        let mut parsed = Vec::new();
        for entry in registry::registered() {
            let Some(set) = side(entry) else { continue };
            let given = set
                .flags()
                .into_iter()
                .filter(|(id, _)| matches!(matches.value_source(id), Some(ValueSource::CommandLine)))
                .map(|(_, shown)| shown)
                .collect();
            parsed.push(Parsed { driver: entry.driver.name(), options: (set.parse)(matches)?, given });
        }
        Ok(Composed(parsed))
    }

    /// `driver`'s own options; a flag that belongs to another format is a usage error.
    fn for_driver(&self, driver: &dyn Driver, role: &str) -> Result<FormatOptions, CliError> {
        for other in self.0.iter().filter(|p| p.driver != driver.name()) {
            if let Some(flag) = other.given.first() {
                return Err(CliError::usage(format!(
                    "{flag} is an option of the {} {role} format, but the {role} is {}",
                    other.driver,
                    driver.name()
                )));
            }
        }
        Ok(self.0.iter().find(|p| p.driver == driver.name()).map(|p| p.options.clone()).unwrap_or_default())
    }
}

macro_rules! composed_args {
    ($(#[$doc:meta])* $name:ident, $side:expr, $role:literal) => {
        $(#[$doc])*
        #[derive(Clone, Debug, Default)]
        pub struct $name(Composed);

        impl $name {
            /// The options of the chosen driver; exit 2 (usage) if another format's were given.
            pub fn for_driver(&self, driver: &dyn Driver) -> Result<FormatOptions, CliError> {
                self.0.for_driver(driver, $role)
            }
        }

        impl clap::FromArgMatches for $name {
            fn from_arg_matches(matches: &clap::ArgMatches) -> Result<Self, clap::Error> {
                Composed::parse(matches, $side).map($name)
            }

            fn update_from_arg_matches(&mut self, matches: &clap::ArgMatches) -> Result<(), clap::Error> {
                *self = Self::from_arg_matches(matches)?;
                Ok(())
            }
        }

        impl clap::Args for $name {
            fn augment_args(cmd: clap::Command) -> clap::Command {
                Composed::augment(cmd, $side)
            }

            fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
                Composed::augment(cmd, $side)
            }
        }
    };
}

composed_args!(
    /// The input drivers' options (MCAP: the topic mapping).
    OpenDriverArgs,
    |r| r.open_options,
    "input"
);
composed_args!(
    /// The output drivers' options (RLDS: name, shards, image format, unified actions;
    /// LeRobot: version, codec, image storage).
    WriteDriverArgs,
    |r| r.write_options,
    "output"
);
