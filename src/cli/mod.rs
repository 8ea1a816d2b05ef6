//! The command line: one file per subcommand, each with its own arguments and `run`; shared
//! input, threshold and output handling in `common`.

mod common;
mod convert;
mod driver_options;
mod info;
mod merge;
mod oxe;
mod prune;
mod report;
mod score;
mod split;
mod validate;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

const EXAMPLES: &str = "\
Examples:
  scizor-convert info demos.hdf5
  scizor-convert validate demos.hdf5
  scizor-convert prune demos.hdf5 curated.hdf5                 # in-file SCIZOR scores, robomimic preset
  scizor-convert prune demos.hdf5 curated.hdf5 --scores scores.parquet --subop-remove 0.2
  scizor-convert prune demos.hdf5 curated.hdf5 --chunking bc-transformer --json
  scizor-convert prune demos.hdf5 annotated.hdf5 --mode mask
  scizor-convert convert demos.hdf5 copy.hdf5
  scizor-convert score demos.hdf5 --out scores.parquet
  scizor-convert convert demos.hdf5 rlds_out --to rlds --language \"lift the cube\"
  scizor-convert prune /data/oxe/bridge_dataset/1.0.0 curated --scores bridge.parquet --preset oxe
  scizor-convert oxe /data/oxe subset --mixture oxe_magic_soup --curate
  scizor-convert merge part-00.hdf5 part-01.hdf5 --out all.hdf5
  scizor-convert split demos.hdf5 split.hdf5 --val 0.1 --seed 0";

#[derive(Parser)]
#[command(
    name = "scizor-convert",
    version,
    about = "Convert and curate robot-learning datasets with SCIZOR scores",
    long_about = "Convert robot-learning datasets between their native formats without losing anything, \
                  and curate them: remove suboptimal and redundant transitions (SCIZOR) and write the \
                  result back in the native format, with chunking done before removal.",
    after_help = EXAMPLES
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Show episodes, steps, features, fps and sizes of a dataset
    Info(info::Args),
    /// Diagnose a dataset: every problem with a code, its place and a hint; --fix repairs a copy
    Validate(validate::Args),
    /// Convert a dataset (losslessly when the format stays the same)
    Convert(convert::Args),
    /// Remove suboptimal and redundant transitions, keeping each sample's context
    Prune(prune::Args),
    /// Write a dataset's scores to a sidecar Parquet table
    Score(score::Args),
    /// Split a dataset's episodes into train and validation, seeded, in the format's own way
    Split(split::Args),
    /// Write an HTML report of a curation: histograms, timelines, removed segments
    Report(report::Args),
    /// Merge datasets of one format into one (shard outputs in order, or recordings of several days)
    Merge(merge::Args),
    /// Build an Open-X-Embodiment subset (by mixture or list) from a local OXE root, optionally curated
    Oxe(oxe::Args),
}

/// An error for the user: one message and a non-zero exit, 2 for a usage error (a flag the
/// command cannot use here, as clap's own usage errors), 1 for the rest.
#[derive(Debug)]
pub struct CliError {
    pub message: String,
    pub usage: bool,
}

impl CliError {
    pub fn new(message: impl Into<String>) -> Self {
        CliError { message: message.into(), usage: false }
    }

    pub fn usage(message: impl Into<String>) -> Self {
        CliError { message: message.into(), usage: true }
    }
}

impl<E: std::error::Error> From<E> for CliError {
    fn from(e: E) -> Self {
        CliError::new(e.to_string())
    }
}

pub type CliResult = Result<ExitCode, CliError>;

/// The command line, run under the supervisor (`supervise`): a command that native code kills
/// still cleans up and reports, and a panic becomes an error (`panic_boundary`), exit 1.
pub fn main() -> ExitCode {
    crate::supervise::run(|| {
        crate::panic_boundary::install_hook();
        let cli = Cli::parse();
        crate::panic_boundary::catch(|| run(cli)).unwrap_or_else(|message| {
            eprintln!("error: {}", crate::supervise::panic_message(&message));
            ExitCode::FAILURE
        })
    })
}

fn run(cli: Cli) -> ExitCode {
    let result = match cli.command {
        Command::Info(args) => info::run(args),
        Command::Validate(args) => validate::run(args),
        Command::Convert(args) => convert::run(args),
        Command::Prune(args) => prune::run(args),
        Command::Score(args) => score::run(args),
        Command::Split(args) => split::run(args),
        Command::Report(args) => report::run(args),
        Command::Merge(args) => merge::run(args),
        Command::Oxe(args) => oxe::run(args),
    };
    match result {
        Ok(code) => code,
        Err(CliError { message, usage }) => {
            eprintln!("error: {message}");
            ExitCode::from(if usage { 2 } else { 1 })
        }
    }
}
