//! Which features the output has: the native ones of a LeRobot source, or those the shared
//! write plan gives another format's source, named in LeRobot's words; and the HF datasets
//! schema metadata that describes them.

use super::*;

/// How LeRobot names a planned feature of another format's episode (roles from the shared
/// write plan): observations become `observation.<x>` (cameras `observation.images.<x>`), the
/// action `action`, the reward and terminal flag lerobot's `next.reward` / `next.done`, other
/// levels are joined with dots. Not written: the language column (it becomes the task),
/// RLDS's `is_first` / `is_last` (derivable from `frame_index`) and next observations (the
/// observations one frame later, which LeRobot does not store twice).
pub(super) fn lerobot_feature_name(feature: &PlannedFeature) -> Option<String> {
    Some(match feature.role {
        Role::Boundary | Role::NextObservation | Role::Language => return None,
        Role::Action => "action".into(),
        Role::Reward => "next.reward".into(),
        Role::Terminal => "next.done".into(),
        Role::Observation => {
            let camera = feature.is_camera();
            let parts = match feature.path.split_first() {
                Some((first, rest)) if camera && first == "images" => rest,
                _ => &feature.path[..],
            };
            match (parts.join("."), camera) {
                (rest, _) if rest.is_empty() => "observation".into(),
                (rest, true) => format!("observation.images.{rest}"),
                (rest, false) => format!("observation.{rest}"),
            }
        }
        Role::Other => feature.source_key.replace('/', "."),
    })
}

/// The LeRobot name of a neutral key (see [`lerobot_feature_name`]).
pub fn lerobot_name(key: &str, camera: bool) -> String {
    let kind = if camera { FeatureKind::RawImage } else { FeatureKind::Numeric };
    lerobot_feature_name(&plan_feature(key, kind)).unwrap_or_else(|| key.replace('/', "."))
}

/// A LeRobot source's own features, less the dropped ones and under their new names
/// (`--drop-feature` / `--rename-feature` name them by their neutral key, as `info` lists them).
pub(super) fn native_features(src: &LeRobotSource, options: &SinkOptions) -> Vec<OutFeature> {
    src.info
        .features
        .iter()
        .filter(|f| !f.is_default() && (f.name != IS_SAMPLE || !options.record_provenance))
        .filter_map(|f| {
            let name = options.feature_edits.output_name(&crate::source::neutral_key(&f.name), &f.name)?;
            Some((f, name))
        })
        .map(|(f, name)| OutFeature {
            name,
            source_key: f.name.clone(),
            storage: match f.dtype.as_str() {
                "video" => Storage::Video,
                "image" => Storage::Image,
                "string" => Storage::Text,
                other => Storage::Numeric(crate::data::dtype_from_name(other).unwrap_or(DType::F32), f.shape.clone()),
            },
            entry: f.raw.clone(),
        })
        .collect()
}

pub(super) fn foreign_features(
    source: &dyn Source,
    plan: &WritePlan,
    images_as_video: bool,
) -> Result<Vec<OutFeature>, DriverError> {
    let info = source.info();
    let mut out: Vec<OutFeature> = Vec::new();
    let named = plan
        .named(&lerobot_feature_name)
        .map_err(|e| DriverError::new(&info.path, e.to_string()).key(e.second.clone()))?;
    for (planned, name) in named {
        let f = info.features.iter().find(|f| f.key == planned.source_key).expect("planned from these features");
        if DEFAULT_FEATURES.contains(&name.as_str()) {
            return Err(DriverError::new(
                &info.path,
                format!("{:?} would be written as {name}, a column LeRobot writes itself", f.key),
            )
            .key(f.key.clone()));
        }
        let (storage, entry) = match f.kind {
            FeatureKind::Numeric => {
                let dtype = f.dtype.ok_or_else(|| {
                    DriverError::new(&info.path, "numeric feature without a dtype").key(f.key.clone())
                })?;
                (
                    Storage::Numeric(dtype, f.step_shape.clone()),
                    json!({"dtype": dtype.numpy_name(), "shape": crate::stats::lerobot_shape(&f.step_shape), "names": null}),
                )
            }
            FeatureKind::RawImage | FeatureKind::EncodedImage | FeatureKind::Video => {
                let shape = if f.step_shape.len() == 3 { f.step_shape.clone() } else { Vec::new() };
                let kind = if images_as_video { "video" } else { "image" };
                (
                    if images_as_video { Storage::Video } else { Storage::Image },
                    json!({"dtype": kind, "shape": shape, "names": ["height", "width", "channels"]}),
                )
            }
            FeatureKind::Text => (Storage::Text, json!({"dtype": "string", "shape": [1], "names": null})),
        };
        out.push(OutFeature { name, source_key: f.key.clone(), storage, entry });
    }
    // Shapes of encoded cameras are known only from a frame; fill them from the first episode.
    if out.iter().any(|o| o.entry["shape"].as_array().is_some_and(|s| s.is_empty())) && !source.episodes().is_empty() {
        let keys: Vec<String> = out
            .iter()
            .filter(|o| o.entry["shape"].as_array().is_some_and(|s| s.is_empty()))
            .map(|o| o.source_key.clone())
            .collect();
        let refs: Vec<&str> = keys.iter().map(|s| s.as_str()).collect();
        let episode = source.read_columns(0, &refs)?;
        for o in out.iter_mut() {
            if !keys.contains(&o.source_key) {
                continue;
            }
            let shape = match episode.steps.get(&o.source_key) {
                Some(Column::EncodedImages { frames, .. }) if !frames.is_empty() => {
                    let img = image::load_from_memory(&frames[0])
                        .map_err(|e| DriverError::new(&info.path, format!("frame 0: {e}")).key(o.source_key.clone()))?;
                    vec![img.height() as usize, img.width() as usize, 3]
                }
                Some(Column::VideoFrames { file, .. }) => {
                    let s = scizor_video::probe(file).map_err(|e| DriverError::new(file, e.to_string()))?;
                    vec![s.height as usize, s.width as usize, 3]
                }
                _ => vec![0, 0, 3],
            };
            o.entry["shape"] = json!(shape);
        }
    }
    Ok(out)
}

/// The `huggingface` schema metadata HF datasets rebuilds feature types from.
pub(super) fn hf_metadata(columns: &[(Field, ArrayRef)], features: &[OutFeature]) -> Value {
    let mut out = Map::new();
    for (field, _) in columns {
        let storage = features.iter().find(|f| &f.name == field.name()).map(|f| &f.storage);
        let value = match (storage, field.data_type()) {
            (Some(Storage::Image), _) => json!({"_type": "Image"}),
            (_, DataType::Utf8) => json!({"dtype": "string", "_type": "Value"}),
            (_, t) => hf_type(t),
        };
        out.insert(field.name().clone(), value);
    }
    json!({"info": {"features": out}})
}

pub(super) fn hf_type(t: &DataType) -> Value {
    match t {
        DataType::FixedSizeList(inner, n) => {
            json!({"feature": hf_type(inner.data_type()), "length": n, "_type": "List"})
        }
        DataType::List(inner) => json!({"feature": hf_type(inner.data_type()), "_type": "List"}),
        DataType::Boolean => json!({"dtype": "bool", "_type": "Value"}),
        other => {
            let name = match other {
                DataType::Float16 => "float16",
                DataType::Float32 => "float32",
                DataType::Float64 => "float64",
                DataType::Int8 => "int8",
                DataType::Int16 => "int16",
                DataType::Int32 => "int32",
                DataType::Int64 => "int64",
                DataType::UInt8 => "uint8",
                DataType::UInt16 => "uint16",
                DataType::UInt32 => "uint32",
                DataType::UInt64 => "uint64",
                _ => "string",
            };
            json!({"dtype": name, "_type": "Value"})
        }
    }
}
