//! Writing robomimic HDF5 from any Source, through the neutral model.
//!
//! A robomimic source is copied natively by `sink.rs` (stored bytes, H5Ocopy); every other
//! format (RLDS, LeRobot, MCAP, ...) arrives here: each segment's source episode is read once
//! with `Source::read_episode`, sliced to `[start, end)` and written as `data/demo_<i>`.
//!
//! What the output holds, and why:
//!
//! * **Names.** Neutral column keys are the source's own names; the shared write plan
//!   (`scizor_episode::write_plan`) reads each for its role and [`robomimic_name`] names the
//!   role in robomimic's words (`observation/<x>` → `obs/<x>`, `action` → `actions`, ...). A
//!   slash makes a group. Two keys landing on one name, or a dataset where another key needs a group, is an
//!   error naming both keys rather than a silent overwrite.
//! * **Numbers** become `[T, ...step_shape]` datasets in the column's dtype; bool is stored as
//!   uint8 (robomimic reads numbers, and h5py's bool enum is awkward elsewhere), float16 is
//!   widened to float32 (exact; the HDF5 bindings here are built without half floats).
//!   `is_terminal` becomes robomimic's `dones` as int64 0 / 1.
//! * **Encoded images** (PNG / JPEG bytes per step) are decoded, because robomimic stores raw
//!   `uint8 [T, H, W, C]` images (format-robomimic-hdf5.md §1). 8-bit images stay uint8 with
//!   their own channel count (1 gray, 2 gray + alpha, 3 RGB, 4 RGBA); 16-bit PNGs (depth)
//!   stay uint16 rather than losing their low byte. Every frame of a column must have the
//!   same size and kind: robomimic holds one array per camera.
//! * **Video frames** are refused: they need a video decoder this driver does not have.
//! * **Text per step** is written as a 1-D dataset of variable-length UTF-8 strings, so
//!   nothing is lost and `RobomimicSource` reads it back as text (robomimic's loaders only
//!   read the keys they are configured with, so the extra dataset is harmless). When a
//!   language column (the write plan's: a text key whose last part contains `lang`,
//!   `instruction` or is `task`) holds one string
//!   for every written step, that string is also stored the way robomimic v0.5 / robocasa
//!   datasets carry language: the demo attribute `ep_meta`, a JSON string `{"lang": ...}`.
//!   An `ep_meta` the source episode already has is kept as it is; without any language,
//!   `SinkOptions::language_instruction` fills it.
//! * **Per-episode values** become datasets under the demo; **attributes** become demo
//!   attributes (int64, float64, UTF-8 strings and 1-D arrays of them); opaque ones (types with
//!   no neutral spelling) are skipped, as are a source's `num_samples` (recomputed) and, on a
//!   cut, its stale `scizor_source_*` provenance.
//! * **Dataset level.** `/data` gets `total` (Σ `num_samples`, int64) and `env_args`, a JSON
//!   string `{"env_name": <source name>, "type": 2, "env_kwargs": {"control_freq": <fps>}}`.
//!   robomimic's `EnvType` is 1 robosuite, 2 gym, 3 iGibson-MOMART; a converted dataset has no
//!   robosuite simulation to rebuild, and type 1 would make robomimic treat it as robosuite
//!   (version checks, `robosuite.make` on rollouts), so it gets 2, robomimic's generic
//!   non-robosuite environment (its `EnvGym.serialize()` has the same three keys). The fps
//!   goes where `RobomimicSource` reads it back from. No `/mask` is written: a Source names
//!   its subsets with counts only, not members.
//! * **Compression.** Per-step datasets are chunked by whole rows (about 1 MiB per chunk, at
//!   least one row) and gzip level 4, images included. robomimic's own writer is uncompressed
//!   unless asked (`--compress`), but decoded images are many times their JPEG size, and a
//!   deflate-chunked output is exactly what the direct chunk engine cuts fast in a later
//!   `prune`. Text, per-episode values and empty datasets are written contiguous, unfiltered.
//! * **Provenance and scores** are recorded by the same code as the native path
//!   (`RobomimicSink::annotate`): `scizor_source_demo` / `_start` / `_end` and
//!   `scizor_sample_mask` with `record_provenance`, scores when a segment carries them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use hdf5::types::VarLenUnicode;
use hdf5::{File, Group, H5Type};
use rayon::prelude::*;
use scizor_episode::write_plan::{name_all, plan_feature, PlannedFeature, Role, WritePlan};
use scizor_episode::{
    AttrValue, Column, DType, DriverError, Episode, FeatureKind, NumericColumn, Segment, Sink, SinkOptions, SinkReport,
    Source,
};

use crate::h5;
use crate::layout::{demo_number, h5_error, PROVENANCE_ATTRS};
use crate::sink::RobomimicSink;

/// gzip level of per-step datasets (robomimic / h5py's `compression="gzip"` default is 4).
pub const GZIP_LEVEL: u8 = 4;
/// Target bytes of one chunk; a chunk always holds whole rows, at least one.
pub const CHUNK_TARGET_BYTES: usize = 1 << 20;
/// robomimic `EnvType.GYM_TYPE`: the generic, non-robosuite environment.
pub const ENV_TYPE_NON_ROBOSUITE: i64 = 2;
/// How robomimic names a planned feature of another format's episode (the roles are the
/// shared write plan's, `scizor_episode::write_plan`):
///
/// * observations → `obs/<x>` (a bare `observation` tensor → `obs/observation`), next
///   observations → `next_obs/<x>`
/// * the action → `actions`, the reward → `rewards`, the terminal flag → `dones` (written as
///   int64 0/1)
/// * RLDS's `is_first` / `is_last` → not written: robomimic has no such datasets, and both are
///   derivable from the demo itself (`is_first` is step 0, `is_last` step `num_samples - 1`)
/// * anything else keeps its path under the demo (`discount`, `language_instruction`,
///   `action_dict/gripper`, `episode_metadata/file_path`), slashes making groups.
pub fn robomimic_name(feature: &PlannedFeature) -> Option<String> {
    let joined = feature.path.join("/");
    Some(match feature.role {
        Role::Boundary => return None,
        Role::Action => "actions".into(),
        Role::Reward => "rewards".into(),
        Role::Terminal => "dones".into(),
        Role::Observation if joined.is_empty() => "obs/observation".into(),
        Role::Observation => format!("obs/{joined}"),
        Role::NextObservation => format!("next_obs/{joined}"),
        // The key as it is: an unusable HDF5 path (`a//b`) is refused when the demo is planned.
        Role::Language | Role::Other => feature.source_key.clone(),
    })
}

/// The robomimic name of a neutral column key, or None for a key that is not written (see
/// [`robomimic_name`]).
pub fn robomimic_key(key: &str) -> Option<String> {
    robomimic_name(&plan_feature(key, FeatureKind::Numeric))
}

/// Writes a robomimic file from segments of any Source.
pub struct NeutralSink {
    path: PathBuf,
    file: File,
    data: Group,
    options: SinkOptions,
    /// What the source's episodes become (roles, the language): the shared write plan.
    plan: WritePlan,
    /// The source's path, for errors about its content when an episode names no file.
    source_path: PathBuf,
    /// Output demos keep the source episode keys (`keep_episode_keys` and every source key
    /// already a robomimic `demo_<int>` name); otherwise demos are numbered afresh.
    keep_names: bool,
    demos: usize,
    total: i64,
}

impl NeutralSink {
    pub fn create(path: &Path, source: &dyn Source, options: &SinkOptions) -> Result<Self, DriverError> {
        let fail = |what: &str, e: &dyn std::fmt::Display| h5_error(path, what, e);
        let info = source.info();
        let file = File::create(path).map_err(|e| fail("cannot create the output", &e))?;
        let data = file.create_group("data").map_err(|e| fail("creating /data", &e))?;
        let env_args = env_args(&info.name, info.fps);
        h5::write_string_attr(&data, "env_args", &env_args).map_err(|e| fail("writing env_args", &e).key("data"))?;
        let keep_names = options.keep_episode_keys && source.episodes().iter().all(|e| demo_number(&e.key).is_some());
        Ok(Self {
            path: path.to_path_buf(),
            file,
            data,
            options: options.clone(),
            plan: WritePlan::new(info, options),
            source_path: info.path.clone(),
            keep_names,
            demos: 0,
            total: 0,
        })
    }

    /// Writes one segment of an episode already read, as the demo `name`.
    fn write_demo(&self, episode: &Episode, segment: &Segment, name: &str) -> Result<(), DriverError> {
        let source_file = if episode.provenance.source_file.as_os_str().is_empty() {
            self.source_path.as_path()
        } else {
            episode.provenance.source_file.as_path()
        };
        let at_source = |key: &str, message: String| {
            DriverError::new(source_file, format!("writing {name}: {message}"))
                .episode(episode.key.clone())
                .key(key.to_string())
        };
        let at_output = |key: &str, what: &str, e: &dyn std::fmt::Display| {
            h5_error(&self.path, what, e).episode(name.to_string()).key(key.to_string())
        };

        let (start, end) = (segment.start, segment.end);
        if start > end || end > episode.len {
            return Err(DriverError::new(
                source_file,
                format!("segment [{start}, {end}) is outside the episode's {} steps", episode.len),
            )
            .episode(episode.key.clone()));
        }
        if let Some((key, len)) = episode.inconsistent_columns().into_iter().next() {
            return Err(at_source(&key, format!("has {len} steps but the episode has {}", episode.len)));
        }

        // Name every output first, so collisions are reported before anything is written.
        let features: Vec<PlannedFeature> = (episode.steps.iter().map(|(k, c)| plan_feature(k, column_kind(c))))
            .chain(episode.values.keys().map(|k| plan_feature(k, FeatureKind::Numeric)))
            .collect();
        let named = name_all(features.iter(), &robomimic_name).map_err(|e| at_source(&e.second, e.to_string()))?;
        // Output name -> source key (to check groups against datasets) and back.
        let mut planned: BTreeMap<String, String> = BTreeMap::new();
        let mut output_name: BTreeMap<String, String> = BTreeMap::new();
        for (feature, out) in named {
            if out.split('/').any(|c| c.is_empty() || c == "." || c == "..") {
                return Err(at_source(&feature.source_key, format!("{out:?} is not a usable HDF5 path")));
            }
            output_name.insert(feature.source_key.clone(), out.clone());
            planned.insert(out, feature.source_key.clone());
        }
        for (out, key) in &planned {
            let parts: Vec<&str> = out.split('/').collect();
            for depth in 1..parts.len() {
                let prefix = parts[..depth].join("/");
                if let Some(other) = planned.get(&prefix) {
                    return Err(at_source(
                        key,
                        format!("{out} needs a group {prefix}, but {other:?} is written there as a dataset"),
                    ));
                }
            }
        }

        let demo = self
            .data
            .create_group(name)
            .map_err(|e| h5_error(&self.path, "creating the demo", e).episode(name.to_string()))?;
        let rows = end - start;
        for (key, column) in &episode.steps {
            let Some(out) = output_name.get(key).cloned() else { continue };
            let (parent, leaf) = open_parent(&demo, &out).map_err(|e| at_output(&out, "creating its group", &e))?;
            let written = match column {
                Column::Numeric(c) if out == "dones" && c.dtype != DType::I64 => {
                    let flags: Vec<u8> = c
                        .slice(start, end)
                        .to_f64()
                        .into_iter()
                        .flat_map(|v| i64::from(v != 0.0).to_le_bytes())
                        .collect();
                    write_array(&parent, &leaf, DType::I64, &step_dims(rows, &c.step_shape), &flags, true)
                }
                Column::Numeric(c) => {
                    let step = c.step_bytes();
                    write_array(
                        &parent,
                        &leaf,
                        c.dtype,
                        &step_dims(rows, &c.step_shape),
                        &c.data[start * step..end * step],
                        true,
                    )
                }
                Column::EncodedImages { format, frames } => {
                    let (dtype, shape, pixels) =
                        decode_frames(format, &frames[start..end], start).map_err(|m| at_source(key, m))?;
                    write_array(&parent, &leaf, dtype, &step_dims(rows, &shape), &pixels, true)
                }
                Column::VideoFrames { file, timestamps } => {
                    // robomimic stores pixels: the frames are decoded (lerobot's timestamp rule).
                    let (shape, pixels) = scizor_video::decode_rgb(file, &timestamps[start..end])
                        .map_err(|e| at_source(key, e.to_string()))?;
                    write_array(&parent, &leaf, scizor_episode::DType::U8, &step_dims(rows, &shape), &pixels, true)
                }
                Column::Text(text) => {
                    let values = text[start..end]
                        .iter()
                        .map(|t| t.parse::<VarLenUnicode>())
                        .collect::<Result<Vec<_>, _>>()
                        .map_err(|_| {
                            at_source(key, "text contains a NUL byte, which HDF5 strings cannot hold".into())
                        })?;
                    parent.new_dataset::<VarLenUnicode>().shape(rows).create(leaf.as_str()).and_then(|d| {
                        if values.is_empty() {
                            Ok(())
                        } else {
                            d.write_raw(&values)
                        }
                    })
                }
            };
            written.map_err(|e| at_output(&out, "writing", &e))?;
        }

        for (key, value) in &episode.values {
            let Some(out) = output_name.get(key).cloned() else { continue };
            let elements = value.step_shape.iter().product::<usize>();
            let dims = if value.data.len() == elements * value.dtype.size() {
                value.step_shape.clone()
            } else if value.step_bytes() > 0 && value.data.len() % value.step_bytes() == 0 {
                step_dims(value.len(), &value.step_shape)
            } else {
                return Err(at_source(
                    key,
                    format!(
                        "per-episode value holds {} bytes, which is no whole number of {:?} {} elements",
                        value.data.len(),
                        value.step_shape,
                        value.dtype
                    ),
                ));
            };
            let (parent, leaf) = open_parent(&demo, &out).map_err(|e| at_output(&out, "creating its group", &e))?;
            write_array(&parent, &leaf, value.dtype, &dims, &value.data, false)
                .map_err(|e| at_output(&out, "writing", &e))?;
        }

        for (attr, value) in &episode.attributes {
            if attr == "num_samples" || (!segment.is_whole_episode() && PROVENANCE_ATTRS.contains(&attr.as_str())) {
                continue;
            }
            write_attribute(&demo, attr, value).map_err(|e| at_output(attr, "writing attribute", &e))?;
        }
        if !episode.attributes.contains_key("ep_meta") {
            if let Some(lang) = self.plan.uniform_language(episode, start, end) {
                let meta = serde_json::json!({ "lang": lang }).to_string();
                h5::write_string_attr(&demo, "ep_meta", &meta)
                    .map_err(|e| at_output("ep_meta", "writing attribute", &e))?;
            }
        }
        h5::write_int_attr(&demo, "num_samples", rows as i64).map_err(|e| at_output("num_samples", "writing", &e))?;
        if self.options.record_provenance || segment.scores.is_some() {
            RobomimicSink::annotate(&self.path, &self.options, &demo, name, segment)?;
        }
        Ok(())
    }
}

impl Sink for NeutralSink {
    fn write_segment(&mut self, source: &dyn Source, segment: &Segment) -> Result<String, DriverError> {
        Ok(self.write_episode(source, std::slice::from_ref(segment))?.remove(0))
    }

    /// Reads each source episode once for all of its segments.
    fn write_episode(&mut self, source: &dyn Source, segments: &[Segment]) -> Result<Vec<String>, DriverError> {
        let mut keys = Vec::with_capacity(segments.len());
        let mut cached: Option<(usize, Episode)> = None;
        for segment in segments {
            let episode = match cached.take() {
                Some((index, episode)) if index == segment.source_index => episode,
                _ => source.read_episode(segment.source_index)?,
            };
            let name = if self.keep_names { segment.source_key.clone() } else { format!("demo_{}", self.demos) };
            self.write_demo(&episode, segment, &name)?;
            cached = Some((segment.source_index, episode));
            self.demos += 1;
            self.total += segment.len() as i64;
            keys.push(name);
        }
        Ok(keys)
    }

    fn finish(self: Box<Self>) -> Result<SinkReport, DriverError> {
        let err = |what: &str, e: &dyn std::fmt::Display| h5_error(&self.path, what, e).key("data");
        h5::write_int_attr(&self.data, "total", self.total).map_err(|e| err("writing total", &e))?;
        if let Some(settings) = &self.options.run_settings {
            h5::write_string_attr(&self.data, "scizor_settings", settings)
                .map_err(|e| err("writing scizor_settings", &e))?;
        }
        self.file.flush().map_err(|e| err("flushing the output", &e))?;
        Ok(SinkReport { episodes: self.demos, steps: self.total as usize, episodes_copied_whole: 0 })
    }
}

/// `/data@env_args` for a dataset that did not come from robosuite (see the module docs).
pub fn env_args(name: &str, fps: Option<f64>) -> String {
    let mut kwargs = serde_json::Map::new();
    if let Some(fps) = fps.filter(|f| f.is_finite() && *f > 0.0) {
        kwargs.insert("control_freq".into(), serde_json::json!(fps));
    }
    serde_json::json!({ "env_name": name, "type": ENV_TYPE_NON_ROBOSUITE, "env_kwargs": kwargs }).to_string()
}

/// The kind of feature a column holds, for planning keys an episode has but `info` does not
/// list.
fn column_kind(column: &Column) -> FeatureKind {
    match column {
        Column::Numeric(_) => FeatureKind::Numeric,
        Column::EncodedImages { .. } => FeatureKind::EncodedImage,
        Column::VideoFrames { .. } => FeatureKind::Video,
        Column::Text(_) => FeatureKind::Text,
    }
}

fn step_dims(rows: usize, step_shape: &[usize]) -> Vec<usize> {
    std::iter::once(rows).chain(step_shape.iter().copied()).collect()
}

/// The group that holds `path` inside `demo` (created as needed) and the dataset's name.
fn open_parent(demo: &Group, path: &str) -> hdf5::Result<(Group, String)> {
    let (dirs, leaf) = path.rsplit_once('/').unwrap_or(("", path));
    let mut group = demo.clone();
    for part in dirs.split('/').filter(|p| !p.is_empty()) {
        group = if group.link_exists(part) { group.group(part)? } else { group.create_group(part)? };
    }
    Ok((group, leaf.to_string()))
}

/// Chunk shape of whole rows, about `CHUNK_TARGET_BYTES`; None where HDF5 cannot chunk
/// (a scalar, or a zero-sized dimension).
fn row_chunk(dims: &[usize], elem_bytes: usize) -> Option<Vec<usize>> {
    if dims.is_empty() || dims.contains(&0) {
        return None;
    }
    let row_bytes = dims[1..].iter().product::<usize>() * elem_bytes;
    let rows = (CHUNK_TARGET_BYTES / row_bytes.max(1)).clamp(1, dims[0]);
    Some(step_dims(rows, &dims[1..]))
}

/// Creates `parent/leaf` with `dims` and writes little-endian `bytes` of `dtype` into it;
/// per-step data (`chunked`) is chunked by rows and gzip'd.
fn write_array(
    parent: &Group,
    leaf: &str,
    dtype: DType,
    dims: &[usize],
    bytes: &[u8],
    chunked: bool,
) -> hdf5::Result<()> {
    fn put<T: H5Type>(parent: &Group, leaf: &str, dims: &[usize], chunked: bool, values: &[T]) -> hdf5::Result<()> {
        let extents: hdf5::Extents = if dims.is_empty() { hdf5::Extents::Scalar } else { dims.to_vec().into() };
        let mut builder = parent.new_dataset::<T>().shape(extents);
        let elem = std::mem::size_of::<T>();
        if let Some(chunk) = row_chunk(dims, elem).filter(|_| chunked) {
            builder = builder.chunk(chunk).deflate(GZIP_LEVEL);
        }
        let ds = builder.create(leaf)?;
        if !values.is_empty() {
            ds.write_raw(values)?;
        }
        Ok(())
    }
    macro_rules! le {
        ($t:ty) => {
            bytes
                .chunks_exact(std::mem::size_of::<$t>())
                .map(|b| <$t>::from_le_bytes(b.try_into().expect("chunks_exact yields whole elements")))
                .collect::<Vec<$t>>()
        };
    }
    match dtype {
        DType::Bool | DType::U8 => put::<u8>(parent, leaf, dims, chunked, bytes),
        DType::I8 => put(parent, leaf, dims, chunked, &le!(i8)),
        DType::U16 => put(parent, leaf, dims, chunked, &le!(u16)),
        DType::I16 => put(parent, leaf, dims, chunked, &le!(i16)),
        DType::U32 => put(parent, leaf, dims, chunked, &le!(u32)),
        DType::I32 => put(parent, leaf, dims, chunked, &le!(i32)),
        DType::U64 => put(parent, leaf, dims, chunked, &le!(u64)),
        DType::I64 => put(parent, leaf, dims, chunked, &le!(i64)),
        DType::F32 => put(parent, leaf, dims, chunked, &le!(f32)),
        DType::F64 => put(parent, leaf, dims, chunked, &le!(f64)),
        DType::F16 => {
            let widened: Vec<f32> =
                NumericColumn::new(DType::F16, vec![], bytes.to_vec()).to_f64().into_iter().map(|v| v as f32).collect();
            put(parent, leaf, dims, chunked, &widened)
        }
    }
}

/// One decoded frame: element type, `[H, W, C]`, and its pixels as little-endian bytes.
type Frame = (DType, Vec<usize>, Vec<u8>);

fn decode_frame(format: &str, bytes: &[u8], index: usize) -> Result<Frame, String> {
    use image::DynamicImage as I;
    let image = image::load_from_memory(bytes)
        .map_err(|e| format!("frame {index} does not decode as a PNG or JPEG image (declared {format:?}): {e}"))?;
    let (w, h) = (image.width() as usize, image.height() as usize);
    let wide = |values: Vec<u16>| values.into_iter().flat_map(u16::to_le_bytes).collect::<Vec<u8>>();
    let (dtype, channels, pixels) = match image {
        I::ImageLuma8(b) => (DType::U8, 1, b.into_raw()),
        I::ImageLumaA8(b) => (DType::U8, 2, b.into_raw()),
        I::ImageRgb8(b) => (DType::U8, 3, b.into_raw()),
        I::ImageRgba8(b) => (DType::U8, 4, b.into_raw()),
        I::ImageLuma16(b) => (DType::U16, 1, wide(b.into_raw())),
        I::ImageLumaA16(b) => (DType::U16, 2, wide(b.into_raw())),
        I::ImageRgb16(b) => (DType::U16, 3, wide(b.into_raw())),
        I::ImageRgba16(b) => (DType::U16, 4, wide(b.into_raw())),
        other if other.color().has_alpha() => (DType::U8, 4, other.to_rgba8().into_raw()),
        other => (DType::U8, 3, other.to_rgb8().into_raw()),
    };
    Ok((dtype, vec![h, w, channels], pixels))
}

/// Decodes the frames of one column (on every core) into one `[T, H, W, C]` buffer. `first`
/// is the source index of `frames[0]`, for messages.
fn decode_frames(format: &str, frames: &[Vec<u8>], first: usize) -> Result<(DType, Vec<usize>, Vec<u8>), String> {
    let Some(head) = frames.first() else { return Ok((DType::U8, vec![0, 0, 3], Vec::new())) };
    let (dtype, shape, pixels) = decode_frame(format, head, first)?;
    let frame_bytes = pixels.len();
    if frame_bytes == 0 {
        return Err(format!("frame {first} is an empty image"));
    }
    let describe = |d: DType, s: &[usize]| format!("{}x{}x{} (HxWxC) {d}", s[0], s[1], s[2]);
    let mut buffer = vec![0u8; frames.len() * frame_bytes];
    buffer[..frame_bytes].copy_from_slice(&pixels);
    buffer[frame_bytes..]
        .par_chunks_mut(frame_bytes)
        .zip(frames[1..].par_iter())
        .enumerate()
        .try_for_each(|(i, (slot, bytes))| {
            let index = first + 1 + i;
            let (d, s, p) = decode_frame(format, bytes, index)?;
            if d != dtype || s != shape {
                return Err(format!(
                    "frame {index} is {} but frame {first} is {}; robomimic stores a camera as one array, so every frame needs one size",
                    describe(d, &s),
                    describe(dtype, &shape)
                ));
            }
            slot.copy_from_slice(&p);
            Ok(())
        })?;
    Ok((dtype, shape, buffer))
}

/// A neutral attribute as an HDF5 attribute of `loc`; opaque values are skipped.
fn write_attribute(loc: &Group, name: &str, value: &AttrValue) -> Result<(), String> {
    if loc.attr(name).is_ok() {
        loc.delete_attr(name).map_err(|e| e.to_string())?;
    }
    let text = |values: &[String]| -> Result<Vec<VarLenUnicode>, String> {
        values.iter().map(|v| v.parse().map_err(|_| "text contains a NUL byte".to_string())).collect()
    };
    let result = match value {
        AttrValue::Int(v) => loc.new_attr::<i64>().create(name).and_then(|a| a.write_scalar(v)),
        AttrValue::Float(v) => loc.new_attr::<f64>().create(name).and_then(|a| a.write_scalar(v)),
        AttrValue::Text(v) => return h5::write_string_attr(loc, name, v).map_err(|e| e.to_string()),
        AttrValue::IntArray(v) => loc.new_attr::<i64>().shape(v.len()).create(name).and_then(|a| a.write_raw(v)),
        AttrValue::FloatArray(v) => loc.new_attr::<f64>().shape(v.len()).create(name).and_then(|a| a.write_raw(v)),
        AttrValue::TextArray(v) => {
            let values = text(v)?;
            loc.new_attr::<VarLenUnicode>().shape(values.len()).create(name).and_then(|a| a.write_raw(&values))
        }
        AttrValue::Opaque(_) => return Ok(()),
    };
    result.map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    /// robomimic writes `env_args` with `json.dumps` of a dict built in this order; a reader
    /// that compares the text (robomimic's own tests do) sees the same string. Key order must
    /// not depend on which crates a build includes: built alone, this crate once wrote the
    /// keys sorted, because only the LeRobot crate turned on serde_json's `preserve_order`.
    #[test]
    fn env_args_keep_robomimics_key_order_in_any_build() {
        assert_eq!(
            super::env_args("lift", Some(20.0)),
            r#"{"env_name":"lift","type":2,"env_kwargs":{"control_freq":20.0}}"#
        );
    }
}
