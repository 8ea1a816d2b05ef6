//! The MCAP driver's own read options, as typed clap arguments: how a recording becomes
//! episodes. The CLI composes them with the other drivers' options (and refuses them for an
//! input of another format); the driver reads them back from `OpenOptions::format`.

use std::path::PathBuf;

/// How a recording becomes episodes: a mapping file, flags over it, or flags alone.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
#[command(next_help_heading = "MCAP input options")]
pub struct McapOpenOptions {
    /// How a recording becomes episodes: a TOML file mapping topics to features, the episode
    /// rule and the time base (docs/formats/mcap.md)
    #[arg(long, value_name = "FILE")]
    pub mapping: Option<PathBuf>,
    #[command(flatten)]
    pub flags: MappingFlags,
}

impl McapOpenOptions {
    /// Whether any of it was given: without, a recording is one item of messages.
    pub fn wants_mapping(&self) -> bool {
        self.mapping.is_some() || self.flags != MappingFlags::default()
    }
}

/// A recording's mapping as command-line flags (`--map`, `--map-fps`, ...): each set field
/// overrides the mapping file's, and with no file they are the whole mapping.
#[derive(clap::Args, Clone, Debug, Default, PartialEq)]
pub struct MappingFlags {
    /// Feed a feature from a topic (and a field path), over the mapping file; repeatable:
    /// `--map observation/state=/joint_state:position`
    #[arg(long = "map", value_name = "FEATURE=TOPIC[:FIELD]", value_parser = parse_feature_map)]
    pub features: Vec<(String, String, Option<String>)>,
    /// Ticks at a fixed rate (instead of the mapping's time base)
    #[arg(long = "map-fps", value_name = "HZ")]
    pub fps: Option<f64>,
    /// Ticks at the log times of this topic's messages (instead of the mapping's time base)
    #[arg(long = "map-reference-topic", value_name = "TOPIC")]
    pub reference_topic: Option<String>,
    /// How old a feature's latest message may be at a tick (default 100)
    #[arg(long = "map-max-age-ms", value_name = "MS")]
    pub max_age_ms: Option<f64>,
    /// What an episode is (instead of the mapping's rule): file, marker:TOPIC (every message
    /// starts one), or ranges:START-END[,START-END...] in log-time ns
    #[arg(long = "map-episodes", value_name = "RULE")]
    pub episodes: Option<String>,
    /// Form the 7-DoF action from this mapped feature's end-effector poses (x y z qx qy qz qw)
    #[arg(long = "map-action-from-pose", value_name = "FEATURE")]
    pub action_from_pose: Option<String>,
    /// The mapped feature that gives that action's gripper
    #[arg(long = "map-action-gripper", value_name = "FEATURE")]
    pub action_gripper: Option<String>,
}

/// `feature=topic` or `feature=topic:field`.
fn parse_feature_map(text: &str) -> Result<(String, String, Option<String>), String> {
    let (feature, source) = text.split_once('=').ok_or_else(|| format!("{text:?}: expected FEATURE=TOPIC[:FIELD]"))?;
    let (topic, field) = match source.split_once(':') {
        Some((topic, field)) => (topic, Some(field.to_string())),
        None => (source, None),
    };
    if feature.is_empty() || !topic.starts_with('/') {
        return Err(format!("{text:?}: expected FEATURE=TOPIC[:FIELD] with a topic starting with /"));
    }
    Ok((feature.to_string(), topic.to_string(), field))
}
