//! Rule-based removal: frames removed for what they are, not for a score. `--trim-idle` and
//! `--drop-static` find still stretches (the robot neither commanded to move nor moved);
//! `--remove-frames` takes ranges a person chose. Each rule sets its own bit of the removal
//! reason, so the decision combines them with the scores' reasons and chunking before removal
//! treats them exactly as it treats scores.

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use rayon::prelude::*;
use scizor_episode::{ActionConvention, Column, DriverError, EpisodeEntry, FeatureKind, Source};

use super::decision::{REMOVED_BY_RANGE, REMOVED_IDLE, REMOVED_STATIC};
use crate::error::Error;

/// `--idle-tol` when not given, per action convention, in the action's own units: robosuite
/// OSC_POSE inputs in [-1, 1] (0.01 is 0.5 mm and 5 mrad a step at robosuite's default
/// scale), 7-DoF deltas in metres and radians a step (1 mm, 1 mrad), and a raw vector's change
/// between steps in its own units.
pub fn default_action_tolerance(convention: ActionConvention) -> f64 {
    match convention {
        ActionConvention::OscPoseDelta => 0.01,
        ActionConvention::DeltaEef | ActionConvention::Raw => 0.001,
    }
}

/// `--idle-state-tol` when not given: 1 mm a step for an end-effector position in metres.
pub const DEFAULT_STATE_TOLERANCE: f64 = 0.001;

/// `--trim-idle` without a value: still stretches of half a second or more.
pub const DEFAULT_TRIM_SECONDS: f64 = 0.5;

/// What the rule flags asked for.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RuleSettings {
    /// Remove the still stretch at the start and at the end of an episode lasting this many
    /// seconds or more.
    pub trim_idle: Option<f64>,
    /// Remove interior still stretches longer than this many seconds.
    pub drop_static: Option<f64>,
    /// Largest commanded motion of a still step, in the action's units (None: the
    /// convention's default).
    pub idle_tol: Option<f64>,
    /// Largest change of the robot state over a still step, in the state's units.
    pub idle_state_tol: f64,
    /// A table of `episode, start, end` ranges to remove.
    pub remove_frames: Option<PathBuf>,
}

impl RuleSettings {
    pub fn is_empty(&self) -> bool {
        self.trim_idle.is_none() && self.drop_static.is_none() && self.remove_frames.is_none()
    }

    fn watches_stillness(&self) -> bool {
        self.trim_idle.is_some() || self.drop_static.is_some()
    }
}

/// Per episode, per frame: the rule bits (`REMOVED_IDLE`, `REMOVED_STATIC`, `REMOVED_BY_RANGE`).
pub type RuleRemoval = Vec<Vec<u8>>;

/// How an action vector says the arm is still.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ActionStillness {
    /// A delta command (first 6 values the arm's motion, the 7th the gripper): the arm is
    /// still when the motion is zero, the gripper when its command holds.
    Delta,
    /// A target of unknown meaning (joint positions, say): still when it holds.
    Holds,
}

/// Per frame t: whether transition t is still. The action (`dims` values a step) commands no
/// motion beyond `tol` and the state (`state_dims` a step, may be empty) changes by at most
/// `state_tol` from t to t+1 (the last step: from the one before).
pub fn still_frames(
    actions: &[f64],
    dims: usize,
    kind: ActionStillness,
    tol: f64,
    states: &[f64],
    state_dims: usize,
    state_tol: f64,
) -> Vec<bool> {
    let len = actions.len().checked_div(dims).unwrap_or(0);
    let step = |t: usize| &actions[t * dims..(t + 1) * dims];
    let max_change = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let commanded = |t: usize| -> f64 {
        let now = step(t);
        let before = if t > 0 { step(t - 1) } else { now };
        match kind {
            ActionStillness::Delta => {
                let arm = now[..6].iter().map(|v| v.abs()).fold(0.0, f64::max);
                arm.max(max_change(&now[6..], &before[6..]))
            }
            ActionStillness::Holds => max_change(now, before),
        }
    };
    let state_len = states.len().checked_div(state_dims).unwrap_or(0);
    let state = |t: usize| &states[t * state_dims..(t + 1) * state_dims];
    let moved = |t: usize| -> f64 {
        if state_len != len || len < 2 {
            return 0.0;
        }
        let (a, b) = if t + 1 < len { (t, t + 1) } else { (t - 1, t) };
        max_change(state(a), state(b))
    };
    // NaN is no evidence of stillness: such a step is kept.
    (0..len).map(|t| commanded(t) <= tol && moved(t) <= state_tol).collect()
}

/// The rule bits of one episode from its still frames at `fps`: a still stretch touching the
/// start or the end lasting `trim` seconds or more is idle, an interior one longer than
/// `interior` seconds is static. The frames where motion begins and ends are not still, so
/// they stay.
pub fn stillness_bits(still: &[bool], fps: f64, trim: Option<f64>, interior: Option<f64>) -> Vec<u8> {
    let mut bits = vec![0u8; still.len()];
    let frames = |seconds: f64| seconds * fps;
    let mut t = 0;
    while t < still.len() {
        if !still[t] {
            t += 1;
            continue;
        }
        let start = t;
        while t < still.len() && still[t] {
            t += 1;
        }
        let run = (t - start) as f64;
        let at_edge = start == 0 || t == still.len();
        // A small slack keeps 10 frames at 20 Hz "0.5 s or more" despite rounding.
        let bit = match (at_edge, trim, interior) {
            (true, Some(s), _) if run + 1e-9 >= frames(s) => REMOVED_IDLE,
            (false, _, Some(s)) if run > frames(s) + 1e-9 => REMOVED_STATIC,
            _ => 0,
        };
        bits[start..t].fill(bit);
    }
    bits
}

fn source_error(source: &dyn Source, message: impl Into<String>) -> Error {
    Error::Driver(DriverError::new(&source.info().path, message.into()))
}

/// The rule bits of every episode of `source`.
pub fn rule_removal(source: &dyn Source, settings: &RuleSettings) -> Result<RuleRemoval, Error> {
    let episodes = source.episodes();
    let mut removal: RuleRemoval = episodes.iter().map(|e| vec![0u8; e.len]).collect();
    if settings.watches_stillness() {
        let stillness = Stillness::of(source, settings)?;
        let bits: Vec<Vec<u8>> =
            (0..episodes.len()).into_par_iter().map(|i| stillness.episode(source, i)).collect::<Result<_, _>>()?;
        for (into, from) in removal.iter_mut().zip(bits) {
            into.iter_mut().zip(from).for_each(|(r, b)| *r |= b);
        }
    }
    if let Some(path) = &settings.remove_frames {
        for (episode, start, end) in read_ranges(path, episodes)? {
            removal[episode][start..end].iter_mut().for_each(|r| *r |= REMOVED_BY_RANGE);
        }
    }
    Ok(removal)
}

/// What the stillness rules read and how they judge it, fixed once for the dataset.
struct Stillness<'a> {
    settings: &'a RuleSettings,
    fps: f64,
    action: String,
    convention: ActionConvention,
    tol: f64,
    state: Vec<String>,
}

impl<'a> Stillness<'a> {
    fn of(source: &dyn Source, settings: &'a RuleSettings) -> Result<Self, Error> {
        let info = source.info();
        let fps = info
            .fps
            .filter(|f| f.is_finite() && *f > 0.0)
            .ok_or_else(|| source_error(source, "--trim-idle / --drop-static: the dataset has no control frequency"))?;
        let action = info
            .action
            .as_ref()
            .ok_or_else(|| source_error(source, "--trim-idle / --drop-static: the dataset names no action feature"))?;
        let numeric = |key: &String| info.features.iter().any(|f| &f.key == key && f.kind == FeatureKind::Numeric);
        Ok(Stillness {
            settings,
            fps,
            action: action.key.clone(),
            convention: action.convention,
            tol: settings.idle_tol.unwrap_or_else(|| default_action_tolerance(action.convention)),
            state: info.roles.state.iter().filter(|k| numeric(k)).cloned().collect(),
        })
    }

    fn episode(&self, source: &dyn Source, index: usize) -> Result<Vec<u8>, Error> {
        let entry = &source.episodes()[index];
        let mut keys = vec![self.action.as_str()];
        keys.extend(self.state.iter().map(String::as_str));
        let episode = source.read_columns(index, &keys)?;
        let values = |key: &str| -> Result<(Vec<f64>, usize), Error> {
            match episode.steps.get(key) {
                Some(Column::Numeric(col)) if col.len() == entry.len => {
                    Ok((col.to_f64(), col.step_shape.iter().product::<usize>().max(1)))
                }
                _ => Err(Error::Driver(
                    DriverError::new(
                        &source.info().path,
                        format!("--trim-idle / --drop-static: not a numeric per-step feature of {} steps", entry.len),
                    )
                    .episode(entry.key.clone())
                    .key(key),
                )),
            }
        };
        // The action's width from the column read (a derived action, RLDS's unified 7-DoF one,
        // is not among the stored features).
        let (actions, dims) = values(&self.action)?;
        let kind = match self.convention {
            ActionConvention::OscPoseDelta | ActionConvention::DeltaEef if dims >= 7 => ActionStillness::Delta,
            _ => ActionStillness::Holds,
        };
        let (mut states, mut state_dims) = (Vec::new(), 0);
        if !self.state.is_empty() {
            let parts: Vec<(Vec<f64>, usize)> = self.state.iter().map(|k| values(k)).collect::<Result<_, _>>()?;
            state_dims = parts.iter().map(|(_, d)| d).sum();
            states.reserve(state_dims * entry.len);
            for t in 0..entry.len {
                for (v, d) in &parts {
                    states.extend_from_slice(&v[t * d..(t + 1) * d]);
                }
            }
        }
        source.release_episode(index);
        let still = still_frames(&actions, dims, kind, self.tol, &states, state_dims, self.settings.idle_state_tol);
        Ok(stillness_bits(&still, self.fps, self.settings.trim_idle, self.settings.drop_static))
    }
}

fn table_error(path: &Path, message: impl Into<String>) -> Error {
    Error::Table { file: path.display().to_string(), message: message.into() }
}

/// The batches of a CSV (with a header row) or Parquet table.
fn read_table(path: &Path) -> Result<Vec<RecordBatch>, Error> {
    let open = || File::open(path).map_err(|e| table_error(path, format!("cannot open: {e}")));
    let is_csv = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if is_csv {
        let format = arrow::csv::reader::Format::default().with_header(true);
        let (schema, _) =
            format.infer_schema(open()?, Some(1000)).map_err(|e| table_error(path, format!("not a CSV table: {e}")))?;
        let reader = arrow::csv::ReaderBuilder::new(Arc::new(schema))
            .with_format(format)
            .build(open()?)
            .map_err(|e| table_error(path, format!("cannot read: {e}")))?;
        reader.map(|b| b.map_err(|e| table_error(path, format!("cannot read: {e}")))).collect()
    } else {
        let reader = ParquetRecordBatchReaderBuilder::try_new(open()?)
            .map_err(|e| table_error(path, format!("not a Parquet file (or name it .csv): {e}")))?
            .build()
            .map_err(|e| table_error(path, format!("cannot read: {e}")))?;
        reader.map(|b| b.map_err(|e| table_error(path, format!("cannot read a row group: {e}")))).collect()
    }
}

/// `--remove-frames`: rows of `episode, start, end` (end exclusive), the episode as its key
/// (text) or a number (an integer column): the key where every key is a number (LeRobot's
/// episode_index), else the position from 0 in the dataset's order, as `--episodes` reads
/// numbers. Every range must lie inside its episode.
pub fn read_ranges(path: &Path, episodes: &[EpisodeEntry]) -> Result<Vec<(usize, usize, usize)>, Error> {
    let by_key: HashMap<&str, usize> = episodes.iter().enumerate().map(|(i, e)| (e.key.as_str(), i)).collect();
    let numbers = crate::selection::EpisodeNumbers::new(episodes);
    let mut ranges = Vec::new();
    let mut row_no = 0;
    for batch in read_table(path)? {
        let column = |name: &str| -> Result<&ArrayRef, Error> {
            batch
                .column_by_name(name)
                .ok_or_else(|| table_error(path, format!("missing column {name} (need episode, start, end)")))
        };
        let integers = |name: &str| -> Result<Int64Array, Error> {
            let cast = arrow::compute::cast(column(name)?, &DataType::Int64)
                .map_err(|e| table_error(path, format!("column {name} is not integers: {e}")))?;
            Ok(cast.as_any().downcast_ref::<Int64Array>().expect("cast to int64").clone())
        };
        let (start, end) = (integers("start")?, integers("end")?);
        let episode = column("episode")?;
        let positions = match episode.data_type() {
            DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View => None,
            _ => Some(integers("episode")?),
        };
        let keys = match positions {
            Some(_) => None,
            None => {
                let text = arrow::compute::cast(episode, &DataType::Utf8)
                    .map_err(|e| table_error(path, format!("column episode: {e}")))?;
                Some(text.as_any().downcast_ref::<StringArray>().expect("cast to utf8").clone())
            }
        };
        for row in 0..batch.num_rows() {
            row_no += 1;
            let at = |message: String| table_error(path, format!("row {row_no}: {message}"));
            if start.is_null(row) || end.is_null(row) || episode.is_null(row) {
                return Err(at("episode, start and end must not be empty".into()));
            }
            let index = match (&positions, &keys) {
                // A number as --episodes reads it.
                (Some(p), _) => {
                    let p = p.value(row);
                    let found = u64::try_from(p).ok().and_then(|n| numbers.get(n));
                    found.ok_or_else(|| {
                        at(if numbers.are_keys() {
                            format!("episode {p} is not in the dataset")
                        } else {
                            format!("episode {p} is not a position of the {} episodes", episodes.len())
                        })
                    })?
                }
                (None, Some(k)) => {
                    let key = k.value(row);
                    *by_key.get(key).ok_or_else(|| at(format!("episode {key} is not in the dataset")))?
                }
                (None, None) => unreachable!("the episode column is either integers or text"),
            };
            let (s, e, len) = (start.value(row), end.value(row), episodes[index].len);
            if s < 0 || e <= s || e as usize > len {
                return Err(at(format!(
                    "episode {}: frames {s}..{e} are not a range inside its {len} frames (start < end <= {len})",
                    episodes[index].key
                )));
            }
            ranges.push((index, s as usize, e as usize));
        }
    }
    Ok(ranges)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn osc(arm: f64, gripper: f64) -> [f64; 7] {
        [arm, 0.0, 0.0, 0.0, 0.0, 0.0, gripper]
    }

    #[test]
    fn delta_actions_are_still_when_the_arm_rests_and_the_gripper_holds() {
        let steps = [osc(0.0, -1.0), osc(0.005, -1.0), osc(0.0, 1.0), osc(0.0, 1.0), osc(0.3, 1.0)];
        let actions: Vec<f64> = steps.iter().flatten().copied().collect();
        let still = still_frames(&actions, 7, ActionStillness::Delta, 0.01, &[], 0, 0.001);
        // The gripper closing at frame 2 is motion; holding it closed at 3 is not.
        assert_eq!(still, vec![true, true, false, true, false]);
    }

    #[test]
    fn the_state_moving_over_a_step_is_not_still() {
        let actions = vec![0.0; 4 * 2];
        let states = vec![0.0, 0.0, 0.0, 0.5];
        let still = still_frames(&actions, 2, ActionStillness::Holds, 0.01, &states, 1, 0.001);
        // Transition 2 moves the state from 0.0 to 0.5; the last step looks back at it.
        assert_eq!(still, vec![true, true, false, false]);
    }

    #[test]
    fn held_targets_are_still_changed_ones_are_not() {
        let actions = vec![1.0, 1.0, 1.0, 2.0, 2.0];
        let still = still_frames(&actions, 1, ActionStillness::Holds, 0.01, &[], 0, 0.001);
        assert_eq!(still, vec![true, true, true, false, true]);
    }

    #[test]
    fn trim_takes_long_edge_stretches_static_takes_long_interior_ones() {
        let pattern = "SSSSS..SSS..SSSSSS..SS";
        let still: Vec<bool> = pattern.bytes().map(|b| b == b'S').collect();
        // 10 Hz: trim 0.5 s = 5 frames or more at an edge; static > 0.4 s = more than 4 frames.
        let bits = stillness_bits(&still, 10.0, Some(0.5), Some(0.4));
        let expect: Vec<u8> = pattern
            .char_indices()
            .map(|(i, c)| match (c, i) {
                ('S', 0..=4) => REMOVED_IDLE,
                ('S', 12..=17) => REMOVED_STATIC,
                _ => 0,
            })
            .collect();
        assert_eq!(bits, expect);
        // The 2-frame end stretch is shorter than 0.5 s: kept. Without --drop-static, interior stays.
        let trim_only = stillness_bits(&still, 10.0, Some(0.5), None);
        assert!(trim_only[12..18].iter().all(|b| *b == 0));
        assert_eq!(stillness_bits(&still, 10.0, Some(0.2), None)[20..], [REMOVED_IDLE, REMOVED_IDLE]);
    }

    #[test]
    fn an_all_still_episode_is_one_idle_stretch() {
        assert_eq!(stillness_bits(&[true; 4], 10.0, Some(0.1), None), vec![REMOVED_IDLE; 4]);
    }

    fn entries() -> Vec<EpisodeEntry> {
        vec![EpisodeEntry { key: "demo_0".into(), len: 10 }, EpisodeEntry { key: "demo_1".into(), len: 5 }]
    }

    #[test]
    fn numbers_are_keys_where_every_key_is_a_number() {
        let dir = tempfile::tempdir().unwrap();
        let table = dir.path().join("lerobot.csv");
        std::fs::write(&table, "episode,start,end\n4,0,2\n").unwrap();
        let lerobot = vec![EpisodeEntry { key: "1".into(), len: 10 }, EpisodeEntry { key: "4".into(), len: 5 }];
        assert_eq!(read_ranges(&table, &lerobot).unwrap(), vec![(1, 0, 2)]);
        std::fs::write(&table, "episode,start,end\n0,0,2\n").unwrap();
        assert!(read_ranges(&table, &lerobot).unwrap_err().to_string().contains("episode 0 is not in the dataset"));
    }

    #[test]
    fn ranges_by_key_or_position_checked_against_the_episodes() {
        let dir = tempfile::tempdir().unwrap();
        let keys = dir.path().join("keys.csv");
        std::fs::write(&keys, "episode,start,end\ndemo_1,0,2\ndemo_0,5,10\n").unwrap();
        assert_eq!(read_ranges(&keys, &entries()).unwrap(), vec![(1, 0, 2), (0, 5, 10)]);
        let positions = dir.path().join("positions.csv");
        std::fs::write(&positions, "episode,start,end\n1,3,5\n").unwrap();
        assert_eq!(read_ranges(&positions, &entries()).unwrap(), vec![(1, 3, 5)]);
        for (body, want) in [
            ("episode,start,end\ndemo_9,0,2\n", "row 1: episode demo_9 is not in the dataset"),
            ("episode,start,end\ndemo_0,0,2\ndemo_1,4,6\n", "row 2: episode demo_1: frames 4..6"),
            ("episode,start,end\ndemo_0,3,3\n", "frames 3..3 are not a range"),
            ("episode,begin,end\ndemo_0,3,4\n", "missing column start"),
            ("episode,start,end\n2,0,1\n", "episode 2 is not a position of the 2 episodes"),
        ] {
            std::fs::write(&keys, body).unwrap();
            let err = read_ranges(&keys, &entries()).unwrap_err().to_string();
            assert!(err.contains(want) && err.contains("keys.csv"), "{err}");
        }
    }
}
