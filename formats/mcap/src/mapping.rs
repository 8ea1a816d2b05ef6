//! From a recording to episodes: a mapping file (TOML) says which topic feeds which feature,
//! what an episode is, and the time base. Every feature is sampled at the ticks of the time
//! base by the latest message at or before the tick, if it is at most `max_age_ms` old; a tick
//! where some feature has no fresh message is dropped and counted as a gap of that feature.
//!
//! ```toml
//! [episodes]
//! by = "file"                      # or "marker" (topic = "/episode_start"), or "ranges"
//! [time]
//! reference_topic = "/camera/image_raw/compressed"   # or fps = 10.0
//! max_age_ms = 100
//! [features]
//! "observation/image" = { topic = "/camera/image_raw/compressed" }
//! "observation/state" = { topic = "/joint_states", field = "position" }
//! "action" = { topic = "/cmd", field = "data" }
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::options::MappingFlags;

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Mapping {
    #[serde(default)]
    pub episodes: EpisodeRule,
    pub time: TimeBase,
    pub features: BTreeMap<String, FeatureSource>,
    /// The 7-DoF action formed from end-effector poses, for recordings without an action topic.
    pub action: Option<ActionFromPose>,
}

/// `[action]`: the 7-DoF delta end-effector action `[dx, dy, dz, droll, dpitch, dyaw,
/// gripper]` from the pose of step t to that of t + 1 (the last step holds still).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActionFromPose {
    /// A mapped feature of 7 values per step: x, y, z, qx, qy, qz, qw (PoseStamped's pose).
    pub from_pose: String,
    /// A mapped feature of one value per step; without it the gripper reads as open.
    pub gripper: Option<String>,
    /// `open_is_one` (default), `closed_is_one` or `robosuite_sign` (-1 open, +1 closed).
    #[serde(default = "default_gripper")]
    pub gripper_convention: String,
    /// `base` (default: the rotation delta in the base frame, as Open-X) or `body`.
    #[serde(default = "default_frame")]
    pub rotation_frame: String,
}

fn default_gripper() -> String {
    "open_is_one".into()
}

fn default_frame() -> String {
    "base".into()
}

/// What one episode is.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(tag = "by", rename_all = "snake_case", deny_unknown_fields)]
pub enum EpisodeRule {
    /// The whole recording.
    #[default]
    File,
    /// Every message on `topic` starts an episode that lasts until the next one.
    Marker { topic: String },
    /// Explicit `[start_ns, end_ns)` log-time ranges.
    Ranges { ranges: Vec<[u64; 2]> },
}

impl EpisodeRule {
    /// The rule as `--map-episodes` writes it: `file`, `marker:TOPIC` or
    /// `ranges:START-END[,START-END...]` (log times in ns, end exclusive).
    pub fn parse(text: &str) -> Result<EpisodeRule, String> {
        let expected =
            || format!("--map-episodes {text:?}: expected file, marker:TOPIC or ranges:START-END[,START-END...] (ns)");
        match text.split_once(':') {
            None if text == "file" => Ok(EpisodeRule::File),
            Some(("marker", topic)) if topic.starts_with('/') => Ok(EpisodeRule::Marker { topic: topic.to_string() }),
            Some(("ranges", list)) => {
                let ranges = list
                    .split(',')
                    .map(|range| {
                        let (start, end) = range.trim().split_once('-').ok_or_else(expected)?;
                        let (start, end): (u64, u64) =
                            (start.parse().map_err(|_| expected())?, end.parse().map_err(|_| expected())?);
                        if start >= end {
                            return Err(format!("--map-episodes: range {start}-{end} is empty"));
                        }
                        Ok([start, end])
                    })
                    .collect::<Result<Vec<_>, String>>()?;
                Ok(EpisodeRule::Ranges { ranges })
            }
            _ => Err(expected()),
        }
    }
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TimeBase {
    /// Ticks at the log times of this topic's messages.
    pub reference_topic: Option<String>,
    /// Or a fixed grid from the episode start.
    pub fps: Option<f64>,
    /// How old the latest message of a feature may be at a tick.
    #[serde(default = "default_max_age")]
    pub max_age_ms: f64,
}

fn default_max_age() -> f64 {
    100.0
}

/// Where a feature comes from: a topic and, for structured messages, a field path
/// (`position`, `pose.position`, `data`). Without a field every number of the message is
/// taken in definition order (headers skipped); image topics give their frames.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FeatureSource {
    pub topic: String,
    pub field: Option<String>,
}

impl Mapping {
    pub fn read(path: &Path) -> Result<Mapping, String> {
        Mapping::resolve(Some(path), &MappingFlags::default())
    }

    /// The mapping file (if any) with the command-line flags over it, checked.
    pub fn resolve(path: Option<&Path>, flags: &MappingFlags) -> Result<Mapping, String> {
        let mut mapping = match path {
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
                toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?
            }
            None => Mapping {
                episodes: EpisodeRule::File,
                time: TimeBase { reference_topic: None, fps: None, max_age_ms: default_max_age() },
                features: BTreeMap::new(),
                action: None,
            },
        };
        if let Some(fps) = flags.fps {
            mapping.time.fps = Some(fps);
            mapping.time.reference_topic = None;
        }
        if let Some(topic) = &flags.reference_topic {
            mapping.time.reference_topic = Some(topic.clone());
            mapping.time.fps = None;
        }
        if let Some(age) = flags.max_age_ms {
            mapping.time.max_age_ms = age;
        }
        for (feature, topic, field) in &flags.features {
            mapping.features.insert(feature.clone(), FeatureSource { topic: topic.clone(), field: field.clone() });
        }
        if let Some(rule) = &flags.episodes {
            mapping.episodes = EpisodeRule::parse(rule)?;
        }
        if let Some(pose) = &flags.action_from_pose {
            let from_file = mapping.action.take();
            mapping.action = Some(ActionFromPose {
                from_pose: pose.clone(),
                gripper: from_file.as_ref().and_then(|a| a.gripper.clone()),
                gripper_convention: from_file.as_ref().map_or_else(default_gripper, |a| a.gripper_convention.clone()),
                rotation_frame: from_file.as_ref().map_or_else(default_frame, |a| a.rotation_frame.clone()),
            });
        }
        if let Some(gripper) = &flags.action_gripper {
            let action = mapping
                .action
                .as_mut()
                .ok_or("--map-action-gripper needs --map-action-from-pose or an [action] table")?;
            action.gripper = Some(gripper.clone());
        }
        let origin = path.map(|p| p.display().to_string()).unwrap_or_else(|| "the --map flags".into());
        mapping.check().map_err(|m| format!("{origin}: {m}"))?;
        Ok(mapping)
    }

    fn check(&self) -> Result<(), String> {
        match (&self.time.reference_topic, self.time.fps) {
            (Some(_), Some(_)) => return Err("[time] takes reference_topic or fps, not both".into()),
            (None, None) => return Err("[time] needs reference_topic or fps".into()),
            (None, Some(fps)) if !(fps > 0.0 && fps.is_finite()) => {
                return Err(format!("[time] fps {fps} must be positive"))
            }
            _ => {}
        }
        if self.time.max_age_ms.is_nan() || self.time.max_age_ms < 0.0 {
            return Err("[time] max_age_ms must be at least 0".into());
        }
        if self.features.is_empty() {
            return Err("[features] is empty: map at least one topic".into());
        }
        if let Some(action) = &self.action {
            if self.features.contains_key("action") {
                return Err("[action] forms `action` from poses, so [features] cannot also map one".into());
            }
            for name in std::iter::once(&action.from_pose).chain(&action.gripper) {
                if !self.features.contains_key(name) {
                    return Err(format!("[action] names {name:?}, which is not a feature in [features]"));
                }
            }
            if !["open_is_one", "closed_is_one", "robosuite_sign"].contains(&action.gripper_convention.as_str()) {
                return Err(format!(
                    "[action] gripper_convention {:?}: open_is_one, closed_is_one or robosuite_sign",
                    action.gripper_convention
                ));
            }
            if !["base", "body"].contains(&action.rotation_frame.as_str()) {
                return Err(format!("[action] rotation_frame {:?}: base or body", action.rotation_frame));
            }
        }
        Ok(())
    }

    pub fn max_age_ns(&self) -> u64 {
        (self.time.max_age_ms * 1e6) as u64
    }
}

/// The ticks of one episode over `[start, end]` on a fixed grid.
pub fn grid_ticks(start: u64, end: u64, fps: f64) -> Vec<u64> {
    let step = 1e9 / fps;
    (0..).map(|i| start + (i as f64 * step).round() as u64).take_while(|t| *t <= end).collect()
}

/// Index of the latest time at or before `tick` in sorted `times`, if it is fresh enough.
pub fn latest_fresh(times: &[u64], tick: u64, max_age: u64) -> Option<usize> {
    let after = times.partition_point(|t| *t <= tick);
    let index = after.checked_sub(1)?;
    (tick - times[index] <= max_age).then_some(index)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mapping_file_parses_and_is_checked() {
        let text = r#"
            [episodes]
            by = "marker"
            topic = "/start"
            [time]
            fps = 10.0
            [features]
            "observation/state" = { topic = "/joint_states", field = "position" }
        "#;
        let mapping: Mapping = toml::from_str(text).unwrap();
        assert_eq!(mapping.episodes, EpisodeRule::Marker { topic: "/start".into() });
        assert_eq!(mapping.max_age_ns(), 100_000_000);
        mapping.check().unwrap();
        let both: Mapping =
            toml::from_str(&text.replace("fps = 10.0", "fps = 10.0\nreference_topic = \"/x\"")).unwrap();
        assert!(both.check().unwrap_err().contains("not both"));
        assert!(toml::from_str::<Mapping>(&text.replace("field", "feild")).is_err(), "unknown keys are errors");
    }

    #[test]
    fn episode_rules_and_the_action_come_from_flags_too() {
        assert_eq!(EpisodeRule::parse("file").unwrap(), EpisodeRule::File);
        assert_eq!(EpisodeRule::parse("marker:/start").unwrap(), EpisodeRule::Marker { topic: "/start".into() });
        assert_eq!(
            EpisodeRule::parse("ranges:10-20, 30-45").unwrap(),
            EpisodeRule::Ranges { ranges: vec![[10, 20], [30, 45]] }
        );
        for bad in ["marker:start", "ranges:20-10", "ranges:1-x", "ranges:", "files"] {
            assert!(EpisodeRule::parse(bad).is_err(), "{bad}");
        }
        let flags = MappingFlags {
            features: vec![
                ("pose".into(), "/eef_pose".into(), Some("pose".into())),
                ("grip".into(), "/gripper".into(), None),
            ],
            fps: Some(10.0),
            episodes: Some("ranges:0-5".into()),
            action_from_pose: Some("pose".into()),
            action_gripper: Some("grip".into()),
            ..Default::default()
        };
        let mapping = Mapping::resolve(None, &flags).unwrap();
        assert_eq!(mapping.episodes, EpisodeRule::Ranges { ranges: vec![[0, 5]] });
        let action = mapping.action.unwrap();
        assert_eq!((action.from_pose.as_str(), action.gripper.as_deref()), ("pose", Some("grip")));
        assert_eq!((action.gripper_convention.as_str(), action.rotation_frame.as_str()), ("open_is_one", "base"));
        // The action's features must be mapped; a gripper alone has no action to join.
        let unmapped = MappingFlags { action_from_pose: Some("nope".into()), ..flags.clone() };
        assert!(Mapping::resolve(None, &unmapped).unwrap_err().contains("\"nope\", which is not a feature"));
        let alone = MappingFlags { action_from_pose: None, ..flags };
        assert!(Mapping::resolve(None, &alone).unwrap_err().contains("--map-action-gripper needs"));
    }

    #[test]
    fn ticks_and_latest_fresh_message() {
        assert_eq!(grid_ticks(1_000, 1_000 + 300_000_000, 10.0), vec![1_000, 100_001_000, 200_001_000, 300_001_000]);
        let times = [10, 20, 30];
        assert_eq!(latest_fresh(&times, 25, 10), Some(1));
        assert_eq!(latest_fresh(&times, 25, 4), None, "20 is 5 old");
        assert_eq!(latest_fresh(&times, 5, 100), None, "nothing yet");
        assert_eq!(latest_fresh(&times, 30, 0), Some(2));
    }
}
