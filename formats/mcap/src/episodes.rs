//! Episodes of a recording under a [`Mapping`]: their time ranges and ticks (found at open
//! from log times alone), and their columns (decoded on demand, one episode at a time).

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use scizor_episode::{Column, DType, FeatureInfo, FeatureKind, NumericColumn};

use crate::cdr::{self, ChannelDecoder, Value};
use crate::mapping::{grid_ticks, latest_fresh, ActionFromPose, EpisodeRule, FeatureSource, Mapping};
use crate::records::{ChannelInfo, FileSummary, McapFile, MessageFilter};

/// One episode: `[start, end)` in log time and the ticks kept (every feature fresh).
#[derive(Clone, Debug, PartialEq)]
pub struct MappedEpisode {
    pub key: String,
    pub start_ns: u64,
    pub end_ns: u64,
    pub ticks: Vec<u64>,
}

/// The episodes of a recording and what the alignment dropped.
#[derive(Clone, Debug)]
pub struct MappedRecording {
    pub mapping: Mapping,
    pub episodes: Vec<MappedEpisode>,
    /// Ticks dropped because a feature had no message young enough, per feature.
    pub gaps: BTreeMap<String, usize>,
    pub features: Vec<FeatureInfo>,
    /// Control frequency: the fps of the mapping, or the reference topic's median rate.
    pub fps: Option<f64>,
    /// Messages left out because they did not decode (`--skip-bad-messages`), per feature.
    pub bad_messages: BTreeMap<String, usize>,
    skip_bad: bool,
}

const IMAGE: &str = "sensor_msgs/msg/Image";
const COMPRESSED_IMAGE: &str = "sensor_msgs/msg/CompressedImage";

fn schema_of(channel: &ChannelInfo) -> &str {
    channel.schema_name()
}

fn sorted_log_times(file: &McapFile, topic: &str) -> Result<Vec<u64>, String> {
    let mut times = Vec::new();
    let mut cursor = file.message_cursor(&MessageFilter::all().topic(topic));
    while let Some(message) = cursor.next() {
        times.push(message.map_err(|e| e.to_string())?.log_time);
    }
    times.sort_unstable();
    Ok(times)
}

/// Finds the episodes and their ticks. Errors name the mapping's topic or feature.
/// Log times of a feature's messages, sorted. With `skip_bad` every message is decoded first
/// and those that do not decode are left out and counted.
fn feature_times(
    file: &McapFile,
    summary: &FileSummary,
    source: &FeatureSource,
    skip_bad: bool,
) -> Result<(Vec<u64>, usize), String> {
    if !skip_bad {
        return Ok((sorted_log_times(file, &source.topic)?, 0));
    }
    let extractor = Extractor::new(channel_for(summary, &source.topic)?, source.field.clone())?;
    let (mut times, mut bad) = (Vec::new(), 0);
    let mut cursor = file.message_cursor(&MessageFilter::all().topic(source.topic.clone()));
    while let Some(message) = cursor.next() {
        let message = message.map_err(|e| e.to_string())?;
        match extractor.extract(&message.data) {
            Ok(_) => times.push(message.log_time),
            Err(_) => bad += 1,
        }
    }
    times.sort_unstable();
    Ok((times, bad))
}

pub fn plan(
    file: &McapFile,
    summary: &FileSummary,
    mapping: Mapping,
    stem: &str,
    skip_bad: bool,
) -> Result<MappedRecording, String> {
    let known: Vec<&str> = summary.channels.iter().map(|c| c.channel.topic.as_str()).collect();
    let require = |topic: &str| -> Result<(), String> {
        if known.contains(&topic) {
            Ok(())
        } else {
            // A damaged recording may have lost the channel: say so, naming the recording.
            let damage =
                file.index_status().err().map(|why| format!("; its summary is unusable: {why}")).unwrap_or_default();
            Err(format!(
                "topic {topic} is not in the recording {} (topics: {}){damage}",
                file.path().display(),
                known.join(", ")
            ))
        }
    };
    let mut times: HashMap<&str, Vec<u64>> = HashMap::new();
    let mut bad_messages = BTreeMap::new();
    for (name, source) in &mapping.features {
        require(&source.topic)?;
        let (feature_times, bad) =
            feature_times(file, summary, source, skip_bad).map_err(|m| format!("feature {name}: {m}"))?;
        times.insert(name.as_str(), feature_times);
        bad_messages.insert(name.clone(), bad);
    }
    let reference = match &mapping.time.reference_topic {
        Some(topic) => {
            require(topic)?;
            Some(sorted_log_times(file, topic)?)
        }
        None => None,
    };
    let all: Vec<u64> = times.values().flatten().copied().collect();
    let (first, last) = match (all.iter().min(), all.iter().max()) {
        (Some(a), Some(b)) => (*a, *b),
        _ => return Err("the mapped topics have no messages".into()),
    };
    let ranges: Vec<(u64, u64)> = match &mapping.episodes {
        EpisodeRule::File => vec![(first, last + 1)],
        EpisodeRule::Ranges { ranges } => ranges.iter().map(|[a, b]| (*a, *b)).collect(),
        EpisodeRule::Marker { topic } => {
            require(topic)?;
            let marks = sorted_log_times(file, topic)?;
            if marks.is_empty() {
                return Err(format!("marker topic {topic} has no messages"));
            }
            marks.iter().enumerate().map(|(i, m)| (*m, marks.get(i + 1).copied().unwrap_or(last + 1))).collect()
        }
    };
    let max_age = mapping.max_age_ns();
    let mut gaps: BTreeMap<String, usize> = mapping.features.keys().map(|k| (k.clone(), 0)).collect();
    let mut episodes = Vec::new();
    for (start, end) in ranges {
        let candidates: Vec<u64> = match (&reference, mapping.time.fps) {
            (Some(reference), _) => reference.iter().copied().filter(|t| *t >= start && *t < end).collect(),
            (None, Some(fps)) => grid_ticks(start, end.saturating_sub(1), fps),
            (None, None) => unreachable!("checked when the mapping was read"),
        };
        let mut ticks = Vec::new();
        for tick in candidates {
            let mut fresh = true;
            for name in mapping.features.keys() {
                if latest_fresh(&times[name.as_str()], tick, max_age).is_none() {
                    *gaps.get_mut(name).expect("every feature counted") += 1;
                    fresh = false;
                }
            }
            if fresh {
                ticks.push(tick);
            }
        }
        episodes.push(MappedEpisode { key: format!("{stem}:{start}-{end}"), start_ns: start, end_ns: end, ticks });
    }
    let fps = mapping.time.fps.or_else(|| {
        let reference = reference.as_ref()?;
        let mut steps: Vec<u64> = reference.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0).collect();
        steps.sort_unstable();
        steps.get(steps.len() / 2).map(|median| 1e9 / *median as f64)
    });
    drop(times);
    let mut recording = MappedRecording { mapping, episodes, gaps, bad_messages, skip_bad, features: Vec::new(), fps };
    recording.features = describe(file, summary, &recording)?;
    Ok(recording)
}

/// A feature's value at one tick.
enum Sample {
    Numbers(Vec<f64>),
    Encoded { format: String, bytes: Vec<u8> },
    Raw { shape: [usize; 3], pixels: Vec<u8> },
}

/// Every number of a value in definition order, headers left out.
fn numbers(value: &Value, out: &mut Vec<f64>) {
    match value {
        Value::Struct(fields) => {
            for (name, field) in fields {
                if &**name != "header" {
                    numbers(field, out);
                }
            }
        }
        Value::Array(items) => items.iter().for_each(|v| numbers(v, out)),
        Value::Bool(b) => out.push(f64::from(u8::from(*b))),
        Value::String(_) => {}
        other => {
            if let Some(v) = other.as_f64() {
                out.push(v);
            } else if let Some(values) = other.as_f64_slice() {
                out.extend_from_slice(values);
            } else if let Some(bytes) = other.as_bytes() {
                out.extend(bytes.iter().map(|b| *b as f64));
            } else {
                out.extend(other.to_json().as_array().into_iter().flatten().filter_map(|v| v.as_f64()));
            }
        }
    }
}

struct Extractor {
    decoder: Option<ChannelDecoder>,
    schema: String,
    field: Option<String>,
    json: bool,
}

/// A dot path (`a.b.2`) into a JSON value.
fn json_path<'a>(value: &'a serde_json::Value, path: &str) -> Option<&'a serde_json::Value> {
    path.split('.').try_fold(value, |v, part| match v {
        serde_json::Value::Array(items) => items.get(part.parse::<usize>().ok()?),
        other => other.get(part),
    })
}

/// Every number of a JSON value: arrays in order, objects by key.
fn json_numbers(value: &serde_json::Value, out: &mut Vec<f64>) {
    match value {
        serde_json::Value::Number(n) => out.extend(n.as_f64()),
        serde_json::Value::Bool(b) => out.push(f64::from(u8::from(*b))),
        serde_json::Value::Array(items) => items.iter().for_each(|v| json_numbers(v, out)),
        serde_json::Value::Object(map) => map.values().for_each(|v| json_numbers(v, out)),
        _ => {}
    }
}

impl Extractor {
    fn new(channel: &ChannelInfo, field: Option<String>) -> Result<Self, String> {
        let schema = schema_of(channel).to_string();
        if channel.message_encoding == "json" {
            return Ok(Extractor { decoder: None, schema, field, json: true });
        }
        let fast = (schema == IMAGE || schema == COMPRESSED_IMAGE) && field.is_none();
        let decoder = if fast {
            None
        } else {
            let s = channel
                .schema
                .as_ref()
                .ok_or_else(|| format!("topic {} has no schema to decode with", channel.topic))?;
            Some(
                ChannelDecoder::new(&channel.message_encoding, &s.name, &s.encoding, &s.data)
                    .map_err(|e| e.to_string())?,
            )
        };
        Ok(Extractor { decoder, schema, field, json: false })
    }

    fn extract(&self, data: &[u8]) -> Result<Sample, String> {
        if self.json {
            let value: serde_json::Value = serde_json::from_slice(data).map_err(|e| format!("not JSON: {e}"))?;
            let picked = match &self.field {
                Some(path) => {
                    json_path(&value, path).ok_or_else(|| format!("no field {path:?} in the JSON message"))?
                }
                None => &value,
            };
            let mut out = Vec::new();
            json_numbers(picked, &mut out);
            return Ok(Sample::Numbers(out));
        }
        match (&self.decoder, self.schema.as_str()) {
            (None, COMPRESSED_IMAGE) => {
                let image = cdr::decode_compressed_image(data).map_err(|e| e.to_string())?;
                let format = if image.format.contains("png") { "png" } else { "jpeg" };
                Ok(Sample::Encoded { format: format.into(), bytes: image.data.to_vec() })
            }
            (None, _) => {
                let image = cdr::decode_image(data).map_err(|e| e.to_string())?;
                let channels = match image.encoding.as_str() {
                    "rgb8" | "bgr8" => 3,
                    "rgba8" | "bgra8" => 4,
                    "mono8" | "8UC1" => 1,
                    other => {
                        return Err(format!(
                            "image encoding {other:?}: only 8-bit rgb, bgr, rgba, bgra and mono images are read"
                        ))
                    }
                };
                let (h, w) = (image.height as usize, image.width as usize);
                let row = w * channels;
                let step = image.step as usize;
                if step < row || image.data.len() < step * h {
                    return Err(format!(
                        "image of {h} x {w} x {channels} with step {step} holds {} bytes",
                        image.data.len()
                    ));
                }
                let pixels: Vec<u8> = (0..h).flat_map(|y| &image.data[y * step..y * step + row]).copied().collect();
                Ok(Sample::Raw { shape: [h, w, channels], pixels })
            }
            (Some(decoder), _) => {
                let value = decoder.decode(data).map_err(|e| e.to_string())?;
                let picked = match &self.field {
                    Some(path) => value.path(path).ok_or_else(|| format!("no field {path:?} in {}", self.schema))?,
                    None => &value,
                };
                let mut out = Vec::new();
                numbers(picked, &mut out);
                Ok(Sample::Numbers(out))
            }
        }
    }
}

fn channel_for<'a>(summary: &'a FileSummary, topic: &str) -> Result<&'a Arc<ChannelInfo>, String> {
    summary
        .channels
        .iter()
        .map(|c| &c.channel)
        .find(|c| c.topic == topic)
        .ok_or_else(|| format!("topic {topic} is not in the recording"))
}

/// Feature infos from each topic's first message.
fn describe(file: &McapFile, summary: &FileSummary, recording: &MappedRecording) -> Result<Vec<FeatureInfo>, String> {
    let mut infos = Vec::new();
    for (name, source) in &recording.mapping.features {
        let channel = channel_for(summary, &source.topic)?;
        let extractor = Extractor::new(channel, source.field.clone()).map_err(|m| format!("feature {name}: {m}"))?;
        // The first message that decodes (with --skip-bad-messages bad ones are passed over).
        let mut first = None;
        let mut cursor = file.message_cursor(&MessageFilter::all().topic(source.topic.clone()));
        while let Some(message) = cursor.next() {
            let message = message.map_err(|e| e.to_string())?;
            match extractor.extract(&message.data) {
                Ok(sample) => {
                    first = Some(sample);
                    break;
                }
                Err(m) if !recording.skip_bad => {
                    return Err(format!("feature {name}: {} at log time {}: {m}", source.topic, message.log_time))
                }
                Err(_) => {}
            }
        }
        let (kind, dtype, step_shape) = match first {
            Some(Sample::Numbers(v)) => {
                (FeatureKind::Numeric, Some(DType::F64), if v.len() == 1 { vec![] } else { vec![v.len()] })
            }
            Some(Sample::Encoded { .. }) => (FeatureKind::EncodedImage, Some(DType::U8), vec![]),
            Some(Sample::Raw { shape, .. }) => (FeatureKind::RawImage, Some(DType::U8), shape.to_vec()),
            None if recording.skip_bad => (FeatureKind::Numeric, None, vec![]),
            None => return Err(format!("feature {name}: topic {} has no messages", source.topic)),
        };
        infos.push(FeatureInfo {
            key: name.clone(),
            kind,
            dtype,
            step_shape,
            storage: Some(format!(
                "{} {}{}",
                source.topic,
                channel.schema_name(),
                source.field.as_ref().map(|f| format!(".{f}")).unwrap_or_default()
            )),
        });
    }
    if let Some(action) = &recording.mapping.action {
        infos.push(FeatureInfo {
            key: "action".into(),
            kind: FeatureKind::Numeric,
            dtype: Some(DType::F64),
            step_shape: vec![7],
            storage: Some(format!("7-DoF delta end effector from the poses of {}", action.from_pose)),
        });
    }
    Ok(infos)
}

/// The columns of one episode: each feature sampled at every tick.
pub fn read_columns(
    file: &McapFile,
    summary: &FileSummary,
    recording: &MappedRecording,
    index: usize,
    keep: &dyn Fn(&str) -> bool,
) -> Result<BTreeMap<String, Column>, (String, String)> {
    let episode = &recording.episodes[index];
    let action = recording.mapping.action.as_ref().filter(|_| keep("action"));
    let needed =
        |name: &str| keep(name) || action.is_some_and(|a| a.from_pose == name || a.gripper.as_deref() == Some(name));
    let max_age = recording.mapping.max_age_ns();
    let from = episode.ticks.first().map(|t| t.saturating_sub(max_age)).unwrap_or(episode.start_ns);
    let to = episode.ticks.last().map(|t| t + 1).unwrap_or(episode.start_ns);
    let mut columns = BTreeMap::new();
    for (name, source) in &recording.mapping.features {
        if !needed(name) {
            continue;
        }
        let fail = |m: String| (name.clone(), m);
        let channel = channel_for(summary, &source.topic).map_err(fail)?;
        let extractor = Extractor::new(channel, source.field.clone()).map_err(fail)?;
        let mut messages: Vec<(u64, Vec<u8>)> = Vec::new();
        let mut cursor =
            file.message_cursor(&MessageFilter::all().topic(source.topic.clone()).time_range(Some(from), Some(to)));
        while let Some(message) = cursor.next() {
            let message = message.map_err(|e| fail(e.to_string()))?;
            messages.push((message.log_time, message.data.to_vec()));
        }
        messages.sort_by_key(|(t, _)| *t);
        if recording.skip_bad {
            messages.retain(|(_, data)| extractor.extract(data).is_ok());
        }
        let times: Vec<u64> = messages.iter().map(|(t, _)| *t).collect();
        let mut samples = Vec::with_capacity(episode.ticks.len());
        for tick in &episode.ticks {
            let at = latest_fresh(&times, *tick, max_age)
                .ok_or_else(|| fail(format!("no message at or before {tick} ns")))?;
            let (log_time, data) = &messages[at];
            samples.push(extractor.extract(data).map_err(|m| {
                fail(format!(
                    "{} at log time {log_time}: {m} (--skip-bad-messages leaves such messages out)",
                    source.topic
                ))
            })?);
        }
        columns.insert(name.clone(), to_column(samples).map_err(fail)?);
    }
    if let Some(action) = action {
        let column = action_from_poses(action, &columns).map_err(|m| ("action".to_string(), m))?;
        columns.insert("action".into(), Column::Numeric(column));
    }
    Ok(columns)
}

/// `[action]` of the mapping: pose deltas through the shared normaliser.
fn action_from_poses(action: &ActionFromPose, columns: &BTreeMap<String, Column>) -> Result<NumericColumn, String> {
    use scizor_episode::normalize::actions::{
        oxe_actions_from_pose_buffers, GripperConvention, PoseDeltaOptions, RotationDeltaFrame,
    };
    let numeric = |name: &str| match columns.get(name) {
        Some(Column::Numeric(c)) => Ok(c.to_f64()),
        _ => Err(format!("feature {name} is not numeric")),
    };
    let poses = numeric(&action.from_pose)?;
    if poses.len() % 7 != 0 {
        return Err(format!(
            "{} holds {} values, not 7 per step (x, y, z, qx, qy, qz, qw)",
            action.from_pose,
            poses.len()
        ));
    }
    let steps = poses.len() / 7;
    let positions: Vec<f64> = poses.chunks_exact(7).flat_map(|p| p[..3].to_vec()).collect();
    let quaternions: Vec<f64> = poses.chunks_exact(7).flat_map(|p| p[3..].to_vec()).collect();
    let gripper = match &action.gripper {
        Some(name) => numeric(name)?,
        None => vec![1.0; steps],
    };
    let options = PoseDeltaOptions {
        rotation_frame: if action.rotation_frame == "body" {
            RotationDeltaFrame::Body
        } else {
            RotationDeltaFrame::Base
        },
        gripper: match action.gripper_convention.as_str() {
            "closed_is_one" => GripperConvention::ClosedIsOne,
            "robosuite_sign" => GripperConvention::RobosuiteSign,
            _ => GripperConvention::OpenIsOne,
        },
    };
    let actions =
        oxe_actions_from_pose_buffers(&positions, &quaternions, &gripper, &options).map_err(|e| e.to_string())?;
    Ok(NumericColumn::from_f64(vec![7], &actions.concat()))
}

fn to_column(samples: Vec<Sample>) -> Result<Column, String> {
    match samples.first() {
        None | Some(Sample::Numbers(_)) => {
            let width = match samples.first() {
                Some(Sample::Numbers(v)) => v.len(),
                _ => 0,
            };
            let mut values = Vec::with_capacity(width * samples.len());
            for sample in samples {
                let Sample::Numbers(v) = sample else {
                    return Err("a topic switched between numbers and images".into());
                };
                if v.len() != width {
                    return Err(format!("{} values where the first message had {width}", v.len()));
                }
                values.extend(v);
            }
            Ok(Column::Numeric(NumericColumn::from_f64(if width == 1 { vec![] } else { vec![width] }, &values)))
        }
        Some(Sample::Encoded { format, .. }) => {
            let format = format.clone();
            let frames = samples
                .into_iter()
                .map(|s| match s {
                    Sample::Encoded { bytes, .. } => Ok(bytes),
                    _ => Err("a topic switched between encoded and other frames".to_string()),
                })
                .collect::<Result<Vec<_>, _>>()?;
            Ok(Column::EncodedImages { format, frames })
        }
        Some(Sample::Raw { shape, .. }) => {
            let shape = *shape;
            let mut data = Vec::new();
            for sample in samples {
                match sample {
                    Sample::Raw { shape: s, pixels } if s == shape => data.extend(pixels),
                    Sample::Raw { shape: s, .. } => {
                        return Err(format!("frame of {s:?} where the first was {shape:?}"))
                    }
                    _ => return Err("a topic switched between raw and other frames".into()),
                }
            }
            Ok(Column::Numeric(NumericColumn::new(DType::U8, shape.to_vec(), data)))
        }
    }
}
