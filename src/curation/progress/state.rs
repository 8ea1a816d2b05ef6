//! The robot's proprioceptive state as a second input of the progress predictor.
//!
//! The reference watches one camera only, because OXE's state vectors differ from robot to
//! robot. A model trained on one dataset has no such problem, and the state says directly what
//! the camera shows only through a small learned embedding: how far the arm moved between the
//! two frames. A pause is zero motion, a back-and-forth a net motion far smaller than the time
//! gap suggests. The state is normalised per dimension with the training dataset's statistics,
//! which the model keeps, so that a saved model scores another dataset on the same scale.

use scizor_episode::{Column, DriverError, FeatureKind, Source};

/// Which state keys feed the model, with their per-dimension normalisation.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StateInput {
    pub keys: Vec<String>,
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl StateInput {
    pub fn dims(&self) -> usize {
        self.mean.len()
    }
}

/// What `--progress-state` asked for.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StateChoice {
    /// The robot state and gripper the input's driver names (`DatasetInfo::roles`: robomimic's
    /// end-effector position and gripper joints, LeRobot's and RLDS's state vector); none when
    /// it names none.
    #[default]
    Auto,
    None,
    Keys(Vec<String>),
}

impl std::str::FromStr for StateChoice {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        match text {
            "auto" => Ok(Self::Auto),
            "none" => Ok(Self::None),
            keys => {
                let keys: Vec<String> =
                    keys.split(',').map(str::trim).filter(|k| !k.is_empty()).map(String::from).collect();
                if keys.is_empty() {
                    Err("expected auto, none or a comma-separated list of state keys".into())
                } else {
                    Ok(Self::Keys(keys))
                }
            }
        }
    }
}

/// The dataset's numeric features, the only ones a state can come from.
fn numeric_features(source: &dyn Source) -> Vec<&str> {
    source.info().features.iter().filter(|f| f.kind == FeatureKind::Numeric).map(|f| f.key.as_str()).collect()
}

/// The keys `choice` names for this dataset.
pub fn resolve_keys(source: &dyn Source, choice: &StateChoice) -> Vec<String> {
    let features = numeric_features(source);
    let numeric = |key: &str| features.contains(&key);
    match choice {
        StateChoice::None => Vec::new(),
        StateChoice::Keys(keys) => keys.clone(),
        StateChoice::Auto => {
            // The parts the driver names, where they are numeric features.
            let roles = &source.info().roles;
            roles.state.iter().chain(&roles.gripper).filter(|k| numeric(k)).cloned().collect()
        }
    }
}

/// Every episode's state, the keys' values of each step concatenated: [episode][frame][dim].
pub fn read_states(source: &dyn Source, keys: &[String]) -> Result<Vec<Vec<Vec<f32>>>, DriverError> {
    let numeric = numeric_features(source);
    if let Some(missing) = keys.iter().find(|k| !numeric.contains(&k.as_str())) {
        return Err(DriverError::new(
            &source.info().path,
            format!(
                "the progress model's state is not a numeric feature of this dataset (it has: {})",
                numeric.join(", ")
            ),
        )
        .key(missing));
    }
    let names: Vec<&str> = keys.iter().map(String::as_str).collect();
    // Values a step, fixed by the first episode: every episode must agree (an HDF5 demo can
    // store its own shape).
    let mut width: Option<usize> = None;
    (0..source.episodes().len())
        .map(|index| {
            crate::supervise::reading_episode(&source.episodes()[index].key);
            let episode = source.read_columns(index, &names)?;
            let episode_key = &source.episodes()[index].key;
            let mut rows: Vec<Vec<f32>> = Vec::new();
            for key in keys {
                let Some(Column::Numeric(col)) = episode.steps.get(key) else {
                    return Err(DriverError::new(
                        &source.info().path,
                        "progress state: not a numeric per-step feature",
                    )
                    .episode(episode_key.clone())
                    .key(key));
                };
                let dims = col.step_shape.iter().product::<usize>();
                let values = col.to_f64();
                if rows.is_empty() {
                    rows = vec![Vec::new(); col.len()];
                }
                if col.len() != rows.len() || dims == 0 {
                    return Err(DriverError::new(
                        &source.info().path,
                        format!(
                            "progress state: {} steps of {dims} values, the other keys have {}",
                            col.len(),
                            rows.len()
                        ),
                    )
                    .episode(episode_key.clone())
                    .key(key));
                }
                for (row, step) in rows.iter_mut().zip(values.chunks_exact(dims)) {
                    row.extend(step.iter().map(|v| *v as f32));
                }
            }
            if let Some(row) = rows.first() {
                match width {
                    Some(w) if w != row.len() => {
                        return Err(DriverError::new(
                            &source.info().path,
                            format!("progress state: {} values a step, earlier episodes have {w}", row.len()),
                        )
                        .episode(episode_key.clone())
                        .key(keys.join(",")));
                    }
                    _ => width = Some(row.len()),
                }
            }
            if let Some(bad) = rows.iter().flatten().find(|v| !v.is_finite()) {
                return Err(DriverError::new(
                    &source.info().path,
                    format!("progress state: non-finite value {bad} (--progress-state none scores without the state)"),
                )
                .episode(episode_key.clone())
                .key(keys.join(",")));
            }
            Ok(rows)
        })
        .collect()
}

/// Per-dimension mean and standard deviation over every step (a constant dimension gets std
/// 1, so that it normalises to zero rather than to infinity).
pub fn statistics(keys: Vec<String>, states: &[Vec<Vec<f32>>]) -> StateInput {
    let dims = states.iter().flatten().next().map_or(0, Vec::len);
    let (mut sum, mut square) = (vec![0f64; dims], vec![0f64; dims]);
    let mut count = 0f64;
    for row in states.iter().flatten() {
        for (d, v) in row.iter().enumerate() {
            sum[d] += *v as f64;
            square[d] += (*v as f64) * (*v as f64);
        }
        count += 1.0;
    }
    let count = count.max(1.0);
    let mean: Vec<f64> = sum.iter().map(|s| s / count).collect();
    let std = square
        .iter()
        .zip(&mean)
        .map(|(sq, m)| {
            let s = (sq / count - m * m).max(0.0).sqrt();
            if s > 1e-8 {
                s as f32
            } else {
                1.0
            }
        })
        .collect();
    StateInput { keys, mean: mean.into_iter().map(|m| m as f32).collect(), std }
}

/// States normalised in place with `input`'s statistics.
pub fn normalise(states: &mut [Vec<Vec<f32>>], input: &StateInput) {
    for row in states.iter_mut().flatten() {
        for ((v, m), s) in row.iter_mut().zip(&input.mean).zip(&input.std) {
            *v = (*v - m) / s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_normalise_each_dimension() {
        let states = vec![vec![vec![1.0, 5.0], vec![3.0, 5.0]], vec![vec![5.0, 5.0]]];
        let input = statistics(vec!["s".into()], &states);
        assert_eq!(input.mean, vec![3.0, 5.0]);
        assert!((input.std[0] - (8.0f32 / 3.0).sqrt()).abs() < 1e-6);
        assert_eq!(input.std[1], 1.0, "a constant dimension keeps std 1");
        let mut normalised = states.clone();
        normalise(&mut normalised, &input);
        assert!((normalised[0][0][0] + 1.2247449).abs() < 1e-5);
        assert_eq!(normalised[1][0][1], 0.0);
    }

    #[test]
    fn choices_parse() {
        assert_eq!("auto".parse::<StateChoice>().unwrap(), StateChoice::Auto);
        assert_eq!("none".parse::<StateChoice>().unwrap(), StateChoice::None);
        assert_eq!("a, b".parse::<StateChoice>().unwrap(), StateChoice::Keys(vec!["a".into(), "b".into()]));
        assert!(",".parse::<StateChoice>().is_err());
    }
}
