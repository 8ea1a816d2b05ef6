//! `--drop-feature KEY` and `--rename-feature OLD=NEW`: which features of a source an output
//! leaves out or writes under another name. The keys are the source's as `info` lists them; a
//! new name is in the output format's own words (a LeRobot `observation.images.front`, a
//! robomimic `obs/front_image`, an RLDS `observation/front`). The output's driver checks the
//! edits against its naming rules and required features (`Driver::check_feature_edits`) before
//! anything is written, and its sink applies them while copying, keeping stats and metadata in
//! step.

/// What happens to one feature.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FeatureEdit<'a> {
    Keep,
    Drop,
    Rename(&'a str),
}

#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FeatureEdits {
    /// Source keys left out.
    pub drop: Vec<String>,
    /// (source key, new name).
    pub rename: Vec<(String, String)>,
}

impl FeatureEdits {
    pub fn is_empty(&self) -> bool {
        self.drop.is_empty() && self.rename.is_empty()
    }

    /// What becomes of the feature the source calls `key`.
    pub fn of(&self, key: &str) -> FeatureEdit<'_> {
        if self.drop.iter().any(|d| d == key) {
            return FeatureEdit::Drop;
        }
        match self.rename.iter().find(|(old, _)| old == key) {
            Some((_, new)) => FeatureEdit::Rename(new),
            None => FeatureEdit::Keep,
        }
    }

    /// The output name of `key` given its unedited output name, None when it is dropped.
    pub fn output_name(&self, key: &str, unedited: &str) -> Option<String> {
        match self.of(key) {
            FeatureEdit::Keep => Some(unedited.to_string()),
            FeatureEdit::Drop => None,
            FeatureEdit::Rename(new) => Some(new.to_string()),
        }
    }
}

/// The first name two output features would share, for a driver's `check_feature_edits`.
pub fn first_clash(mut names: Vec<String>) -> Option<String> {
    names.sort();
    names.windows(2).find(|w| w[0] == w[1]).map(|w| w[0].clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_key_is_kept_dropped_or_renamed() {
        let edits = FeatureEdits { drop: vec!["a".into()], rename: vec![("b".into(), "c".into())] };
        assert_eq!(edits.of("a"), FeatureEdit::Drop);
        assert_eq!(edits.of("b"), FeatureEdit::Rename("c"));
        assert_eq!(edits.of("x"), FeatureEdit::Keep);
        assert_eq!(edits.output_name("b", "B"), Some("c".into()));
        assert_eq!(edits.output_name("x", "X"), Some("X".into()));
        assert_eq!(edits.output_name("a", "A"), None);
        assert!(!edits.is_empty() && FeatureEdits::default().is_empty());
    }
}
