//! `tf.train.Example` (tensorflow/core/example/{example,feature}.proto) as hand-written prost
//! messages, so neither protoc nor TensorFlow is needed.
//!
//! The `map<string, Feature>` is declared as a repeated entry message, which is the same wire
//! format: it keeps the order entries were stored in, so an episode copied through this model
//! is written back in its own key order.

use bytes::{Buf, Bytes};
use prost::encoding::{decode_key, decode_varint, WireType};
use prost::Message;

#[derive(Clone, PartialEq, Message)]
pub struct Example {
    #[prost(message, optional, tag = "1")]
    pub features: Option<Features>,
}

#[derive(Clone, PartialEq, Message)]
pub struct Features {
    #[prost(message, repeated, tag = "1")]
    pub feature: Vec<FeatureEntry>,
}

#[derive(Clone, PartialEq, Message)]
pub struct FeatureEntry {
    #[prost(string, tag = "1")]
    pub key: String,
    #[prost(message, optional, tag = "2")]
    pub value: Option<Feature>,
}

#[derive(Clone, PartialEq, Message)]
pub struct Feature {
    #[prost(oneof = "Kind", tags = "1, 2, 3")]
    pub kind: Option<Kind>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
pub enum Kind {
    #[prost(message, tag = "1")]
    BytesList(BytesList),
    #[prost(message, tag = "2")]
    FloatList(FloatList),
    #[prost(message, tag = "3")]
    Int64List(Int64List),
}

#[derive(Clone, PartialEq, Message)]
pub struct BytesList {
    #[prost(bytes = "bytes", repeated, tag = "1")]
    pub value: Vec<Bytes>,
}

#[derive(Clone, PartialEq, Message)]
pub struct FloatList {
    #[prost(float, repeated, tag = "1")]
    pub value: Vec<f32>,
}

#[derive(Clone, PartialEq, Message)]
pub struct Int64List {
    #[prost(int64, repeated, tag = "1")]
    pub value: Vec<i64>,
}

impl Kind {
    pub fn len(&self) -> usize {
        match self {
            Kind::BytesList(l) => l.value.len(),
            Kind::FloatList(l) => l.value.len(),
            Kind::Int64List(l) => l.value.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The proto name of the list kind, for error messages.
    pub fn name(&self) -> &'static str {
        match self {
            Kind::BytesList(_) => "bytes_list",
            Kind::FloatList(_) => "float_list",
            Kind::Int64List(_) => "int64_list",
        }
    }

    /// Elements `[start, end)` as a list of the same kind. Bytes are shared, not copied.
    pub fn slice(&self, start: usize, end: usize) -> Kind {
        match self {
            Kind::BytesList(l) => Kind::BytesList(BytesList { value: l.value[start..end].to_vec() }),
            Kind::FloatList(l) => Kind::FloatList(FloatList { value: l.value[start..end].to_vec() }),
            Kind::Int64List(l) => Kind::Int64List(Int64List { value: l.value[start..end].to_vec() }),
        }
    }
}

impl Example {
    /// The entries of the example, in stored order.
    pub fn entries(&self) -> &[FeatureEntry] {
        self.features.as_ref().map(|f| f.feature.as_slice()).unwrap_or(&[])
    }

    pub fn from_entries(entries: Vec<FeatureEntry>) -> Self {
        Example { features: Some(Features { feature: entries }) }
    }
}

impl FeatureEntry {
    pub fn new(key: impl Into<String>, kind: Kind) -> Self {
        FeatureEntry { key: key.into(), value: Some(Feature { kind: Some(kind) }) }
    }

    pub fn kind(&self) -> Option<&Kind> {
        self.value.as_ref().and_then(|f| f.kind.as_ref())
    }
}

/// Counts the elements of one feature without decoding the rest of the Example: what
/// listing a dataset needs to learn each episode's length while skipping over the images.
///
/// Returns `Ok(None)` when the key is absent, and an error text when the bytes are not a
/// well-formed Example.
pub fn count_elements(payload: &[u8], wanted: &str) -> Result<Option<usize>, String> {
    let mut example = payload;
    while example.has_remaining() {
        let (tag, wire) = decode_key(&mut example).map_err(|e| e.to_string())?;
        if tag != 1 || wire != WireType::LengthDelimited {
            skip(&mut example, wire)?;
            continue;
        }
        let mut features = take_len(&mut example)?;
        while features.has_remaining() {
            let (tag, wire) = decode_key(&mut features).map_err(|e| e.to_string())?;
            if tag != 1 || wire != WireType::LengthDelimited {
                skip(&mut features, wire)?;
                continue;
            }
            let entry = take_len(&mut features)?;
            if let Some(count) = count_in_entry(entry, wanted)? {
                return Ok(Some(count));
            }
        }
    }
    Ok(None)
}

fn count_in_entry(mut entry: &[u8], wanted: &str) -> Result<Option<usize>, String> {
    let mut matched = false;
    let mut value: Option<&[u8]> = None;
    while entry.has_remaining() {
        let (tag, wire) = decode_key(&mut entry).map_err(|e| e.to_string())?;
        match (tag, wire) {
            (1, WireType::LengthDelimited) => {
                let key = take_len(&mut entry)?;
                if key != wanted.as_bytes() {
                    return Ok(None);
                }
                matched = true;
            }
            (2, WireType::LengthDelimited) => value = Some(take_len(&mut entry)?),
            _ => skip(&mut entry, wire)?,
        }
    }
    match (matched, value) {
        (true, Some(v)) => count_list(v).map(Some),
        (true, None) => Ok(Some(0)),
        _ => Ok(None),
    }
}

/// Elements in a Feature: bytes entries, or floats / int64s packed or not.
fn count_list(mut feature: &[u8]) -> Result<usize, String> {
    let mut count = 0;
    while feature.has_remaining() {
        let (kind, wire) = decode_key(&mut feature).map_err(|e| e.to_string())?;
        if wire != WireType::LengthDelimited {
            skip(&mut feature, wire)?;
            continue;
        }
        let mut list = take_len(&mut feature)?;
        while list.has_remaining() {
            let (_, wire) = decode_key(&mut list).map_err(|e| e.to_string())?;
            match (kind, wire) {
                (2, WireType::LengthDelimited) => count += take_len(&mut list)?.len() / 4,
                (3, WireType::LengthDelimited) => {
                    let mut packed = take_len(&mut list)?;
                    while packed.has_remaining() {
                        decode_varint(&mut packed).map_err(|e| e.to_string())?;
                        count += 1;
                    }
                }
                (_, wire) => {
                    skip(&mut list, wire)?;
                    count += 1;
                }
            }
        }
    }
    Ok(count)
}

fn take_len<'a>(buf: &mut &'a [u8]) -> Result<&'a [u8], String> {
    let len = decode_varint(buf).map_err(|e| e.to_string())? as usize;
    if len > buf.len() {
        return Err(format!("a field of {len} bytes runs past the end of the record"));
    }
    let (head, tail) = buf.split_at(len);
    *buf = tail;
    Ok(head)
}

fn skip(buf: &mut &[u8], wire: WireType) -> Result<(), String> {
    match wire {
        WireType::Varint => decode_varint(buf).map(|_| ()).map_err(|e| e.to_string()),
        WireType::SixtyFourBit if buf.len() >= 8 => {
            buf.advance(8);
            Ok(())
        }
        WireType::ThirtyTwoBit if buf.len() >= 4 => {
            buf.advance(4);
            Ok(())
        }
        WireType::LengthDelimited => take_len(buf).map(|_| ()),
        other => Err(format!("unexpected protobuf wire type {other:?}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Example {
        Example::from_entries(vec![
            FeatureEntry::new("steps/reward", Kind::FloatList(FloatList { value: vec![0.5; 10] })),
            FeatureEntry::new(
                "steps/image",
                Kind::BytesList(BytesList { value: (0..10).map(|i| Bytes::from(vec![i as u8; 100])).collect() }),
            ),
            FeatureEntry::new("steps/is_first", Kind::Int64List(Int64List { value: vec![1, 0, 0, -5] })),
        ])
    }

    #[test]
    fn round_trip_keeps_entry_order() {
        let bytes = sample().encode_to_vec();
        let back = Example::decode(Bytes::from(bytes)).unwrap();
        let keys: Vec<_> = back.entries().iter().map(|e| e.key.as_str()).collect();
        assert_eq!(keys, ["steps/reward", "steps/image", "steps/is_first"]);
        assert_eq!(back, sample());
    }

    #[test]
    fn counting_skips_other_features() {
        let bytes = sample().encode_to_vec();
        assert_eq!(count_elements(&bytes, "steps/reward").unwrap(), Some(10));
        assert_eq!(count_elements(&bytes, "steps/image").unwrap(), Some(10));
        assert_eq!(count_elements(&bytes, "steps/is_first").unwrap(), Some(4));
        assert_eq!(count_elements(&bytes, "steps/missing").unwrap(), None);
        assert!(count_elements(&bytes[..bytes.len() - 7], "steps/is_first").is_err());
    }

    #[test]
    fn unpacked_floats_are_read() {
        // FloatList with two unpacked floats: tag 1 wire 5 each.
        let mut list = Vec::new();
        for v in [1.5f32, -2.0] {
            list.push(0x0d);
            list.extend_from_slice(&v.to_le_bytes());
        }
        let decoded = FloatList::decode(list.as_slice()).unwrap();
        assert_eq!(decoded.value, vec![1.5, -2.0]);
        let mut feature = vec![0x12, list.len() as u8];
        feature.extend_from_slice(&list);
        assert_eq!(count_list(&feature).unwrap(), 2);
    }
}
