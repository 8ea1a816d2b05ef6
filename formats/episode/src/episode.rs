//! One trajectory in the format-neutral model.

use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::column::{Column, NumericColumn};

/// A native attribute value, carried so that a round trip through the neutral model keeps
/// what the source format stored beside the data (robomimic `env_args`, `model_file`, ...).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum AttrValue {
    Int(i64),
    Float(f64),
    Text(String),
    IntArray(Vec<i64>),
    FloatArray(Vec<f64>),
    TextArray(Vec<String>),
    /// A value with no neutral spelling, described for humans (`info`) and left to the
    /// native copy path to move byte-exactly.
    Opaque(String),
}

/// Where an episode came from, so every output episode can be traced to its source frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Provenance {
    pub source_file: PathBuf,
    /// The source's own episode key: robomimic demo name, RLDS tfds_id, LeRobot
    /// episode_index as text, MCAP file plus time range.
    pub source_key: String,
    /// Source frame range `[start, end)`.
    pub source_start: usize,
    pub source_end: usize,
}

/// A materialised episode: every per-step column in memory, bounded by one episode.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Episode {
    pub key: String,
    pub len: usize,
    /// Per-step columns keyed by feature path (`obs/agentview_image`, `actions`, ...).
    pub steps: BTreeMap<String, Column>,
    /// Per-episode arrays and values (language instruction, `src_demo_inds`, ...).
    pub values: BTreeMap<String, NumericColumn>,
    /// Native attributes of the episode, keyed by attribute name.
    pub attributes: BTreeMap<String, AttrValue>,
    pub provenance: Provenance,
    /// Control frequency in Hz, when the source knows it.
    pub fps: Option<f64>,
    /// Per-step timestamps in seconds, when the source stores them.
    pub timestamps: Option<Vec<f64>>,
}

impl Episode {
    /// The numeric column at `key`, if it is one.
    pub fn numeric(&self, key: &str) -> Option<&NumericColumn> {
        match self.steps.get(key) {
            Some(Column::Numeric(c)) => Some(c),
            _ => None,
        }
    }

    /// Columns whose length disagrees with `len`: a neutral-model invariant every driver
    /// must uphold before handing the episode on.
    pub fn inconsistent_columns(&self) -> Vec<(String, usize)> {
        self.steps.iter().filter(|(_, c)| c.len() != self.len).map(|(k, c)| (k.clone(), c.len())).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inconsistent_columns_are_reported() {
        let mut ep = Episode { key: "demo_0".into(), len: 3, ..Default::default() };
        ep.steps.insert("actions".into(), Column::Numeric(NumericColumn::from_f64(vec![2], &[0.0; 6])));
        ep.steps.insert("rewards".into(), Column::Numeric(NumericColumn::from_f64(vec![], &[0.0; 2])));
        assert_eq!(ep.inconsistent_columns(), vec![("rewards".to_string(), 2)]);
        assert_eq!(ep.numeric("actions").unwrap().len(), 3);
    }
}
