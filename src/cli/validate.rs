//! `validate PATH`: the dataset's doctor. Every finding has a stable code, a severity, a
//! place and a hint (docs/validate.md); exit 1 on errors (on warnings too with `--strict`).
//! `--fix OUT` writes a repaired copy, never the input, and validates that copy.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use scizor_episode::{Driver, Finding, Severity};
use serde_json::json;

use super::common::{print_json, ReadArgs};
use super::{CliError, CliResult};
use crate::output::PendingOutput;
use crate::registry;

#[derive(clap::Args)]
#[command(after_help = "Examples:
  scizor-convert validate demos.hdf5
  scizor-convert validate ./lerobot_dataset --json
  scizor-convert validate recording.mcap --strict
  scizor-convert validate ./lerobot_dataset --fix ./lerobot_fixed

Exit status: 0 healthy or warnings only, 1 errors (or warnings with --strict), 2 usage.
Every code is listed in docs/validate.md.")]
pub struct Args {
    #[command(flatten)]
    input: ReadArgs,
    /// Treat warnings as errors for the exit status
    #[arg(long)]
    strict: bool,
    /// Write a repaired copy to OUT (totals, stats, indexes recomputed from the data; the
    /// input is never changed) and validate the copy
    #[arg(long, value_name = "OUT")]
    fix: Option<PathBuf>,
    /// Replace an existing OUT
    #[arg(long, requires = "fix")]
    force: bool,
}

/// Errors and warnings of a list of findings.
fn counts(findings: &[Finding]) -> (usize, usize) {
    let errors = findings.iter().filter(|f| f.severity == Severity::Error).count();
    (errors, findings.len() - errors)
}

pub fn run(args: Args) -> CliResult {
    let path = &args.input.path;
    let driver = registry::for_input(path, args.input.from.as_deref())?;
    let findings = driver.validate(path)?;
    let Some(out) = &args.fix else {
        report(path, driver, &findings, args.input.json, None);
        return Ok(status(&findings, args.strict));
    };
    let (fixed, after) = fix(driver, path, out, args.force, &findings)?;
    if args.input.json {
        let (errors, warnings) = counts(&after);
        print_json(&json!({
            "path": path,
            "format": driver.name(),
            "findings": findings,
            "fixed": {
                "output": if fixed.fixed.is_empty() { None } else { Some(out) },
                "repairs": fixed.fixed.iter().map(|(code, what)| json!({"code": code, "what": what})).collect::<Vec<_>>(),
                "errors": errors,
                "warnings": warnings,
                "findings": after,
            },
        }));
    } else {
        report(path, driver, &findings, false, Some(&fixed.fixed));
        if !fixed.fixed.is_empty() {
            println!();
            report(out, driver, &after, false, None);
        }
    }
    Ok(status(&after, args.strict))
}

fn status(findings: &[Finding], strict: bool) -> ExitCode {
    let (errors, warnings) = counts(findings);
    if errors > 0 || (strict && warnings > 0) {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

/// Writes the repaired copy beside OUT under a temporary name, renames it into place, and
/// validates it. With nothing to repair no copy is kept (it would only duplicate the input),
/// and the findings "after" are the input's.
fn fix(
    driver: &dyn Driver,
    path: &Path,
    out: &Path,
    force: bool,
    findings: &[Finding],
) -> Result<(scizor_episode::FixReport, Vec<Finding>), CliError> {
    let pending = PendingOutput::prepare(out, &[path], force)?;
    let fixed = driver.fix(path, pending.temp_path())?;
    if fixed.fixed.is_empty() {
        return Ok((fixed, findings.to_vec()));
    }
    let written = pending.commit()?;
    let after = driver.validate(&written)?;
    Ok((fixed, after))
}

fn report(path: &Path, driver: &dyn Driver, findings: &[Finding], json: bool, fixed: Option<&[(String, String)]>) {
    let (errors, warnings) = counts(findings);
    if json {
        print_json(&json!({
            "path": path,
            "format": driver.name(),
            "valid": errors == 0,
            "errors": errors,
            "warnings": warnings,
            "findings": findings,
        }));
        return;
    }
    if findings.is_empty() {
        println!("{}: healthy {} dataset, no findings", path.display(), driver.name());
    } else {
        println!("{}: {errors} error(s), {warnings} warning(s) in the {} dataset:", path.display(), driver.name());
        for f in findings {
            println!("  {f}");
            println!("      hint: {}", f.hint);
        }
    }
    if let Some(fixed) = fixed {
        if fixed.is_empty() {
            println!("nothing to repair losslessly: no output written");
        }
        for (code, what) in fixed {
            println!("  repaired {code}: {what}");
        }
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use super::*;

    /// The table docs/validate.md keeps of every code: one row per check.
    fn checks_table() -> String {
        let mut out = String::from("| code | severity | checks that | `--fix` |\n|---|---|---|---|\n");
        for driver in registry::drivers() {
            for check in driver.checks() {
                let fix = if check.fixable { "repairs" } else { "" };
                out.push_str(&format!("| {} | {} | {} | {fix} |\n", check.code, check.severity, check.title));
            }
        }
        out
    }

    #[test]
    fn codes_are_unique_and_prefixed_by_format() {
        let mut seen = BTreeSet::new();
        for driver in registry::drivers() {
            let prefix = match driver.name() {
                "robomimic" => "RM",
                "rlds" => "RL",
                "lerobot" => "LR",
                "mcap" => "MC",
                other => panic!("a new format {other}: give it a code prefix here and in docs/validate.md"),
            };
            assert!(!driver.checks().is_empty(), "{} declares no checks", driver.name());
            for check in driver.checks() {
                assert!(check.code.starts_with(prefix) && check.code.len() == 5, "{}: {}", driver.name(), check.code);
                assert!(seen.insert(check.code), "{} is used twice", check.code);
                assert!(!check.hint.is_empty() && !check.title.is_empty(), "{}", check.code);
            }
        }
    }

    #[test]
    fn docs_list_every_code_as_declared() {
        let docs = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/validate.md")).unwrap();
        let table = checks_table();
        let missing: Vec<&str> = table.lines().filter(|row| !docs.contains(row)).collect();
        assert!(missing.is_empty(), "docs/validate.md lacks or differs in {missing:#?}\nthe whole table:\n{table}");
    }
}
