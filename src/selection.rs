//! Episode selection (`--episodes`, `--exclude-episodes`, `--min-length`, `--filter-key`,
//! `--task`): which whole episodes of a Source a command works on. Everything is checked
//! against the dataset before anything is written, so a list naming an episode that is not
//! there is an error, never an empty output.

use scizor_episode::{DriverError, EpisodeEntry, Source};

use crate::error::Error;

/// A length in frames, or in seconds at the dataset's control frequency (`2.5s`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MinLength {
    Frames(usize),
    Seconds(f64),
}

impl std::str::FromStr for MinLength {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let bad = || format!("{text:?}: expected a number of frames (120) or seconds (2.5s)");
        match text.strip_suffix('s') {
            Some(seconds) => {
                let v: f64 = seconds.trim().parse().map_err(|_| bad())?;
                if v.is_finite() && v >= 0.0 {
                    Ok(Self::Seconds(v))
                } else {
                    Err(bad())
                }
            }
            None => text.trim().parse().map(Self::Frames).map_err(|_| bad()),
        }
    }
}

/// What the selection flags asked for; every part narrows the episodes further.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Selection {
    #[serde(skip_serializing_if = "Option::is_none")]
    pub episodes: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exclude_episodes: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_length: Option<MinLength>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub filter_key: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
}

fn dataset_error(source: &dyn Source, message: impl Into<String>) -> Error {
    Error::Driver(DriverError::new(&source.info().path, message.into()))
}

impl Selection {
    pub fn is_empty(&self) -> bool {
        *self == Selection::default()
    }

    /// Per episode of `source`: whether it is selected. An error names what does not exist.
    pub fn resolve(&self, source: &dyn Source) -> Result<Vec<bool>, Error> {
        let n = source.episodes().len();
        let mut chosen = vec![true; n];
        if let Some(list) = &self.episodes {
            let listed = episode_list(source, list, "--episodes")?;
            chosen.iter_mut().enumerate().for_each(|(i, c)| *c &= listed.contains(&i));
        }
        if let Some(list) = &self.exclude_episodes {
            for i in episode_list(source, list, "--exclude-episodes")? {
                chosen[i] = false;
            }
        }
        if let Some(min) = self.min_length {
            let frames = match min {
                MinLength::Frames(f) => f as f64,
                MinLength::Seconds(s) => {
                    let fps = source.info().fps.ok_or_else(|| {
                        dataset_error(
                            source,
                            "--min-length in seconds: the dataset has no control frequency; give frames",
                        )
                    })?;
                    s * fps
                }
            };
            for (c, e) in chosen.iter_mut().zip(source.episodes()) {
                *c &= e.len as f64 + 1e-9 >= frames;
            }
        }
        if let Some(name) = &self.filter_key {
            let members = source.subset(name)?.ok_or_else(|| {
                let names: Vec<&str> = source.info().subsets.iter().map(|(k, _)| k.as_str()).collect();
                dataset_error(
                    source,
                    format!(
                        "--filter-key {name}: no such filter key or split (it has: {})",
                        if names.is_empty() { "none".to_string() } else { names.join(", ") }
                    ),
                )
            })?;
            chosen.iter_mut().enumerate().for_each(|(i, c)| *c &= members.contains(&i));
        }
        if let Some(text) = &self.task {
            let want = text.to_lowercase();
            let mut any_task = false;
            for (i, c) in chosen.iter_mut().enumerate() {
                let tasks = source.episode_tasks(i)?;
                any_task |= !tasks.is_empty();
                *c &= tasks.iter().any(|t| t.to_lowercase().contains(&want));
            }
            if !any_task {
                return Err(dataset_error(
                    source,
                    format!("--task {text:?}: the dataset stores no task or instruction"),
                ));
            }
        }
        if !chosen.contains(&true) {
            return Err(dataset_error(
                source,
                format!("the episode selection ({}) selects no episode", self.describe()),
            ));
        }
        Ok(chosen)
    }

    fn describe(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// How numbers name episodes: by key where every key is a number (LeRobot's episode_index),
/// else by position from 0 in the dataset's order. `--episodes` and `--remove-frames` read
/// numbers this way. Built once per list or table, so a long range or table is one lookup a
/// number.
pub struct EpisodeNumbers {
    /// Key number -> position, when every key is a number.
    by_key: Option<std::collections::HashMap<u64, usize>>,
    count: usize,
}

impl EpisodeNumbers {
    pub fn new(episodes: &[EpisodeEntry]) -> Self {
        let mut by_key = std::collections::HashMap::new();
        let all_numbers = episodes.iter().enumerate().all(|(i, e)| match e.key.parse::<u64>() {
            Ok(n) => {
                by_key.entry(n).or_insert(i); // the first of equal keys, as a scan finds it
                true
            }
            Err(_) => false,
        });
        Self { by_key: (all_numbers && !episodes.is_empty()).then_some(by_key), count: episodes.len() }
    }

    /// The position of the episode `n` names.
    pub fn get(&self, n: u64) -> Option<usize> {
        match &self.by_key {
            Some(by_key) => by_key.get(&n).copied(),
            None => usize::try_from(n).ok().filter(|i| *i < self.count),
        }
    }

    /// Whether numbers are keys (else positions).
    pub fn are_keys(&self) -> bool {
        self.by_key.is_some()
    }
}

/// `--episodes 0-9,demo_12`: keys, numbers and inclusive ranges of numbers. A number is an
/// episode key where every key is a number (LeRobot's episode_index), else a position from 0
/// in the dataset's order; an item that is exactly a key is that key (RLDS keys hold dashes).
pub fn episode_list(source: &dyn Source, list: &str, flag: &str) -> Result<Vec<usize>, Error> {
    let episodes = source.episodes();
    let numbers = EpisodeNumbers::new(episodes);
    let by_number = |n: u64| -> Result<usize, Error> {
        numbers.get(n).ok_or_else(|| {
            dataset_error(
                source,
                if numbers.are_keys() {
                    format!("{flag}: episode {n} is not in the dataset")
                } else {
                    format!(
                        "{flag}: episode {n} is past the last of {} episodes (numbers count from 0)",
                        episodes.len()
                    )
                },
            )
        })
    };
    let mut out = Vec::new();
    for item in list.split(',').map(str::trim).filter(|i| !i.is_empty()) {
        if let Some(i) = episodes.iter().position(|e| e.key == item) {
            out.push(i);
            continue;
        }
        let range = item
            .split_once('-')
            .and_then(|(a, b)| Some((a.trim().parse::<u64>().ok()?, b.trim().parse::<u64>().ok()?)));
        match (range, item.parse::<u64>()) {
            (Some((a, b)), _) if a <= b => {
                for n in a..=b {
                    out.push(by_number(n)?);
                }
            }
            (_, Ok(n)) => out.push(by_number(n)?),
            _ => {
                return Err(dataset_error(source, format!("{flag}: episode {item} is not in the dataset")));
            }
        }
    }
    if out.is_empty() {
        return Err(dataset_error(source, format!("{flag}: the list {list:?} names no episode")));
    }
    Ok(out)
}
