//! features.json: the TFDS feature tree that says how each flattened Example key decodes.
//!
//! Keys are resolved by walking the tree and joining names with `/`, never by splitting a
//! key on `/`: TFDS feature names may themselves contain `/` (kuka's
//! `observation/clip_function_input/base_pose_tool_reached`).

use scizor_episode::DType;

use crate::error::RldsError;
use serde_json::{json, Map, Value};

/// The top-level feature RLDS keeps its steps in.
pub const STEPS: &str = "steps";
pub const EPISODE_METADATA: &str = "episode_metadata";

const CLASS_PREFIX: &str = "tensorflow_datasets.core.features.";

/// How a Tensor's values are stored in the Example.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// As a float_list / int64_list / bytes_list of the values.
    None,
    /// One `tobytes()` string per value.
    Bytes,
    /// One zlib stream of `tobytes()` per value.
    Zlib,
}

/// The element type of a tensor as TFDS names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TfType {
    Numeric(DType),
    String,
}

impl TfType {
    pub fn parse(name: &str) -> Option<TfType> {
        Some(match name {
            "string" => TfType::String,
            "bool" => TfType::Numeric(DType::Bool),
            "uint8" => TfType::Numeric(DType::U8),
            "int8" => TfType::Numeric(DType::I8),
            "uint16" => TfType::Numeric(DType::U16),
            "int16" => TfType::Numeric(DType::I16),
            "float16" => TfType::Numeric(DType::F16),
            "uint32" => TfType::Numeric(DType::U32),
            "int32" => TfType::Numeric(DType::I32),
            "float32" => TfType::Numeric(DType::F32),
            "uint64" => TfType::Numeric(DType::U64),
            "int64" => TfType::Numeric(DType::I64),
            "float64" => TfType::Numeric(DType::F64),
            _ => return None,
        })
    }

    pub fn name(&self) -> &'static str {
        match self {
            TfType::String => "string",
            TfType::Numeric(d) => tf_dtype_name(*d),
        }
    }
}

pub fn tf_dtype_name(dtype: DType) -> &'static str {
    match dtype {
        DType::Bool => "bool",
        DType::U8 => "uint8",
        DType::I8 => "int8",
        DType::U16 => "uint16",
        DType::I16 => "int16",
        DType::F16 => "float16",
        DType::U32 => "uint32",
        DType::I32 => "int32",
        DType::F32 => "float32",
        DType::U64 => "uint64",
        DType::I64 => "int64",
        DType::F64 => "float64",
    }
}

/// What one leaf of the tree holds.
#[derive(Clone, Debug, PartialEq)]
pub enum LeafKind {
    /// Numbers (Tensor, Scalar, ClassLabel) or strings (a string Tensor).
    Tensor {
        dtype: TfType,
        shape: Vec<Option<usize>>,
        encoding: Encoding,
    },
    /// One encoded image per value, passed through as stored.
    Image {
        shape: Vec<Option<usize>>,
        dtype: TfType,
        format: Option<String>,
    },
    Text,
}

/// One flattened feature.
#[derive(Clone, Debug, PartialEq)]
pub struct Leaf {
    /// Full flattened key as in the Example (`steps/observation/image_0`).
    pub key: String,
    /// True under the `steps` Dataset: the stored list holds every step.
    pub per_step: bool,
    /// Sequences nested inside a step (ragged), or wrapping an episode-level feature.
    pub extra_sequences: usize,
    pub kind: LeafKind,
    pub description: Option<String>,
}

impl Leaf {
    /// The key below `steps/` or as stored for episode-level features: the name the
    /// neutral episode model uses.
    pub fn name(&self) -> &str {
        if self.per_step {
            &self.key[STEPS.len() + 1..]
        } else {
            &self.key
        }
    }

    /// Elements one value holds when the shape is fully known.
    pub fn fixed_elements(&self) -> Option<usize> {
        let shape = match &self.kind {
            LeafKind::Tensor { shape, encoding: Encoding::None, .. } => shape,
            LeafKind::Tensor { .. } | LeafKind::Image { .. } | LeafKind::Text => return Some(1),
        };
        shape.iter().try_fold(1usize, |acc, d| d.map(|d| acc * d))
    }

    /// A scalar per step with no nesting: the cheapest key to count an episode's steps by.
    pub fn counts_steps(&self) -> bool {
        self.per_step && self.extra_sequences == 0 && self.fixed_elements().is_some()
    }
}

/// The parsed features.json.
#[derive(Clone, Debug)]
pub struct FeatureTree {
    pub leaves: Vec<Leaf>,
    /// The file as parsed, to edit when declaring provenance features.
    pub json: Value,
}

fn spec_error(path: &str, message: impl Into<String>) -> RldsError {
    RldsError::Spec { path: if path.is_empty() { "(root)".into() } else { path.into() }, message: message.into() }
}

impl FeatureTree {
    pub fn parse(text: &str) -> Result<FeatureTree, RldsError> {
        let json: Value = serde_json::from_str(text).map_err(|e| spec_error("", format!("not JSON: {e}")))?;
        let mut leaves = Vec::new();
        walk(&json, "", false, 0, &mut leaves)?;
        if !leaves.iter().any(|l| l.per_step) {
            return Err(spec_error(STEPS, "no `steps` Dataset: not an RLDS episode dataset"));
        }
        Ok(FeatureTree { leaves, json })
    }

    pub fn leaf(&self, key: &str) -> Option<&Leaf> {
        self.leaves.iter().find(|l| l.key == key)
    }

    pub fn step_leaves(&self) -> impl Iterator<Item = &Leaf> {
        self.leaves.iter().filter(|l| l.per_step)
    }

    /// The key an episode's length is counted from: a fixed-shape step feature, scalars first.
    pub fn length_key(&self) -> Option<&Leaf> {
        let counting = || self.step_leaves().filter(|l| l.counts_steps());
        let scalar =
            |l: &&Leaf| matches!(&l.kind, LeafKind::Tensor { shape, encoding: Encoding::None, .. } if shape.is_empty());
        counting().find(scalar).or_else(|| counting().next())
    }

    /// Adds (or replaces) a feature under `steps` (per step) or `episode_metadata`.
    pub fn declare(&mut self, per_step: bool, name: &str, feature: Value) -> Result<(), RldsError> {
        self.container(per_step)?.insert(name.to_string(), feature);
        self.reindex()
    }

    /// Moves a feature (and everything below it) to another name at the same level.
    pub fn rename(&mut self, per_step: bool, from: &str, to: &str) -> Result<(), RldsError> {
        let features = self.container(per_step)?;
        let node = features.remove(from).ok_or_else(|| spec_error(from, "no such feature to rename"))?;
        features.insert(to.to_string(), node);
        self.reindex()
    }

    /// Removes the step feature at `path` (`observation/image_1`), or with `to` moves it to
    /// another name in the same dict (`observation/front`).
    pub fn edit_step(&mut self, path: &str, to: Option<&str>) -> Result<(), RldsError> {
        let (parent, leaf) = path.rsplit_once('/').unwrap_or(("", path));
        let mut container = self.container(true)?;
        for level in parent.split('/').filter(|l| !l.is_empty()) {
            let next = container.get_mut(level).and_then(dict_features_mut);
            container = next.ok_or_else(|| spec_error(path, "no such step feature"))?;
        }
        let node = container.remove(leaf).ok_or_else(|| spec_error(path, "no such step feature"))?;
        if let Some(to) = to {
            container.insert(to.rsplit('/').next().unwrap_or(to).to_string(), node);
        }
        self.reindex()
    }

    fn reindex(&mut self) -> Result<(), RldsError> {
        let mut leaves = Vec::new();
        walk(&self.json, "", false, 0, &mut leaves)?;
        self.leaves = leaves;
        Ok(())
    }

    fn container(&mut self, per_step: bool) -> Result<&mut Map<String, Value>, RldsError> {
        Ok(if per_step {
            let steps = dict_features_mut(&mut self.json)
                .and_then(|f| f.get_mut(STEPS))
                .ok_or_else(|| spec_error(STEPS, "missing"))?;
            steps
                .get_mut("sequence")
                .and_then(|s| s.get_mut("feature"))
                .and_then(dict_features_mut)
                .ok_or_else(|| spec_error(STEPS, "not a Dataset of a FeaturesDict"))?
        } else {
            let top = dict_features_mut(&mut self.json).ok_or_else(|| spec_error("", "not a FeaturesDict"))?;
            let meta = top.entry(EPISODE_METADATA).or_insert_with(|| features_dict(Map::new()));
            dict_features_mut(meta).ok_or_else(|| spec_error(EPISODE_METADATA, "not a FeaturesDict"))?
        })
    }

    pub fn to_json_text(&self) -> String {
        let mut text = serde_json::to_string_pretty(&self.json).expect("a JSON value serialises");
        text.push('\n');
        text
    }
}

fn dict_features_mut(value: &mut Value) -> Option<&mut Map<String, Value>> {
    value.get_mut("featuresDict")?.get_mut("features")?.as_object_mut()
}

fn class_of(value: &Value) -> &str {
    value.get("pythonClassName").and_then(Value::as_str).map(|c| c.rsplit('.').next().unwrap_or(c)).unwrap_or("")
}

/// Accepts camelCase (as TFDS writes) and snake_case (as it also reads).
fn field<'a>(value: &'a Value, camel: &str, snake: &str) -> Option<&'a Value> {
    value.get(camel).or_else(|| value.get(snake))
}

fn parse_shape(path: &str, tensor: &Value) -> Result<Vec<Option<usize>>, RldsError> {
    let Some(shape) = tensor.get("shape") else { return Ok(Vec::new()) };
    let Some(dims) = shape.get("dimensions") else { return Ok(Vec::new()) };
    let dims = dims.as_array().ok_or_else(|| spec_error(path, "shape.dimensions is not a list"))?;
    dims.iter()
        .map(|d| {
            let n = match d {
                Value::String(s) => s.parse::<i64>().ok(),
                Value::Number(n) => n.as_i64(),
                _ => None,
            }
            .ok_or_else(|| spec_error(path, format!("bad dimension {d}")))?;
            Ok(if n < 0 { None } else { Some(n as usize) })
        })
        .collect()
}

fn parse_dtype(path: &str, value: &Value) -> Result<TfType, RldsError> {
    let name = value.get("dtype").and_then(Value::as_str).unwrap_or("float32");
    TfType::parse(name).ok_or_else(|| spec_error(path, format!("unknown dtype {name:?}")))
}

fn walk(value: &Value, path: &str, per_step: bool, sequences: usize, out: &mut Vec<Leaf>) -> Result<(), RldsError> {
    let join = |name: &str| if path.is_empty() { name.to_string() } else { format!("{path}/{name}") };
    let description = value.get("description").and_then(Value::as_str).map(str::to_string);
    let mut leaf = |kind: LeafKind| {
        out.push(Leaf {
            key: path.to_string(),
            per_step,
            extra_sequences: sequences,
            kind,
            description: description.clone(),
        });
    };
    if let Some(dict) = field(value, "featuresDict", "features_dict") {
        let features = dict
            .get("features")
            .and_then(Value::as_object)
            .ok_or_else(|| spec_error(path, "FeaturesDict without features"))?;
        for (name, child) in features {
            walk(child, &join(name), per_step, sequences, out)?;
        }
        return Ok(());
    }
    if let Some(sequence) = value.get("sequence") {
        let inner = sequence.get("feature").ok_or_else(|| spec_error(path, "Sequence without feature"))?;
        // The top-level `steps` Dataset makes every leaf below it per step; any other
        // Sequence adds a ragged (or episode-level variable-length) dimension.
        if path == STEPS && !per_step {
            return walk(inner, path, true, sequences, out);
        }
        return walk(inner, path, per_step, sequences + 1, out);
    }
    if let Some(image) = value.get("image") {
        let format = field(image, "encodingFormat", "encoding_format").and_then(Value::as_str).map(str::to_string);
        leaf(LeafKind::Image { shape: parse_shape(path, image)?, dtype: parse_dtype(path, image)?, format });
        return Ok(());
    }
    if value.get("text").is_some() {
        leaf(LeafKind::Text);
        return Ok(());
    }
    if let Some(tensor) = value.get("tensor") {
        let encoding = match tensor.get("encoding").and_then(Value::as_str).unwrap_or("none") {
            "none" | "" => Encoding::None,
            "bytes" => Encoding::Bytes,
            "zlib" => Encoding::Zlib,
            other => return Err(spec_error(path, format!("unknown tensor encoding {other:?}"))),
        };
        leaf(LeafKind::Tensor { dtype: parse_dtype(path, tensor)?, shape: parse_shape(path, tensor)?, encoding });
        return Ok(());
    }
    if field(value, "classLabel", "class_label").is_some() {
        leaf(LeafKind::Tensor { dtype: TfType::Numeric(DType::I64), shape: Vec::new(), encoding: Encoding::None });
        return Ok(());
    }
    Err(spec_error(path, format!("feature type {:?} is not supported", class_of(value))))
}

/// A FeaturesDict node holding `features`.
pub fn features_dict(features: Map<String, Value>) -> Value {
    json!({
        "pythonClassName": format!("{CLASS_PREFIX}features_dict.FeaturesDict"),
        "featuresDict": { "features": features },
    })
}

/// The `steps` Dataset node around a FeaturesDict of step features.
pub fn steps_dataset(step_features: Map<String, Value>) -> Value {
    json!({
        "pythonClassName": format!("{CLASS_PREFIX}dataset_feature.Dataset"),
        "sequence": { "feature": features_dict(step_features), "length": "-1" },
    })
}

fn shape_json(shape: &[usize]) -> Value {
    if shape.is_empty() {
        json!({})
    } else {
        json!({ "dimensions": shape.iter().map(|d| d.to_string()).collect::<Vec<_>>() })
    }
}

/// A Tensor (or, for a rank-0 shape, a Scalar) feature node.
pub fn tensor_feature(dtype: DType, shape: &[usize], description: Option<&str>) -> Value {
    let class = if shape.is_empty() { "scalar.Scalar" } else { "tensor_feature.Tensor" };
    let mut node = json!({
        "pythonClassName": format!("{CLASS_PREFIX}{class}"),
        "tensor": { "shape": shape_json(shape), "dtype": tf_dtype_name(dtype), "encoding": "none" },
    });
    if let Some(d) = description {
        node["description"] = json!(d);
    }
    node
}

pub fn text_feature(description: Option<&str>) -> Value {
    let mut node = json!({ "pythonClassName": format!("{CLASS_PREFIX}text_feature.Text"), "text": {} });
    if let Some(d) = description {
        node["description"] = json!(d);
    }
    node
}

/// An Image feature of encoded uint8 frames (`jpeg` or `png`).
pub fn image_feature(shape: &[usize], format: &str, description: Option<&str>) -> Value {
    let mut node = json!({
        "pythonClassName": format!("{CLASS_PREFIX}image_feature.Image"),
        "image": { "shape": shape_json(shape), "dtype": "uint8", "encodingFormat": format },
    });
    if let Some(d) = description {
        node["description"] = json!(d);
    }
    node
}

#[cfg(test)]
mod tests {
    use super::*;

    const NESTED: &str = r#"{
      "pythonClassName": "tensorflow_datasets.core.features.features_dict.FeaturesDict",
      "featuresDict": {"features": {
        "steps": {"pythonClassName": "tensorflow_datasets.core.features.dataset_feature.Dataset",
          "sequence": {"feature": {"featuresDict": {"features": {
            "observation": {"featuresDict": {"features": {
              "clip_function_input/base_pose_tool_reached": {"tensor": {"shape": {"dimensions": ["7"]}, "dtype": "float32", "encoding": "none"}},
              "image": {"image": {"shape": {"dimensions": ["64", "64", "3"]}, "dtype": "uint8", "encodingFormat": "jpeg"}},
              "points": {"sequence": {"feature": {"tensor": {"shape": {"dimensions": ["3"]}, "dtype": "float32"}}, "length": "-1"}}
            }}},
            "is_first": {"tensor": {"shape": {}, "dtype": "bool", "encoding": "none"}},
            "blob": {"tensor": {"shape": {"dimensions": ["-1", "-1"]}, "dtype": "uint8", "encoding": "zlib"}}
          }}}, "length": "-1"}},
        "episode_metadata": {"featuresDict": {"features": {
          "file_path": {"text": {}},
          "label": {"class_label": {"names": ["a"]}}
        }}}
      }}
    }"#;

    #[test]
    fn keys_with_slashes_and_nesting_flatten_by_walking() {
        let tree = FeatureTree::parse(NESTED).unwrap();
        let keys: Vec<_> = tree.leaves.iter().map(|l| (l.key.as_str(), l.per_step, l.extra_sequences)).collect();
        assert!(keys.contains(&("steps/observation/clip_function_input/base_pose_tool_reached", true, 0)));
        assert!(keys.contains(&("steps/observation/points", true, 1)));
        assert!(keys.contains(&("episode_metadata/file_path", false, 0)));
        let leaf = tree.leaf("steps/observation/clip_function_input/base_pose_tool_reached").unwrap();
        assert_eq!(leaf.name(), "observation/clip_function_input/base_pose_tool_reached");
        assert_eq!(leaf.fixed_elements(), Some(7));
        assert_eq!(tree.length_key().unwrap().key, "steps/is_first");
        let blob = tree.leaf("steps/blob").unwrap();
        assert_eq!(
            blob.kind,
            LeafKind::Tensor { dtype: TfType::Numeric(DType::U8), shape: vec![None, None], encoding: Encoding::Zlib }
        );
        assert_eq!(tree.leaf("episode_metadata/label").unwrap().fixed_elements(), Some(1));
    }

    #[test]
    fn declaring_provenance_adds_leaves() {
        let mut tree = FeatureTree::parse(NESTED).unwrap();
        tree.declare(true, "scizor_is_sample", tensor_feature(DType::Bool, &[], None)).unwrap();
        tree.declare(false, "scizor_source_start", tensor_feature(DType::I64, &[], None)).unwrap();
        let again = FeatureTree::parse(&tree.to_json_text()).unwrap();
        assert!(again.leaf("steps/scizor_is_sample").unwrap().per_step);
        assert!(!again.leaf("episode_metadata/scizor_source_start").unwrap().per_step);
    }

    #[test]
    fn unsupported_types_name_the_feature() {
        let text = r#"{"featuresDict": {"features": {"steps": {"sequence": {"feature": {"featuresDict": {"features": {
            "audio": {"audio": {}} }}}}}}}}"#;
        let RldsError::Spec { path, .. } = FeatureTree::parse(text).unwrap_err() else { panic!("not a spec error") };
        assert_eq!(path, "steps/audio");
    }
}
