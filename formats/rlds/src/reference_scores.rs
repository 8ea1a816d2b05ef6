//! SCIZOR's suboptimality files for OXE datasets (scizor-method.md §9), so scores made by the
//! reference code are read and ours are read by its Octo fork:
//!
//! - `<score_dir>/<dataset>/scores.npy`: one float per transition, episodes concatenated;
//! - `<score_dir>/<dataset>/traj_meta.pkl`: `{'traj_meta': {tfds_id (bytes): {'start': int,
//!   'end': int, 'language_instruction': bytes}}}`, `scores[start:end]` being the episode.
//!
//! With the data_dir as score_dir, the files sit in the dataset's name folder beside its
//! version folders, where TFDS does not look.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use scizor_episode::DriverError;
use serde_pickle::{HashableValue, Value};

pub const SCORES_FILE: &str = "scores.npy";
pub const TRAJ_META_FILE: &str = "traj_meta.pkl";

/// Per-episode suboptimality keyed by tfds_id.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReferenceScores {
    pub by_id: HashMap<String, Vec<f64>>,
}

/// One episode to write: its tfds_id, scores and instruction.
pub struct ScoredEpisode {
    pub tfds_id: String,
    pub scores: Vec<f64>,
    pub language_instruction: String,
}

/// Reads the pair from `dir`; `Ok(None)` when `scores.npy` is not there.
pub fn read(dir: &Path) -> Result<Option<ReferenceScores>, DriverError> {
    let scores_path = dir.join(SCORES_FILE);
    if !scores_path.is_file() {
        return Ok(None);
    }
    let meta_path = dir.join(TRAJ_META_FILE);
    let bytes = std::fs::read(&scores_path).map_err(|e| DriverError::new(&scores_path, format!("cannot read: {e}")))?;
    let scores = read_npy(&scores_path, &bytes)?;
    let meta = std::fs::read(&meta_path).map_err(|e| {
        DriverError::new(
            &meta_path,
            format!("cannot read ({e}); scores.npy needs it to say which rows are which episode"),
        )
    })?;
    let ranges = read_traj_meta(&meta).map_err(|m| DriverError::new(&meta_path, m))?;
    let mut by_id = HashMap::new();
    for (id, start, end) in ranges {
        let slice = scores.get(start..end).ok_or_else(|| {
            DriverError::new(
                &meta_path,
                format!("rows [{start}, {end}) lie outside scores.npy ({} rows)", scores.len()),
            )
            .episode(id.clone())
        })?;
        by_id.insert(id, slice.to_vec());
    }
    Ok(Some(ReferenceScores { by_id }))
}

/// Writes the pair into `dir` (created), episodes in the given order.
pub fn write(dir: &Path, episodes: &[ScoredEpisode]) -> Result<(), DriverError> {
    std::fs::create_dir_all(dir).map_err(|e| DriverError::new(dir, format!("cannot create: {e}")))?;
    let mut all = Vec::new();
    let mut meta = BTreeMap::new();
    for episode in episodes {
        let start = all.len() as i64;
        all.extend_from_slice(&episode.scores);
        let mut entry = BTreeMap::new();
        entry.insert(HashableValue::String("start".into()), Value::I64(start));
        entry.insert(HashableValue::String("end".into()), Value::I64(all.len() as i64));
        entry.insert(
            HashableValue::String("language_instruction".into()),
            Value::Bytes(episode.language_instruction.clone().into_bytes()),
        );
        meta.insert(HashableValue::Bytes(episode.tfds_id.clone().into_bytes()), Value::Dict(entry));
    }
    let mut top = BTreeMap::new();
    top.insert(HashableValue::String("traj_meta".into()), Value::Dict(meta));
    let pickle = serde_pickle::value_to_vec(&Value::Dict(top), serde_pickle::SerOptions::new())
        .map_err(|e| DriverError::new(dir.join(TRAJ_META_FILE), format!("cannot encode: {e}")))?;
    let write = |name: &str, bytes: &[u8]| {
        let path = dir.join(name);
        std::fs::write(&path, bytes).map_err(|e| DriverError::new(&path, format!("cannot write: {e}")))
    };
    write(SCORES_FILE, &write_npy(&all))?;
    write(TRAJ_META_FILE, &pickle)
}

/// A 1-D little-endian float64 array in NPY format 1.0.
pub fn write_npy(values: &[f64]) -> Vec<u8> {
    scizor_episode::npy::write(values, &[values.len()])
}

/// A 1-D float64 or float32 array (C order, little-endian), as the reference writes it.
pub fn read_npy(path: &Path, bytes: &[u8]) -> Result<Vec<f64>, DriverError> {
    let (dims, values) = scizor_episode::npy::read(path, bytes)?;
    match dims[..] {
        [_] => Ok(values),
        _ => Err(DriverError::new(path, format!("scores.npy must be 1-D, its shape is {dims:?}"))),
    }
}

/// `(tfds_id, start, end)` of every episode in traj_meta.pkl.
fn read_traj_meta(bytes: &[u8]) -> Result<Vec<(String, usize, usize)>, String> {
    let value = serde_pickle::value_from_slice(bytes, serde_pickle::DeOptions::new())
        .map_err(|e| format!("not a pickle: {e}"))?;
    let Value::Dict(top) = value else { return Err("not a dict".into()) };
    let meta = top
        .iter()
        .find(|(k, _)| {
            matches!(k, HashableValue::String(s) if s == "traj_meta")
                || matches!(k, HashableValue::Bytes(b) if b == b"traj_meta")
        })
        .map(|(_, v)| v)
        .ok_or("no 'traj_meta' entry")?;
    let Value::Dict(meta) = meta else { return Err("'traj_meta' is not a dict".into()) };
    let as_int = |v: Option<&Value>, what: &str, id: &str| -> Result<usize, String> {
        match v {
            Some(Value::I64(n)) if *n >= 0 => Ok(*n as usize),
            _ => Err(format!("episode {id}: `{what}` is not a non-negative int")),
        }
    };
    let mut out = Vec::new();
    for (key, entry) in meta {
        let id = match key {
            HashableValue::Bytes(b) => {
                String::from_utf8(b.clone()).map_err(|_| "a tfds_id is not UTF-8".to_string())?
            }
            HashableValue::String(s) => s.clone(),
            other => return Err(format!("a key is {other:?}, not a tfds_id")),
        };
        let Value::Dict(entry) = entry else { return Err(format!("episode {id}: not a dict")) };
        let get = |name: &str| {
            entry
                .get(&HashableValue::String(name.into()))
                .or_else(|| entry.get(&HashableValue::Bytes(name.as_bytes().to_vec())))
        };
        let start = as_int(get("start"), "start", &id)?;
        let end = as_int(get("end"), "end", &id)?;
        if end < start {
            return Err(format!("episode {id}: end {end} before start {start}"));
        }
        out.push((id, start, end));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trips_and_rejects_other_shapes() {
        let values = [0.25, -1.0, f64::NAN, 3.5];
        let bytes = write_npy(&values);
        assert_eq!((10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize) % 64, 0, "header aligned to 64");
        let back = read_npy(Path::new("scores.npy"), &bytes).unwrap();
        assert_eq!(back[0], 0.25);
        assert!(back[2].is_nan());
        assert_eq!(back.len(), 4);
        let header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 1), }\n";
        let mut two_d = b"\x93NUMPY\x01\x00".to_vec();
        two_d.extend_from_slice(&(header.len() as u16).to_le_bytes());
        two_d.extend_from_slice(header.as_bytes());
        two_d.extend_from_slice(&1.0f64.to_le_bytes());
        let err = read_npy(Path::new("scores.npy"), &two_d).unwrap_err();
        assert!(err.message.contains("1-D"), "{err}");
    }

    #[test]
    fn written_files_read_back_by_tfds_id() {
        let dir = tempfile::tempdir().unwrap();
        let episodes = vec![
            ScoredEpisode {
                tfds_id: "d-train.tfrecord-00000-of-00001__0".into(),
                scores: vec![0.1, 0.2],
                language_instruction: "pick".into(),
            },
            ScoredEpisode {
                tfds_id: "d-train.tfrecord-00000-of-00001__1".into(),
                scores: vec![0.3, 0.4, 0.5],
                language_instruction: String::new(),
            },
        ];
        write(dir.path(), &episodes).unwrap();
        let read = read(dir.path()).unwrap().unwrap();
        assert_eq!(read.by_id["d-train.tfrecord-00000-of-00001__1"], vec![0.3, 0.4, 0.5]);
        assert_eq!(read.by_id.len(), 2);
        assert!(super::read(&dir.path().join("absent")).unwrap().is_none());
    }
}
