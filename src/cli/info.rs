//! `info PATH`: what a dataset holds, for humans or (`--json`) for scripts.

use std::process::ExitCode;

use scizor_episode::AttrValue;
use serde_json::json;

use super::common::{human_bytes, print_json, ReadArgs};
use super::CliResult;

#[derive(clap::Args)]
#[command(
    after_help = "Examples:\n  scizor-convert info demos.hdf5\n  scizor-convert info demos.hdf5 --json | jq .steps"
)]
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
    let (_, source) = args.input.open()?;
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
            "topics": info.topics,
            "roles": info.roles,
        }));
        return Ok(ExitCode::SUCCESS);
    }
    let fps = info.fps.map(|f| format!("{f} Hz ({})", info.fps_source)).unwrap_or_else(|| "unknown fps".into());
    if !info.topics.is_empty() && info.features.is_empty() {
        // A recording without a mapping: one item of messages.
        println!(
            "{}: {}, {} messages on {} topics, {}",
            info.path.display(),
            info.format,
            steps,
            info.topics.len(),
            human_bytes(info.size_bytes)
        );
    } else {
        println!(
            "{}: {}, {} episodes, {} steps, {}, {}",
            info.path.display(),
            info.format,
            lengths.len(),
            steps,
            fps,
            human_bytes(info.size_bytes)
        );
    }
    if let (false, Some(min), Some(max)) = (info.features.is_empty(), lengths.iter().min(), lengths.iter().max()) {
        println!("episode length: min {min}, mean {:.1}, max {max}", steps as f64 / lengths.len() as f64);
    }
    if !info.subsets.is_empty() {
        let subsets: Vec<String> = info.subsets.iter().map(|(k, n)| format!("{k} ({n})")).collect();
        println!("subsets: {}", subsets.join(", "));
    }
    if !info.topics.is_empty() {
        let width = info.topics.iter().map(|t| t.topic.len()).max().unwrap_or(0);
        let schema_width = info.topics.iter().map(|t| t.schema_name.len()).max().unwrap_or(0);
        println!("topics:");
        for t in &info.topics {
            let span = match (t.first_log_time_ns, t.last_log_time_ns) {
                (Some(a), Some(b)) if t.message_count > 1 => {
                    let seconds = (b - a) as f64 / 1e9;
                    let rate = if seconds > 0.0 {
                        format!(", {:.1} Hz", (t.message_count - 1) as f64 / seconds)
                    } else {
                        String::new()
                    };
                    format!("{seconds:.3} s{rate}")
                }
                _ => "-".into(),
            };
            println!(
                "  {:width$}  {:schema_width$}  {:6}  {:>7} msgs  {span}",
                t.topic, t.schema_name, t.message_encoding, t.message_count
            );
        }
    }
    if !info.features.is_empty() {
        println!("features (per step):");
    }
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
