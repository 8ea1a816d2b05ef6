//! `info PATH`: what a dataset holds, for humans or (`--json`) for scripts.

use std::process::ExitCode;

use scizor_episode::AttrValue;
use serde_json::json;

use super::common::{human_bytes, open_input, print_json, ReadArgs};
use super::CliResult;

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  scizor-convert info demos.hdf5\n  scizor-convert info demos.hdf5 --json | jq .steps")]
pub struct Args {
    #[command(flatten)]
    input: ReadArgs,
}

fn shorten(value: &AttrValue) -> String {
    let text = match value {
        AttrValue::Text(t) => t.replace('\n', " "),
        other => serde_json::to_string(other).unwrap_or_default(),
    };
    if text.chars().count() > 80 {
        format!("{}...", text.chars().take(77).collect::<String>())
    } else {
        text
    }
}

pub fn run(args: Args) -> CliResult {
    let (_, source) = open_input(&args.input.path, args.input.from.as_deref())?;
    let info = source.info();
    let lengths: Vec<usize> = source.episodes().iter().map(|e| e.len).collect();
    let steps: usize = lengths.iter().sum();
    if args.input.json {
        print_json(&json!({
            "path": info.path,
            "format": info.format,
            "name": info.name,
            "episodes": lengths.len(),
            "steps": steps,
            "fps": info.fps,
            "fps_source": info.fps_source,
            "size_bytes": info.size_bytes,
            "features": info.features,
            "subsets": info.subsets.iter().map(|(k, n)| (k.clone(), json!(n))).collect::<serde_json::Map<_, _>>(),
            "attributes": info.attributes.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
            "episode_keys": source.episodes().iter().map(|e| &e.key).collect::<Vec<_>>(),
            "episode_lengths": lengths,
        }));
        return Ok(ExitCode::SUCCESS);
    }
    let fps = info.fps.map(|f| format!("{f} Hz ({})", info.fps_source)).unwrap_or_else(|| "unknown fps".into());
    println!("{}: {}, {} episodes, {} steps, {}, {}", info.path.display(), info.format, lengths.len(), steps, fps, human_bytes(info.size_bytes));
    if let (Some(min), Some(max)) = (lengths.iter().min(), lengths.iter().max()) {
        println!("episode length: min {min}, mean {:.1}, max {max}", steps as f64 / lengths.len() as f64);
    }
    if !info.subsets.is_empty() {
        let subsets: Vec<String> = info.subsets.iter().map(|(k, n)| format!("{k} ({n})")).collect();
        println!("subsets: {}", subsets.join(", "));
    }
    println!("features (per step):");
    let width = info.features.iter().map(|f| f.key.len()).max().unwrap_or(0);
    for f in &info.features {
        let dtype = f.dtype.map(|d| d.to_string()).unwrap_or_else(|| "-".into());
        let storage = f.storage.as_deref().map(|s| format!("  {s}")).unwrap_or_default();
        println!("  {:width$}  {:8} {:?}{storage}", f.key, dtype, f.step_shape);
    }
    if !info.attributes.is_empty() {
        println!("attributes:");
        for (k, v) in &info.attributes {
            println!("  {k}: {}", shorten(v));
        }
    }
    Ok(ExitCode::SUCCESS)
}
