//! What an episode from another format becomes in a target: decided once, here, for every
//! sink. A sink only lays the plan out in its own format (its names, its storage).
//!
//! The policy, in three parts:
//!
//! * **Roles.** Every neutral key is read for what it is, whatever format spelled it:
//!   robomimic's `obs/x`, `actions`, `rewards`, `dones`, `next_obs/x`; RLDS's `observation/x`,
//!   `action`, `reward`, `is_terminal`, `is_first`, `is_last`; LeRobot's `observation.x` (its
//!   neutral key `observation/x`), `next.reward`, `next.done`; a language column by its name
//!   (`language_instruction`, `lang`, `task`). A target names each role in its own words
//!   ([`Naming`]), so a feature crosses any pair of formats the same way.
//! * **Names, checked.** Two features landing on one output name is an error naming both,
//!   before anything is written, never a silent overwrite.
//! * **Language.** A segment's instruction is the text its language column holds at its first
//!   frame (whether every frame agrees is said too: robomimic stores it only then); a source
//!   without one takes `SinkOptions::language_instruction`.

use crate::column::Column;
use crate::driver::{DatasetInfo, FeatureKind, SinkOptions};
use crate::episode::Episode;

/// What a feature is, whatever its format called it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// What the robot observed (cameras included; [`PlannedFeature::kind`] tells them apart).
    Observation,
    /// The next step's observation, stored twice by robomimic (`next_obs/*`).
    NextObservation,
    /// The commanded action.
    Action,
    Reward,
    /// The episode ended in a terminal state at this step (robomimic `dones`, RLDS
    /// `is_terminal`, LeRobot `next.done`).
    Terminal,
    /// RLDS's `is_first` / `is_last`: every target derives them from the segment's bounds.
    Boundary,
    /// A language instruction per step (text).
    Language,
    /// Anything else, kept under its own path.
    Other,
}

/// One feature of the source and what it is.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedFeature {
    pub source_key: String,
    pub role: Role,
    /// The name within the role, as path parts: `["agentview_image"]` for `obs/agentview_image`,
    /// `["state"]` for `observation/state`; the whole key for [`Role::Other`] and
    /// [`Role::Language`]; empty for single-feature roles (action, reward, ...) and for a bare
    /// `observation` tensor.
    pub path: Vec<String>,
    pub kind: FeatureKind,
}

impl PlannedFeature {
    /// Whether the feature holds camera frames (raw, encoded or video).
    pub fn is_camera(&self) -> bool {
        self.kind.is_camera()
    }
}

/// Reads a neutral key for its role (see the module docs for the spellings understood).
pub fn classify(key: &str, kind: FeatureKind) -> (Role, Vec<String>) {
    let split = |rest: &str, by: char| rest.split(by).filter(|p| !p.is_empty()).map(str::to_string).collect::<Vec<_>>();
    let parts = |rest: &str| split(rest, '/');
    let role = match key {
        "action" | "actions" => Some(Role::Action),
        "reward" | "rewards" | "next.reward" => Some(Role::Reward),
        "is_terminal" | "dones" | "next.done" => Some(Role::Terminal),
        "is_first" | "is_last" => Some(Role::Boundary),
        "observation" => Some(Role::Observation),
        _ => None,
    };
    if let Some(role) = role {
        return (role, Vec::new());
    }
    if let Some(rest) = key.strip_prefix("observation/").or_else(|| key.strip_prefix("obs/")) {
        return (Role::Observation, parts(rest));
    }
    // LeRobot's native spelling, where a native key reaches a writer unchanged.
    if let Some(rest) = key.strip_prefix("observation.images.").or_else(|| key.strip_prefix("observation.")) {
        return (Role::Observation, split(rest, '.'));
    }
    if let Some(rest) = key.strip_prefix("next_obs/") {
        return (Role::NextObservation, parts(rest));
    }
    if kind == FeatureKind::Text && is_language_key(key) {
        return (Role::Language, parts(key));
    }
    (Role::Other, parts(key))
}

/// A key whose last part names a language instruction (`language_instruction`, `lang`,
/// `task`, RLDS's `natural_language_instruction`).
pub fn is_language_key(key: &str) -> bool {
    let last = key.rsplit('/').next().unwrap_or(key).to_ascii_lowercase();
    last.contains("lang") || last.contains("instruction") || last == "task"
}

/// How a target names a planned feature; None leaves it out of the output.
pub trait Naming {
    fn name(&self, feature: &PlannedFeature) -> Option<String>;
}

impl<F: Fn(&PlannedFeature) -> Option<String>> Naming for F {
    fn name(&self, feature: &PlannedFeature) -> Option<String> {
        self(feature)
    }
}

/// Two source features that would be written under one name.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("both {first:?} and {second:?} would be written as {name}")]
pub struct NameClash {
    pub first: String,
    pub second: String,
    pub name: String,
}

/// A segment's language instruction.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SegmentLanguage {
    pub text: String,
    /// Every frame of the segment holds this text (false: it changes within the segment).
    pub uniform: bool,
}

/// The plan for writing episodes of one source into another format.
#[derive(Clone, Debug, PartialEq)]
pub struct WritePlan {
    /// Every source feature, in the source's order, with its role.
    pub features: Vec<PlannedFeature>,
    /// The source's language column, if it has one.
    pub language_key: Option<String>,
    /// The instruction for sources without one (`--language`).
    pub default_language: Option<String>,
}

impl WritePlan {
    /// The plan for a source with `info`, written with `options`.
    pub fn new(info: &DatasetInfo, options: &SinkOptions) -> WritePlan {
        let features: Vec<PlannedFeature> = info.features.iter().map(|f| plan_feature(&f.key, f.kind)).collect();
        let language_key = features.iter().find(|f| f.role == Role::Language).map(|f| f.source_key.clone());
        WritePlan { features, language_key, default_language: options.language_instruction.clone() }
    }

    /// Every feature the target writes, with its name in the target, in plan order; two
    /// features on one name are an error.
    pub fn named(&self, naming: &dyn Naming) -> Result<Vec<(&PlannedFeature, String)>, NameClash> {
        name_all(self.features.iter(), naming)
    }

    /// The instruction of frames `[start, end)` of `episode`: its language column's text at
    /// `start` (the planned column, else a text column of the episode named like one), else the
    /// default; None when there is neither (or the text is empty).
    pub fn language(&self, episode: &Episode, start: usize, end: usize) -> Option<SegmentLanguage> {
        let planned = self.language_key.as_ref().and_then(|key| episode.steps.get(key));
        let column = planned.or_else(|| {
            episode.steps.iter().find(|(k, c)| matches!(c, Column::Text(_)) && is_language_key(k)).map(|(_, c)| c)
        });
        let from_column = match column {
            Some(Column::Text(text)) => text.get(start..end.min(text.len())).and_then(|rows| {
                let first = rows.first().filter(|t| !t.is_empty())?;
                Some(SegmentLanguage { text: first.clone(), uniform: rows.iter().all(|t| t == first) })
            }),
            _ => None,
        };
        from_column.or_else(|| self.default_language.clone().map(|text| SegmentLanguage { text, uniform: true }))
    }

    /// The instruction when every frame of `[start, end)` agrees on it, else the default
    /// (robomimic's `ep_meta` holds one instruction per demo).
    pub fn uniform_language(&self, episode: &Episode, start: usize, end: usize) -> Option<String> {
        match self.language(episode, start, end) {
            Some(l) if l.uniform => Some(l.text),
            _ => self.default_language.clone(),
        }
    }
}

/// One key with its role.
pub fn plan_feature(key: &str, kind: FeatureKind) -> PlannedFeature {
    let (role, path) = classify(key, kind);
    PlannedFeature { source_key: key.to_string(), role, path, kind }
}

/// Names `features` with `naming`, refusing two on one name.
pub fn name_all<'a>(
    features: impl Iterator<Item = &'a PlannedFeature>,
    naming: &dyn Naming,
) -> Result<Vec<(&'a PlannedFeature, String)>, NameClash> {
    let mut named: Vec<(&PlannedFeature, String)> = Vec::new();
    for feature in features {
        let Some(name) = naming.name(feature) else { continue };
        if let Some((other, _)) = named.iter().find(|(_, n)| *n == name) {
            return Err(NameClash { first: other.source_key.clone(), second: feature.source_key.clone(), name });
        }
        named.push((feature, name));
    }
    Ok(named)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::Episode;

    fn role_of(key: &str) -> (Role, Vec<String>) {
        classify(key, FeatureKind::Numeric)
    }

    #[test]
    fn every_formats_spelling_has_one_role() {
        for key in ["action", "actions"] {
            assert_eq!(role_of(key).0, Role::Action, "{key}");
        }
        for key in ["reward", "rewards"] {
            assert_eq!(role_of(key).0, Role::Reward, "{key}");
        }
        for key in ["is_terminal", "dones"] {
            assert_eq!(role_of(key).0, Role::Terminal, "{key}");
        }
        assert_eq!(role_of("is_first").0, Role::Boundary);
        // robomimic, RLDS and LeRobot (neutral `observation/state`) spell one observation alike.
        for key in ["obs/robot0_eef_pos", "observation/robot0_eef_pos"] {
            assert_eq!(role_of(key), (Role::Observation, vec!["robot0_eef_pos".to_string()]), "{key}");
        }
        assert_eq!(role_of("observation"), (Role::Observation, vec![]));
        assert_eq!(role_of("observation.images.top"), (Role::Observation, vec!["top".to_string()]));
        assert_eq!(role_of("next.done").0, Role::Terminal);
        assert_eq!(role_of("next_obs/object"), (Role::NextObservation, vec!["object".to_string()]));
        assert_eq!(role_of("action_dict/gripper"), (Role::Other, vec!["action_dict".into(), "gripper".into()]));
        // A language column is text; a number named like one (RLDS's embedding) is not.
        assert_eq!(classify("language_instruction", FeatureKind::Text).0, Role::Language);
        assert_eq!(classify("task", FeatureKind::Text).0, Role::Language);
        assert_eq!(classify("language_embedding", FeatureKind::Numeric).0, Role::Other);
    }

    #[test]
    fn two_features_on_one_name_are_refused() {
        let features = [plan_feature("action", FeatureKind::Numeric), plan_feature("actions", FeatureKind::Numeric)];
        let naming = |f: &PlannedFeature| match f.role {
            Role::Action => Some("actions".to_string()),
            _ => None,
        };
        let clash = name_all(features.iter(), &naming).unwrap_err();
        assert_eq!(clash.to_string(), r#"both "action" and "actions" would be written as actions"#);
    }

    #[test]
    fn a_segments_language_is_its_first_frames_text() {
        let mut episode = Episode { len: 3, ..Default::default() };
        episode.steps.insert("language_instruction".into(), Column::Text(vec!["a".into(), "b".into(), "b".into()]));
        let plan = WritePlan {
            features: vec![plan_feature("language_instruction", FeatureKind::Text)],
            language_key: Some("language_instruction".into()),
            default_language: Some("fallback".into()),
        };
        assert_eq!(plan.language(&episode, 0, 3), Some(SegmentLanguage { text: "a".into(), uniform: false }));
        assert_eq!(plan.language(&episode, 1, 3), Some(SegmentLanguage { text: "b".into(), uniform: true }));
        // A column the plan did not list is found by its name; without one, the default.
        let unlisted = WritePlan { language_key: None, ..plan.clone() };
        assert_eq!(unlisted.language(&episode, 1, 3).unwrap().text, "b");
        assert_eq!(plan.uniform_language(&episode, 0, 3).as_deref(), Some("fallback"), "not uniform: the default");
        let silent = Episode { len: 3, ..Default::default() };
        assert_eq!(plan.language(&silent, 0, 3), Some(SegmentLanguage { text: "fallback".into(), uniform: true }));
    }
}
