//! dataset_info.json: name, version, splits with exact shard lengths, and the shard file
//! template. The JSON is kept whole so fields this driver does not use (description,
//! citation, moduleName, releaseNotes) travel unchanged into a rewrite.

use serde_json::{json, Value};

pub const DEFAULT_TEMPLATE: &str = "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}";

#[derive(Clone, Debug, PartialEq)]
pub struct SplitInfo {
    pub name: String,
    pub shard_lengths: Vec<u64>,
    pub num_bytes: Option<u64>,
    pub template: String,
}

#[derive(Clone, Debug)]
pub struct DatasetInfoFile {
    pub name: String,
    pub version: String,
    pub file_format: String,
    pub splits: Vec<SplitInfo>,
    pub json: Value,
}

/// int64 fields are JSON strings in TFDS output; numbers are accepted too.
fn as_u64(value: &Value) -> Option<u64> {
    match value {
        Value::String(s) => s.parse().ok(),
        Value::Number(n) => n.as_u64(),
        _ => None,
    }
}

/// `x.y.z` with numbers and no leading zeros, the rule TFDS enforces.
pub fn is_valid_version(version: &str) -> bool {
    let parts: Vec<_> = version.split('.').collect();
    parts.len() == 3
        && parts
            .iter()
            .all(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit()) && (p.len() == 1 || !p.starts_with('0')))
}

impl DatasetInfoFile {
    /// Parses and checks what TFDS needs to load the dataset; the message names the field.
    pub fn parse(text: &str) -> Result<DatasetInfoFile, String> {
        let json: Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
        let name = json.get("name").and_then(Value::as_str).unwrap_or("").to_string();
        if name.is_empty() {
            return Err("no `name`".into());
        }
        let version = json.get("version").and_then(Value::as_str).unwrap_or("").to_string();
        if !is_valid_version(&version) {
            return Err(if version.is_empty() {
                "no `version` (TFDS: Invalid version '')".into()
            } else {
                format!("invalid `version` {version:?}: must be x.y.z")
            });
        }
        let file_format = json.get("fileFormat").and_then(Value::as_str).unwrap_or("tfrecord").to_string();
        if file_format != "tfrecord" {
            return Err(format!("fileFormat {file_format:?}: only tfrecord datasets are supported"));
        }
        let raw_splits = json.get("splits").and_then(Value::as_array).ok_or("no `splits` list")?;
        let mut splits = Vec::new();
        for split in raw_splits {
            let split_name = split.get("name").and_then(Value::as_str).ok_or("a split without `name`")?.to_string();
            let lengths = split.get("shardLengths").and_then(Value::as_array).ok_or_else(|| {
                format!("split {split_name}: no `shardLengths` (TFDS cannot read a split without them)")
            })?;
            let shard_lengths = lengths
                .iter()
                .map(|v| as_u64(v).ok_or_else(|| format!("split {split_name}: bad shard length {v}")))
                .collect::<Result<Vec<_>, _>>()?;
            let template =
                split.get("filepathTemplate").and_then(Value::as_str).unwrap_or(DEFAULT_TEMPLATE).to_string();
            let num_bytes = split.get("numBytes").and_then(as_u64);
            splits.push(SplitInfo { name: split_name, shard_lengths, num_bytes, template });
        }
        Ok(DatasetInfoFile { name, version, file_format, splits, json })
    }

    /// A dataset_info.json for a dataset this tool creates.
    pub fn fresh(name: &str, version: &str, description: &str) -> DatasetInfoFile {
        let json = json!({
            "name": name, "version": version, "fileFormat": "tfrecord",
            "description": description, "splits": [],
        });
        DatasetInfoFile {
            name: name.into(),
            version: version.into(),
            file_format: "tfrecord".into(),
            splits: Vec::new(),
            json,
        }
    }

    /// The JSON with the given name and splits, keys sorted and int64 as strings like TFDS's
    /// `MessageToJson(sort_keys=True)`.
    pub fn to_json_text(&self) -> String {
        let mut json = self.json.clone();
        json["name"] = json!(self.name);
        json["version"] = json!(self.version);
        json["splits"] = Value::Array(
            self.splits
                .iter()
                .map(|s| {
                    let mut split = json!({
                        "name": s.name,
                        "filepathTemplate": s.template,
                        "shardLengths": s.shard_lengths.iter().map(|n| n.to_string()).collect::<Vec<_>>(),
                    });
                    if let Some(n) = s.num_bytes {
                        split["numBytes"] = json!(n.to_string());
                    }
                    split
                })
                .collect(),
        );
        // TFDS writes this file with sorted keys (protobuf's MessageToJson, sort_keys=True);
        // sorting here keeps a rewrite byte-identical whatever order the map keeps.
        let mut text = serde_json::to_string_pretty(&sorted_keys(json)).expect("a JSON value serialises");
        text.push('\n');
        text
    }
}

fn sorted_keys(value: Value) -> Value {
    match value {
        Value::Object(map) => {
            let mut entries: Vec<(String, Value)> = map.into_iter().collect();
            entries.sort_by(|a, b| a.0.cmp(&b.0));
            Value::Object(entries.into_iter().map(|(k, v)| (k, sorted_keys(v))).collect())
        }
        Value::Array(items) => Value::Array(items.into_iter().map(sorted_keys).collect()),
        other => other,
    }
}

/// The file name of shard `index` of `count` (tensorflow_datasets/core/naming.py).
pub fn shard_file_name(
    template: &str,
    dataset: &str,
    split: &str,
    file_format: &str,
    index: usize,
    count: usize,
) -> String {
    let width = count.to_string().len().max(5);
    template
        .replace("{DATASET}", dataset)
        .replace("{SPLIT}", split)
        .replace("{FILEFORMAT}", file_format)
        .replace("{SHARD_X_OF_Y}", &format!("{index:0width$}-of-{count:0width$}"))
        .replace("{SHARD_INDEX}", &format!("{index:0width$}"))
        .replace("{NUM_SHARDS}", &format!("{count:0width$}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_names_follow_the_template() {
        assert_eq!(
            shard_file_name(DEFAULT_TEMPLATE, "bridge_dataset", "train", "tfrecord", 1, 2),
            "bridge_dataset-train.tfrecord-00001-of-00002"
        );
        assert_eq!(
            shard_file_name(DEFAULT_TEMPLATE, "x", "val", "tfrecord", 7, 123456),
            "x-val.tfrecord-000007-of-123456"
        );
        assert_eq!(
            shard_file_name(
                "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_INDEX}",
                "language_table",
                "train",
                "tfrecord",
                0,
                1
            ),
            "language_table-train.tfrecord-00000"
        );
    }

    #[test]
    fn versions_and_missing_fields_are_checked() {
        assert!(is_valid_version("1.0.0"));
        assert!(!is_valid_version("1.0"));
        assert!(!is_valid_version("01.0.0"));
        assert!(DatasetInfoFile::parse(r#"{"name": "a", "splits": []}"#).unwrap_err().contains("version"));
        let err =
            DatasetInfoFile::parse(r#"{"name": "a", "version": "1.0.0", "splits": [{"name": "train"}]}"#).unwrap_err();
        assert!(err.contains("shardLengths"), "{err}");
    }

    #[test]
    fn written_json_keeps_unknown_fields_and_uses_string_ints() {
        let text = r#"{"name": "a", "version": "1.0.0", "moduleName": "m", "splits": [{"name": "train", "shardLengths": ["3"], "numBytes": "10"}]}"#;
        let mut info = DatasetInfoFile::parse(text).unwrap();
        assert_eq!(info.splits[0].shard_lengths, vec![3]);
        info.splits[0].shard_lengths = vec![2, 1];
        info.splits[0].num_bytes = Some(9);
        let out: Value = serde_json::from_str(&info.to_json_text()).unwrap();
        assert_eq!(out["moduleName"], "m");
        assert_eq!(out["splits"][0]["shardLengths"], json!(["2", "1"]));
        assert_eq!(out["splits"][0]["numBytes"], json!("9"));
        assert_eq!(out["splits"][0]["filepathTemplate"], json!(DEFAULT_TEMPLATE));
    }
}
