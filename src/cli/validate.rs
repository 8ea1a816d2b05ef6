//! `validate PATH`: the format's invariants; exit 1 with every violation listed.

use std::process::ExitCode;

use serde_json::json;

use super::common::{print_json, ReadArgs};
use super::CliResult;
use crate::registry;

#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  scizor-convert validate demos.hdf5\n  scizor-convert validate curated.hdf5 --json"
)]
pub struct Args {
    #[command(flatten)]
    input: ReadArgs,
}

pub fn run(args: Args) -> CliResult {
    let driver = registry::for_input(&args.input.path, args.input.from.as_deref())?;
    let violations = driver.validate(&args.input.path)?;
    if args.input.json {
        print_json(&json!({
            "path": args.input.path,
            "format": driver.name(),
            "valid": violations.is_empty(),
            "violations": violations,
        }));
    } else if violations.is_empty() {
        println!("{}: valid {} dataset", args.input.path.display(), driver.name());
    } else {
        println!("{}: {} violation(s) of the {} format:", args.input.path.display(), violations.len(), driver.name());
        for v in &violations {
            println!("  {v}");
        }
    }
    Ok(if violations.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
