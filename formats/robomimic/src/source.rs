//! Reading a robomimic file: dataset info, the demo list, materialised episodes and the
//! SCIZOR scores a file may carry (`subop_score`, `max_sim`, `max_sim_idx`).

use std::any::Any;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hdf5::{File, Group};
use scizor_episode::ChunkSimilarity;
use scizor_episode::{
    ActionConvention, ActionInfo, AttrValue, Column, DatasetInfo, DriverError, Episode, EpisodeEntry, EpisodeScores,
    FeatureInfo, FeatureKind, FeatureRoles, NumericColumn, Provenance, Source,
};

use crate::h5;
use crate::layout::{self, h5_error, Demo, Member, Role};

/// Chunk cache per open file: large enough to hold a row of chunks of an image dataset, so
/// a row range that straddles chunks decompresses each chunk once.
const CHUNK_CACHE_BYTES: usize = 64 << 20;
const CHUNK_CACHE_SLOTS: usize = 100_003;

pub struct RobomimicSource {
    pub(crate) path: PathBuf,
    pub(crate) file: File,
    pub(crate) demos: Vec<Demo>,
    /// Members of /data that are not demo groups, copied verbatim by writers.
    pub(crate) data_extras: Vec<String>,
    entries: Vec<EpisodeEntry>,
    info: DatasetInfo,
}

pub(crate) fn open_file(path: &Path) -> Result<File, DriverError> {
    File::with_options()
        .with_fapl(|p| p.chunk_cache(CHUNK_CACHE_SLOTS, CHUNK_CACHE_BYTES, 1.0))
        .open(path)
        .map_err(|e| DriverError::new(path, format!("cannot open as HDF5 (truncated or not an HDF5 file?): {e}")))
}

impl RobomimicSource {
    pub fn open(path: &Path) -> Result<Self, DriverError> {
        let file = open_file(path)?;
        let data = file
            .group("data")
            .map_err(|_| DriverError::new(path, "no /data group: not a robomimic-layout file").key("data"))?;
        let (demos, data_extras) = layout::list_demos(path, &data)?;
        let entries = demos.iter().map(|d| EpisodeEntry { key: d.name.clone(), len: d.num_samples }).collect();
        let env_args = h5::read_string_attr(&data, "env_args").ok();
        let (fps, fps_source) = layout::control_frequency(env_args.as_deref());
        let features = match demos.first() {
            Some(first) => describe_features(
                path,
                first,
                &data.group(&first.name).map_err(|e| h5_error(path, "opening demo", e))?,
            )?,
            None => vec![],
        };
        let roles = roles(&features);
        let info = DatasetInfo {
            format: "robomimic".into(),
            path: path.to_path_buf(),
            name: path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
            fps: Some(fps),
            fps_source,
            features,
            attributes: read_attributes(&data),
            subsets: read_masks(path, &file)?.into_iter().map(|(k, v)| (k, v.len())).collect(),
            size_bytes: std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
            // robomimic's actions are robosuite OSC_POSE deltas (format-robomimic-hdf5.md §5).
            action: Some(ActionInfo { key: "actions".into(), convention: ActionConvention::OscPoseDelta }),
            topics: Vec::new(),
            roles,
        };
        Ok(Self { path: path.to_path_buf(), file, demos, data_extras, entries, info })
    }

    pub(crate) fn demo_group(&self, index: usize) -> Result<(&Demo, Group), DriverError> {
        let demo = self.demos.get(index).ok_or_else(|| DriverError::new(&self.path, format!("no episode {index}")))?;
        let group = self
            .file
            .group(&format!("data/{}", demo.name))
            .map_err(|e| h5_error(&self.path, "opening demo", e).episode(demo.name.clone()))?;
        Ok((demo, group))
    }

    pub(crate) fn members(&self, index: usize) -> Result<(Vec<Member>, Vec<String>), DriverError> {
        let (demo, group) = self.demo_group(index)?;
        layout::walk_demo(&self.path, demo, &group)
    }
}

/// Filter keys and the demo names each lists, in file order.
pub(crate) fn read_masks(path: &Path, file: &File) -> Result<Vec<(String, Vec<String>)>, DriverError> {
    let Ok(mask) = file.group("mask") else { return Ok(vec![]) };
    let names = mask.member_names().map_err(|e| h5_error(path, "listing /mask", e))?;
    let mut out = Vec::new();
    for name in names {
        let ds =
            mask.dataset(&name).map_err(|e| h5_error(path, "opening filter key", e).key(format!("mask/{name}")))?;
        let demos = h5::read_string_array(&ds)
            .map_err(|e| DriverError::new(path, e.to_string()).key(format!("mask/{name}")))?;
        out.push((name, demos));
    }
    Ok(out)
}

fn describe_features(path: &Path, demo: &Demo, group: &Group) -> Result<Vec<FeatureInfo>, DriverError> {
    let (members, _) = layout::walk_demo(path, demo, group)?;
    Ok(members
        .iter()
        .filter(|m| m.role == Role::PerStep)
        .map(|m| {
            let dtype = h5::neutral_dtype(&m.dataset);
            let step_shape = m.shape[1..].to_vec();
            let is_image =
                dtype == Some(scizor_episode::DType::U8) && step_shape.len() == 3 && matches!(step_shape[2], 1 | 3 | 4);
            let storage = h5::storage(&m.dataset);
            let mut parts = Vec::new();
            if let Some(chunks) = &storage.chunks {
                parts.push(format!("chunks {chunks:?}"));
            }
            parts.extend(storage.filters);
            FeatureInfo {
                key: m.path.clone(),
                kind: match (is_image, dtype) {
                    (true, _) => FeatureKind::RawImage,
                    (false, Some(_)) => FeatureKind::Numeric,
                    (false, None) => FeatureKind::Text,
                },
                dtype,
                step_shape,
                storage: if parts.is_empty() { None } else { Some(parts.join(", ")) },
            }
        })
        .collect())
}

/// Attributes as neutral values, for `info` and the neutral model. Types without a neutral
/// spelling are described, and still travel byte-exactly on the native copy path.
pub(crate) fn read_attributes(loc: &hdf5::Location) -> Vec<(String, AttrValue)> {
    use hdf5::types::TypeDescriptor as T;
    let mut out = Vec::new();
    for name in loc.attr_names().unwrap_or_default() {
        let Ok(attr) = loc.attr(&name) else { continue };
        let descriptor = attr.dtype().ok().and_then(|t| t.to_descriptor().ok());
        let scalar = attr.shape().iter().product::<usize>() == 1;
        let value = match descriptor {
            Some(T::Integer(_) | T::Unsigned(_)) if scalar => attr
                .read_scalar::<i64>()
                .ok()
                .map(AttrValue::Int)
                .or_else(|| attr.read_raw::<i64>().ok().and_then(|v| v.first().copied()).map(AttrValue::Int)),
            Some(T::Integer(_) | T::Unsigned(_)) => attr.read_raw::<i64>().ok().map(AttrValue::IntArray),
            Some(T::Float(_)) if scalar => {
                attr.read_raw::<f64>().ok().and_then(|v| v.first().copied()).map(AttrValue::Float)
            }
            Some(T::Float(_)) => attr.read_raw::<f64>().ok().map(AttrValue::FloatArray),
            Some(T::VarLenUnicode | T::VarLenAscii | T::FixedAscii(_) | T::FixedUnicode(_)) if scalar => {
                h5::read_string_attr(loc, &name).ok().map(AttrValue::Text)
            }
            Some(other) => Some(AttrValue::Opaque(format!("{other:?}"))),
            None => Some(AttrValue::Opaque("unknown type".into())),
        };
        out.push((name, value.unwrap_or(AttrValue::Opaque("unreadable".into()))));
    }
    out
}

impl Source for RobomimicSource {
    fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// A filter key of `/mask`: its demo names, in the file's episode order.
    fn subset(&self, name: &str) -> Result<Option<Vec<usize>>, DriverError> {
        let masks = read_masks(&self.path, &self.file)?;
        let Some((_, members)) = masks.into_iter().find(|(key, _)| key == name) else { return Ok(None) };
        Ok(Some((0..self.entries.len()).filter(|i| members.contains(&self.entries[*i].key)).collect()))
    }

    fn episodes(&self) -> &[EpisodeEntry] {
        &self.entries
    }

    fn read_episode(&self, index: usize) -> Result<Episode, DriverError> {
        let (demo, group) = self.demo_group(index)?;
        let (members, _) = layout::walk_demo(&self.path, demo, &group)?;
        let mut steps = BTreeMap::new();
        let mut values = BTreeMap::new();
        for m in members {
            let locate = |e: h5::RawError| {
                DriverError::new(&self.path, e.to_string()).episode(demo.name.clone()).key(m.path.clone())
            };
            if h5::neutral_dtype(&m.dataset).is_none() {
                if m.role == Role::PerStep && m.shape.len() == 1 {
                    steps.insert(m.path.clone(), Column::Text(h5::read_string_array(&m.dataset).map_err(locate)?));
                }
                continue;
            }
            let (dtype, data) = h5::read_numeric(&m.dataset).map_err(locate)?;
            match m.role {
                Role::PerStep => {
                    steps.insert(
                        m.path.clone(),
                        Column::Numeric(NumericColumn::new(dtype, m.shape[1..].to_vec(), data)),
                    );
                }
                Role::PerEpisode | Role::PerChunk => {
                    values.insert(m.path.clone(), NumericColumn::new(dtype, m.shape.clone(), data));
                }
            }
        }
        Ok(Episode {
            key: demo.name.clone(),
            len: demo.num_samples,
            steps,
            values,
            attributes: read_attributes(&group).into_iter().collect(),
            provenance: Provenance {
                source_file: self.path.clone(),
                source_key: demo.name.clone(),
                source_start: 0,
                source_end: demo.num_samples,
            },
            fps: self.info.fps,
            timestamps: None,
        })
    }

    fn read_columns(&self, index: usize, keys: &[&str]) -> Result<Episode, DriverError> {
        let (demo, group) = self.demo_group(index)?;
        let mut steps = BTreeMap::new();
        for key in keys {
            let ds = group.dataset(key).map_err(|e| {
                h5_error(&self.path, "no such dataset", e).episode(demo.name.clone()).key(key.to_string())
            })?;
            let shape = ds.shape();
            if shape.first() != Some(&demo.num_samples) {
                return Err(DriverError::new(
                    &self.path,
                    format!("has {:?} rows but num_samples is {}", shape.first(), demo.num_samples),
                )
                .episode(demo.name.clone())
                .key(key.to_string()));
            }
            let (dtype, data) = h5::read_numeric(&ds).map_err(|e| {
                DriverError::new(&self.path, e.to_string()).episode(demo.name.clone()).key(key.to_string())
            })?;
            steps.insert(key.to_string(), Column::Numeric(NumericColumn::new(dtype, shape[1..].to_vec(), data)));
        }
        Ok(Episode { key: demo.name.clone(), len: demo.num_samples, steps, fps: self.info.fps, ..Default::default() })
    }

    fn native_scores(&self, index: usize) -> Result<Option<EpisodeScores>, DriverError> {
        let (demo, group) = self.demo_group(index)?;
        let at =
            |key: &str, msg: String| DriverError::new(&self.path, msg).episode(demo.name.clone()).key(key.to_string());
        let subop = match group.dataset("subop_score") {
            Ok(ds) => {
                let values: Vec<f64> = ds.read_raw().map_err(|e| at("subop_score", format!("not numeric: {e}")))?;
                if values.len() != demo.num_samples {
                    return Err(at(
                        "subop_score",
                        format!("has {} values but the demo has {} steps", values.len(), demo.num_samples),
                    ));
                }
                Some(values)
            }
            Err(_) => None,
        };
        let dedup = match (group.dataset("max_sim"), group.dataset("max_sim_idx")) {
            (Ok(sim), Ok(idx)) => {
                let sims: Vec<f64> = sim.read_raw().map_err(|e| at("max_sim", format!("not numeric: {e}")))?;
                let shape = idx.shape();
                if shape.len() != 2 || shape[1] != 2 || shape[0] != sims.len() {
                    return Err(at(
                        "max_sim_idx",
                        format!(
                            "shape {shape:?} does not match max_sim ({} chunks): expected ({}, 2)",
                            sims.len(),
                            sims.len()
                        ),
                    ));
                }
                let ranges: Vec<i64> = idx.read_raw().map_err(|e| at("max_sim_idx", format!("not integer: {e}")))?;
                let mut chunks = Vec::with_capacity(sims.len());
                for (row, sim) in ranges.chunks_exact(2).zip(sims) {
                    let (start, end) = (row[0], row[1]);
                    if start < 0 || end <= start || end as usize > demo.num_samples {
                        return Err(at(
                            "max_sim_idx",
                            format!("chunk [{start}, {end}) is outside the demo's {} steps", demo.num_samples),
                        ));
                    }
                    chunks.push(ChunkSimilarity { start: start as usize, end: end as usize, max_sim: sim });
                }
                chunks.sort_by_key(|c| c.start);
                Some(chunks)
            }
            (Ok(_), Err(_)) => return Err(at("max_sim_idx", "max_sim is present but max_sim_idx is missing".into())),
            _ => None,
        };
        if subop.is_none() && dedup.is_none() {
            return Ok(None);
        }
        Ok(Some(EpisodeScores { subop, dedup_chunks: dedup }))
    }

    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// robomimic's parts: the reference watches `agentview_image` (else the first camera under
/// `obs/`); the robosuite end-effector position and gripper joints are the state, where both
/// are there.
fn roles(features: &[FeatureInfo]) -> FeatureRoles {
    FeatureRoles::robosuite(features, "obs/").unwrap_or_else(|| FeatureRoles {
        camera: FeatureRoles::robosuite_camera(features, "obs/"),
        ..Default::default()
    })
}
