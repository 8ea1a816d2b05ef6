//! `validate PATH`: the format's invariants; exit 1 with every violation listed.

use std::path::PathBuf;
use std::process::ExitCode;

use serde_json::json;

use super::common::print_json;
use super::CliResult;
use crate::registry;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  scizor-convert validate demos.hdf5\n  scizor-convert validate curated.hdf5 --json")]
pub struct Args {
    /// Dataset to check
    path: PathBuf,
    /// Format of the input when it cannot be told from the file
    #[arg(long)]
    from: Option<String>,
    /// Print one JSON object
    #[arg(long)]
    json: bool,
}

pub fn run(args: Args) -> CliResult {
    let driver = registry::for_input(&args.path, args.from.as_deref())?;
    let violations = driver.validate(&args.path)?;
    if args.json {
        print_json(&json!({
            "path": args.path,
            "format": driver.name(),
            "valid": violations.is_empty(),
            "violations": violations,
        }));
    } else if violations.is_empty() {
        println!("{}: valid {} dataset", args.path.display(), driver.name());
    } else {
        println!("{}: {} violation(s) of the {} format:", args.path.display(), violations.len(), driver.name());
        for v in &violations {
            println!("  {v}");
        }
    }
    Ok(if violations.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
