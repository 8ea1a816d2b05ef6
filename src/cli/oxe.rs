//! `oxe ROOT OUT`: an Open-X-Embodiment subset, chosen by mixture name or by list from a
//! local OXE root (`ROOT/<dataset>/<version>/`), optionally curated, written as a data_dir
//! that Octo's and OpenVLA's loaders take unchanged, with the mixture weights beside it.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use rayon::prelude::*;
use scizor_rlds::oxe;
use serde_json::{json, Value};

use super::common::{
    print_json, ChunkingArgs, FileOutputArgs, OutputLayoutArgs, RuleArgs, ScoringArgs, Summary, ThresholdArgs,
    WriteArgs,
};
use super::{convert, prune, CliError, CliResult};
use crate::output::PendingOutput;

/// The file beside the datasets that names them with their weights.
pub const MIXTURE_FILE: &str = "scizor_mixture.json";

#[derive(clap::Args)]
#[command(after_help = "\
The output is a data_dir: OUT/<dataset>/<version>/ for every dataset found, and OUT/scizor_mixture.json
with the mixture's weights for the datasets written. In Octo:
  weights = json.load(open(f\"{OUT}/scizor_mixture.json\"))[\"weights\"]
  make_oxe_dataset_kwargs_and_weights(weights, data_dir=OUT, ...)
Datasets missing from ROOT are reported, not fatal. With --curate each dataset is pruned as `prune`
does (scores from --scores-dir/<dataset>.parquet when present, else computed), each with its own
thresholds; --preset oxe gives SCIZOR's OXE settings (11.9% suboptimal, 4.5% duplicate chunks).

Examples:
  scizor-convert oxe /data/oxe subset --mixture oxe_magic_soup
  scizor-convert oxe /data/oxe subset --datasets bridge_dataset,fractal20220817_data --curate --preset oxe
  scizor-convert oxe /data/oxe curated --mixture rtx --curate --scores-dir scores/ --json")]
pub struct Args {
    /// Local OXE root holding <dataset>/<version>/ folders
    root: PathBuf,
    /// Output data_dir (never inside ROOT's datasets; an existing one needs --force)
    output: PathBuf,
    /// A named mixture: oxe_magic_soup (magic_soup), rtx (rt-x), rt1 (rt-1), bridge, rtx_franka, oxe_flex_act_soup
    #[arg(long, conflicts_with = "datasets", required_unless_present = "datasets")]
    mixture: Option<String>,
    /// Datasets by name, comma-separated (each weight 1.0)
    #[arg(long, value_delimiter = ',')]
    datasets: Vec<String>,
    /// Prune each dataset (suboptimal and redundant transitions) instead of copying it
    #[arg(long)]
    curate: bool,
    /// Folder of sidecar score tables named <dataset>.parquet (with --curate)
    #[arg(long, value_name = "DIR")]
    scores_dir: Option<PathBuf>,
    /// Datasets processed at once (default: one per core)
    #[arg(long)]
    jobs: Option<usize>,
    #[command(flatten)]
    scoring: ScoringArgs,
    #[command(flatten)]
    thresholds: ThresholdArgs,
    #[command(flatten)]
    chunking: ChunkingArgs,
    /// Rules applied with --curate, to each dataset as prune applies them
    #[command(flatten)]
    rules: RuleArgs,
    #[command(flatten)]
    file: FileOutputArgs,
    #[command(flatten)]
    layout: OutputLayoutArgs,
}

/// What became of one member of the mixture.
struct Outcome {
    name: String,
    weight: f64,
    result: Result<Summary, CliError>,
    missing: bool,
}

pub fn run(args: Args) -> CliResult {
    let started = Instant::now();
    if !args.curate && (!args.rules.settings().is_empty() || args.rules.no_scores) {
        return Err(CliError::usage("--trim-idle, --drop-static, --remove-frames and --no-scores need --curate"));
    }
    let (mixture_name, members) = match &args.mixture {
        Some(name) => {
            let mixture = oxe::mixture(name).ok_or_else(|| {
                CliError::new(format!("unknown mixture {name:?}; known: {}", oxe::mixture_names().join(", ")))
            })?;
            (mixture.name.clone(), mixture.weights)
        }
        None => ("custom".to_string(), args.datasets.iter().map(|d| (d.clone(), 1.0)).collect()),
    };
    if !args.root.is_dir() {
        return Err(CliError::new(format!(
            "{}: not a folder (the local OXE root holding <dataset>/<version>/)",
            args.root.display()
        )));
    }
    // The RLDS output options are checked once, before any dataset is read.
    let rlds = crate::registry::by_name("rlds")?;
    let layout = args.layout.sink_options(rlds, scizor_episode::SinkOptions::default())?;
    if layout.format.get::<scizor_rlds::RldsWriteOptions>().name.is_some() {
        return Err(CliError::usage("--name renames one dataset; an OXE subset keeps every dataset's name"));
    }
    let pending = PendingOutput::prepare(&args.output, &[args.root.as_path()], args.file.force)?;
    std::fs::create_dir_all(pending.temp_path())
        .map_err(|e| CliError::new(format!("{}: cannot create: {e}", pending.temp_path().display())))?;
    let stage_root = pending.temp_path().to_path_buf();
    let jobs = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)).max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| CliError::new(format!("cannot start {jobs} workers: {e}")))?;
    let bar = crate::progress::episodes_bar(members.len(), args.file.quiet || args.file.json, "datasets");
    let outcomes: Vec<Outcome> = pool.install(|| {
        members
            .par_iter()
            .map(|(name, weight)| {
                let outcome = process(&args, &stage_root, name, *weight);
                bar.inc(1);
                outcome
            })
            .collect()
    });
    bar.finish_and_clear();

    let written: Vec<&Outcome> = outcomes.iter().filter(|o| o.result.is_ok()).collect();
    let missing: Vec<&str> = outcomes.iter().filter(|o| o.missing).map(|o| o.name.as_str()).collect();
    let failed: Vec<(&str, String)> = outcomes
        .iter()
        .filter(|o| !o.missing)
        .filter_map(|o| o.result.as_ref().err().map(|e| (o.name.as_str(), e.message.clone())))
        .collect();
    if written.is_empty() {
        let why = outcomes
            .iter()
            .map(|o| format!("  {}: {}", o.name, o.result.as_ref().err().map(|e| e.message.as_str()).unwrap_or("")))
            .collect::<Vec<_>>();
        return Err(CliError::new(format!(
            "{}: no dataset of the subset could be written:\n{}",
            args.root.display(),
            why.join("\n")
        )));
    }
    let datasets: serde_json::Map<String, Value> = written
        .iter()
        .map(|o| (o.name.clone(), o.result.as_ref().map(|s| s.json.clone()).unwrap_or(Value::Null)))
        .collect();
    let mixture = json!({
        "mixture": mixture_name,
        "weights": written.iter().map(|o| json!([o.name, o.weight])).collect::<Vec<_>>(),
        "missing": missing,
        "failed": failed.iter().map(|(n, e)| json!({"dataset": n, "error": e})).collect::<Vec<_>>(),
        "curated": args.curate,
        "tool": format!("scizor-convert {}", env!("CARGO_PKG_VERSION")),
    });
    let mixture_path = stage_root.join(MIXTURE_FILE);
    std::fs::write(&mixture_path, serde_json::to_string_pretty(&mixture).expect("JSON serialises") + "\n")
        .map_err(|e| CliError::new(format!("{}: cannot write: {e}", mixture_path.display())))?;
    let output = pending.commit()?;

    let elapsed = started.elapsed().as_secs_f64();
    if args.file.json {
        print_json(&json!({
            "output": output, "mixture": mixture_name, "datasets": datasets, "missing": missing,
            "failed": mixture["failed"], "weights": mixture["weights"], "elapsed_s": elapsed,
        }));
    } else if !args.file.quiet {
        println!(
            "OXE subset {mixture_name} -> {} in {elapsed:.1} s: {} written, {} missing, {} failed",
            output.display(),
            written.len(),
            missing.len(),
            failed.len()
        );
        for o in &written {
            let j = &o.result.as_ref().expect("written").json;
            let steps = j.get("transitions_kept").or_else(|| j.get("steps")).cloned().unwrap_or(Value::Null);
            println!("  {:<48} weight {:<8} {} episodes, {} steps", o.name, o.weight, j["episodes_out"], steps);
        }
        for name in &missing {
            println!("  {name:<48} missing from {}", args.root.display());
        }
        for (name, error) in &failed {
            println!("  {name:<48} failed: {error}");
        }
    }
    Ok(if failed.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(2) })
}

/// Copies or prunes one dataset into `stage_root/<name>/<version>/`.
fn process(args: &Args, stage_root: &Path, name: &str, weight: f64) -> Outcome {
    let outcome = |result, missing| Outcome { name: name.to_string(), weight, result, missing };
    let folder = args.root.join(name);
    let input = match scizor_rlds::resolve_version_dir(&folder) {
        Ok(dir) => dir,
        Err(e) if !folder.exists() => {
            return outcome(Err(CliError::new(format!("{}: not in the OXE root ({e})", folder.display()))), true)
        }
        Err(e) => return outcome(Err(CliError::new(e.to_string())), false),
    };
    // Each dataset lands under its own staging root, then moves beside the others.
    let stage = stage_root.join(format!(".{name}.staging"));
    let file = FileOutputArgs { from: Some("rlds".into()), force: true, json: true, quiet: true, ..args.file.clone() };
    let write = WriteArgs { to: Some("rlds".into()), file, layout: args.layout.clone() };
    let result = if args.curate {
        let scores: Vec<_> = args
            .scores_dir
            .as_ref()
            .map(|d| d.join(format!("{name}.parquet")))
            .filter(|p| p.exists())
            .into_iter()
            .collect();
        let prune_args = prune::Args {
            input: input.clone(),
            output: stage.clone(),
            scores,
            scoring: args.scoring.clone(),
            thresholds: args.thresholds.clone(),
            chunking: args.chunking.clone(),
            rules: args.rules.clone(),
            mode: prune::Mode::Cut,
            plan_out: None,
            use_keep: false,
            shard: Default::default(),
            select: Default::default(),
            edit: Default::default(),
            write,
        };
        prune::execute(&prune_args)
    } else {
        convert::execute(&convert::Args {
            input: input.clone(),
            output: stage.clone(),
            shard: Default::default(),
            select: Default::default(),
            edit: Default::default(),
            write,
        })
    };
    let result = result.and_then(|summary| {
        std::fs::rename(stage.join(name), stage_root.join(name))
            .and_then(|_| std::fs::remove_dir_all(&stage))
            .map_err(|e| CliError::new(format!("{}: cannot move into place: {e}", stage.display())))?;
        Ok(summary)
    });
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&stage);
    }
    outcome(result, false)
}
