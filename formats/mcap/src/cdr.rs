//! ROS 2 CDR payloads (MCAP message encoding `cdr`) decoded from a [`MessageRegistry`] into a
//! dynamic [`Value`] tree, plus typed fast paths for the common robot messages.
//!
//! Wire rules (format-mcap.md §5, checked against the rosbag2 and rerun test bags):
//! * a 4-byte encapsulation header: `00 01` = classic CDR little-endian, `00 00` = classic CDR
//!   big-endian, then two option bytes. Parameter-list (`00 02`/`00 03`) and XCDR2
//!   (`00 06`..`00 0B`) payloads are refused.
//! * alignment origin = the first byte after the header; every primitive is aligned to its own
//!   size, **8-byte types to 8** (classic CDR / XCDR1 as Fast-DDS and Cyclone write for ROS 2;
//!   `test_msgs/BasicTypes` puts `float64` at 8 and `int64` at 32, and JointState's `float64[]`
//!   start on 8-byte boundaries).
//! * `string`: u32 length including the NUL, the bytes, the NUL. `wstring`: u32 count of code
//!   units, then 4 bytes per unit, no terminator (Fast-CDR 1.x `wchar_t`; not seen in any test
//!   file, so unverified).
//! * `T[]` / `T[<=N]`: u32 count then the elements; `T[N]`: the elements only.
//! * a message without fields carries one dummy byte (`structure_needs_at_least_one_member`);
//!   at top level it may be missing.
//! * trailing bytes after the last field (padding) are ignored.
//!
//! Error offsets are positions in the message bytes **including** the 4-byte header.

use std::fmt;
use std::sync::Arc;

mod typed;

pub use typed::*;

use crate::error::McapError;
use crate::ros2msg::{self, ArrayKind, BaseType, FieldType, MessageDefinition, MessageRegistry, PrimitiveType};

/// A decoded value. Exact wire types are kept (a converter can keep dtypes): `byte` and `char`
/// decode as [`Value::U8`]; arrays of `uint8`/`byte`/`char` (fixed or sequence) as
/// [`Value::Bytes`]; arrays of the other primitives as typed vectors; arrays of strings and
/// messages as [`Value::Array`]; messages as [`Value::Struct`] (fields in definition order).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    I8(i8),
    U8(u8),
    I16(i16),
    U16(u16),
    I32(i32),
    U32(u32),
    I64(i64),
    U64(u64),
    F32(f32),
    F64(f64),
    String(String),
    Bytes(Vec<u8>),
    BoolArray(Vec<bool>),
    I8Array(Vec<i8>),
    I16Array(Vec<i16>),
    U16Array(Vec<u16>),
    I32Array(Vec<i32>),
    U32Array(Vec<u32>),
    I64Array(Vec<i64>),
    U64Array(Vec<u64>),
    F32Array(Vec<f32>),
    F64Array(Vec<f64>),
    Array(Vec<Value>),
    Struct(Vec<(Arc<str>, Value)>),
}

impl Value {
    /// A field of a struct.
    pub fn get(&self, name: &str) -> Option<&Value> {
        match self {
            Value::Struct(fields) => fields.iter().find(|(n, _)| &**n == name).map(|(_, v)| v),
            _ => None,
        }
    }

    /// A nested field by a dotted path (`header.stamp.sec`); `name.3` indexes arrays.
    pub fn path(&self, path: &str) -> Option<&Value> {
        let mut v = self;
        for seg in path.split('.') {
            v = match (v, seg.parse::<usize>()) {
                (Value::Array(a), Ok(i)) => a.get(i)?,
                _ => v.get(seg)?,
            };
        }
        Some(v)
    }

    /// Any integer or float as f64.
    pub fn as_f64(&self) -> Option<f64> {
        Some(match *self {
            Value::I8(x) => x as f64,
            Value::U8(x) => x as f64,
            Value::I16(x) => x as f64,
            Value::U16(x) => x as f64,
            Value::I32(x) => x as f64,
            Value::U32(x) => x as f64,
            Value::I64(x) => x as f64,
            Value::U64(x) => x as f64,
            Value::F32(x) => x as f64,
            Value::F64(x) => x,
            _ => return None,
        })
    }

    /// Any integer as i128 (lossless for every CDR integer).
    pub fn as_i128(&self) -> Option<i128> {
        Some(match *self {
            Value::Bool(b) => b as i128,
            Value::I8(x) => x as i128,
            Value::U8(x) => x as i128,
            Value::I16(x) => x as i128,
            Value::U16(x) => x as i128,
            Value::I32(x) => x as i128,
            Value::U32(x) => x as i128,
            Value::I64(x) => x as i128,
            Value::U64(x) => x as i128,
            _ => return None,
        })
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_bytes(&self) -> Option<&[u8]> {
        match self {
            Value::Bytes(b) => Some(b),
            _ => None,
        }
    }

    pub fn as_f64_slice(&self) -> Option<&[f64]> {
        match self {
            Value::F64Array(v) => Some(v),
            _ => None,
        }
    }

    /// Number of elements of an array value (any kind), None for scalars and structs.
    pub fn array_len(&self) -> Option<usize> {
        Some(match self {
            Value::Bytes(v) => v.len(),
            Value::BoolArray(v) => v.len(),
            Value::I8Array(v) => v.len(),
            Value::I16Array(v) => v.len(),
            Value::U16Array(v) => v.len(),
            Value::I32Array(v) => v.len(),
            Value::U32Array(v) => v.len(),
            Value::I64Array(v) => v.len(),
            Value::U64Array(v) => v.len(),
            Value::F32Array(v) => v.len(),
            Value::F64Array(v) => v.len(),
            Value::Array(v) => v.len(),
            _ => return None,
        })
    }

    /// JSON for debugging and tests: structs become objects, every array a JSON array
    /// (bytes as numbers), non-finite floats the strings `"NaN"`, `"inf"`, `"-inf"`.
    pub fn to_json(&self) -> serde_json::Value {
        use serde_json::Value as J;
        fn f(x: f64) -> J {
            if x.is_finite() {
                serde_json::Number::from_f64(x).map(J::Number).unwrap_or(J::Null)
            } else if x.is_nan() {
                J::String("NaN".into())
            } else if x > 0.0 {
                J::String("inf".into())
            } else {
                J::String("-inf".into())
            }
        }
        fn arr<T: Copy>(v: &[T], g: impl Fn(T) -> J) -> J {
            J::Array(v.iter().map(|x| g(*x)).collect())
        }
        match self {
            Value::Bool(b) => J::Bool(*b),
            Value::I8(x) => J::from(*x),
            Value::U8(x) => J::from(*x),
            Value::I16(x) => J::from(*x),
            Value::U16(x) => J::from(*x),
            Value::I32(x) => J::from(*x),
            Value::U32(x) => J::from(*x),
            Value::I64(x) => J::from(*x),
            Value::U64(x) => J::from(*x),
            Value::F32(x) => f(*x as f64),
            Value::F64(x) => f(*x),
            Value::String(s) => J::String(s.clone()),
            Value::Bytes(v) => arr(v, J::from),
            Value::BoolArray(v) => arr(v, J::Bool),
            Value::I8Array(v) => arr(v, J::from),
            Value::I16Array(v) => arr(v, J::from),
            Value::U16Array(v) => arr(v, J::from),
            Value::I32Array(v) => arr(v, J::from),
            Value::U32Array(v) => arr(v, J::from),
            Value::I64Array(v) => arr(v, J::from),
            Value::U64Array(v) => arr(v, J::from),
            Value::F32Array(v) => arr(v, |x| f(x as f64)),
            Value::F64Array(v) => arr(v, f),
            Value::Array(v) => J::Array(v.iter().map(Value::to_json).collect()),
            Value::Struct(fields) => J::Object(fields.iter().map(|(n, v)| (n.to_string(), v.to_json())).collect()),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Errors

/// What went wrong inside the payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DataErrorKind {
    /// Needed `needed` bytes at the offset, only `available` left.
    Eof { needed: usize, available: usize },
    /// A string without its NUL, or not UTF-8.
    BadString(String),
    /// A bounded sequence or string longer than its bound.
    BoundExceeded { len: usize, bound: usize },
}

impl fmt::Display for DataErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DataErrorKind::Eof { needed, available } => {
                write!(f, "message ends early: needs {needed} bytes, {available} left")
            }
            DataErrorKind::BadString(m) => write!(f, "bad string: {m}"),
            DataErrorKind::BoundExceeded { len, bound } => {
                write!(f, "length {len} exceeds the bound {bound}")
            }
        }
    }
}

#[derive(Debug, Clone)]
enum Seg {
    Field(Arc<str>),
    Static(&'static str),
    Index(usize),
}

/// Error inside the payload, its path built while unwinding (nothing is spent on success).
#[derive(Debug, Clone)]
struct DataErr {
    rev_path: Vec<Seg>,
    offset: usize,
    kind: DataErrorKind,
}

impl DataErr {
    fn at(self, seg: Seg) -> Self {
        let mut s = self;
        s.rev_path.push(seg);
        s
    }

    fn into_error(self, type_name: &str) -> McapError {
        let mut path = String::new();
        for seg in self.rev_path.iter().rev() {
            match seg {
                Seg::Index(i) => path.push_str(&format!("[{i}]")),
                Seg::Field(n) => {
                    if !path.is_empty() {
                        path.push('.');
                    }
                    path.push_str(n);
                }
                Seg::Static(n) => {
                    if !path.is_empty() {
                        path.push('.');
                    }
                    path.push_str(n);
                }
            }
        }
        if path.is_empty() {
            path.push_str("<message>");
        }
        McapError::Data { type_name: type_name.to_string(), path, offset: self.offset + HEADER_LEN, kind: self.kind }
    }
}

type R<T> = Result<T, DataErr>;

// ---------------------------------------------------------------------------------------------
// Reader

const HEADER_LEN: usize = 4;

/// Cursor over one CDR payload (after the encapsulation header).
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
    little_endian: bool,
}

macro_rules! prim_reader {
    ($name:ident, $t:ty, $n:expr) => {
        fn $name(&mut self) -> R<$t> {
            let b = self.take_aligned($n)?;
            let a: [u8; $n] = b.try_into().expect("length checked");
            Ok(if self.little_endian { <$t>::from_le_bytes(a) } else { <$t>::from_be_bytes(a) })
        }
    };
}

macro_rules! vec_reader {
    ($name:ident, $t:ty, $n:expr) => {
        fn $name(&mut self, count: usize) -> R<Vec<$t>> {
            if count == 0 {
                return Ok(Vec::new());
            }
            self.align($n);
            let bytes = self.take(count.checked_mul($n).unwrap_or(usize::MAX))?;
            let le = self.little_endian;
            Ok(bytes
                .chunks_exact($n)
                .map(|c| {
                    let a: [u8; $n] = c.try_into().expect("exact chunks");
                    if le {
                        <$t>::from_le_bytes(a)
                    } else {
                        <$t>::from_be_bytes(a)
                    }
                })
                .collect())
        }
    };
}

impl<'a> CdrReader<'a> {
    /// Check the encapsulation header and position after it.
    pub fn new(bytes: &'a [u8]) -> Result<Self, McapError> {
        if bytes.len() < HEADER_LEN {
            return Err(McapError::Encapsulation(format!(
                "payload of {} bytes is shorter than the 4-byte header",
                bytes.len()
            )));
        }
        let little_endian = match (bytes[0], bytes[1]) {
            (0, 1) => true,
            (0, 0) => false,
            (0, 2) | (0, 3) => {
                return Err(McapError::Encapsulation(format!(
                    "PL_CDR (parameter list, id {:02x}{:02x}) is not supported",
                    bytes[0], bytes[1]
                )))
            }
            (0, 6..=0x0b) => {
                return Err(McapError::Encapsulation(format!(
                    "XCDR2 encapsulation (id {:02x}{:02x}) is not supported",
                    bytes[0], bytes[1]
                )))
            }
            (a, b) => return Err(McapError::Encapsulation(format!("unknown encapsulation id {a:02x}{b:02x}"))),
        };
        Ok(CdrReader { buf: &bytes[HEADER_LEN..], pos: 0, little_endian })
    }

    pub fn is_little_endian(&self) -> bool {
        self.little_endian
    }

    /// Position in the message bytes, header included.
    pub fn offset(&self) -> usize {
        self.pos + HEADER_LEN
    }

    /// Bytes left after the cursor.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn eof(&self, needed: usize) -> DataErr {
        DataErr {
            rev_path: Vec::new(),
            offset: self.pos,
            kind: DataErrorKind::Eof { needed, available: self.remaining() },
        }
    }

    fn align(&mut self, n: usize) {
        let pad = (n - self.pos % n) % n;
        // Padding past the end is only an error if something is read there.
        self.pos = (self.pos + pad).min(self.buf.len().max(self.pos));
    }

    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        if n > self.remaining() {
            return Err(self.eof(n));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn take_aligned(&mut self, n: usize) -> R<&'a [u8]> {
        let pad = (n - self.pos % n) % n;
        if pad + n > self.remaining() {
            let e = self.eof(pad + n);
            return Err(e);
        }
        self.pos += pad;
        self.take(n)
    }

    fn u8(&mut self) -> R<u8> {
        Ok(self.take(1)?[0])
    }
    prim_reader!(u16, u16, 2);
    prim_reader!(i16, i16, 2);
    prim_reader!(u32, u32, 4);
    prim_reader!(i32, i32, 4);
    prim_reader!(f32, f32, 4);
    prim_reader!(u64, u64, 8);
    prim_reader!(i64, i64, 8);
    prim_reader!(f64, f64, 8);
    vec_reader!(vec_i16, i16, 2);
    vec_reader!(vec_u16, u16, 2);
    vec_reader!(vec_i32, i32, 4);
    vec_reader!(vec_u32, u32, 4);
    vec_reader!(vec_f32, f32, 4);
    vec_reader!(vec_i64, i64, 8);
    vec_reader!(vec_u64, u64, 8);
    vec_reader!(vec_f64, f64, 8);

    /// A sequence count, checked against the bytes left (each element takes at least
    /// `min_elem` bytes; 0 = no check) so a corrupt count cannot allocate.
    fn count(&mut self, min_elem: usize, bound: Option<usize>) -> R<usize> {
        let start = self.pos;
        let n = self.u32()? as usize;
        if let Some(b) = bound {
            if n > b {
                return Err(DataErr {
                    rev_path: Vec::new(),
                    offset: start,
                    kind: DataErrorKind::BoundExceeded { len: n, bound: b },
                });
            }
        }
        let need = n.saturating_mul(min_elem);
        if min_elem > 0 && need > self.remaining() {
            return Err(self.eof(need));
        }
        Ok(n)
    }

    /// A `string` borrowed from the payload.
    fn str_ref(&mut self, bound: Option<usize>) -> R<&'a str> {
        let start = self.pos.div_ceil(4) * 4;
        let len = self.u32()? as usize;
        if len == 0 {
            // Not valid CDR (the NUL is counted), but some writers emit it for "".
            return Ok("");
        }
        let bad = |m: String| DataErr { rev_path: Vec::new(), offset: start, kind: DataErrorKind::BadString(m) };
        if len > self.remaining() {
            return Err(bad(format!("length {len} but only {} bytes left", self.remaining())));
        }
        let b = self.take(len)?;
        if b[len - 1] != 0 {
            return Err(bad(format!("length {len} does not end in a NUL byte")));
        }
        let s = std::str::from_utf8(&b[..len - 1]).map_err(|e| bad(format!("not UTF-8 ({e})")))?;
        if let Some(bound) = bound {
            if s.len() > bound {
                return Err(DataErr {
                    rev_path: Vec::new(),
                    offset: start,
                    kind: DataErrorKind::BoundExceeded { len: s.len(), bound },
                });
            }
        }
        Ok(s)
    }

    fn wstring(&mut self, bound: Option<usize>) -> R<String> {
        let n = self.count(4, bound)?;
        let units = self.vec_u32(n)?;
        let s: String = units.iter().map(|&u| char::from_u32(u).unwrap_or(char::REPLACEMENT_CHARACTER)).collect();
        Ok(s)
    }
}

// ---------------------------------------------------------------------------------------------
// Generic decoding

fn decode_prim(r: &mut CdrReader<'_>, p: PrimitiveType) -> R<Value> {
    use PrimitiveType::*;
    Ok(match p {
        Bool => Value::Bool(r.u8()? != 0),
        Byte | Char | UInt8 => Value::U8(r.u8()?),
        Int8 => Value::I8(r.u8()? as i8),
        Int16 => Value::I16(r.i16()?),
        UInt16 => Value::U16(r.u16()?),
        Int32 => Value::I32(r.i32()?),
        UInt32 => Value::U32(r.u32()?),
        Int64 => Value::I64(r.i64()?),
        UInt64 => Value::U64(r.u64()?),
        Float32 => Value::F32(r.f32()?),
        Float64 => Value::F64(r.f64()?),
    })
}

fn decode_prim_array(r: &mut CdrReader<'_>, p: PrimitiveType, n: usize) -> R<Value> {
    use PrimitiveType::*;
    Ok(match p {
        Byte | Char | UInt8 => Value::Bytes(r.take(n)?.to_vec()),
        Bool => Value::BoolArray(r.take(n)?.iter().map(|&b| b != 0).collect()),
        Int8 => Value::I8Array(r.take(n)?.iter().map(|&b| b as i8).collect()),
        Int16 => Value::I16Array(r.vec_i16(n)?),
        UInt16 => Value::U16Array(r.vec_u16(n)?),
        Int32 => Value::I32Array(r.vec_i32(n)?),
        UInt32 => Value::U32Array(r.vec_u32(n)?),
        Int64 => Value::I64Array(r.vec_i64(n)?),
        UInt64 => Value::U64Array(r.vec_u64(n)?),
        Float32 => Value::F32Array(r.vec_f32(n)?),
        Float64 => Value::F64Array(r.vec_f64(n)?),
    })
}

struct Ctx<'r> {
    registry: &'r MessageRegistry,
}

impl Ctx<'_> {
    fn message(&self, r: &mut CdrReader<'_>, def: &MessageDefinition, top: bool) -> R<Value> {
        if def.fields.is_empty() {
            // rosidl adds `uint8 structure_needs_at_least_one_member` to empty messages.
            if !(top && r.remaining() == 0) {
                r.u8()?;
            }
            return Ok(Value::Struct(Vec::new()));
        }
        let mut out = Vec::with_capacity(def.fields.len());
        for f in &def.fields {
            let v = self.field(r, &f.ty).map_err(|e| e.at(Seg::Field(f.name.clone())))?;
            out.push((f.name.clone(), v));
        }
        Ok(Value::Struct(out))
    }

    fn nested(&self, name: &str) -> &MessageDefinition {
        self.registry.get(name).expect("resolved registries hold every referenced type")
    }

    fn single(&self, r: &mut CdrReader<'_>, base: &BaseType) -> R<Value> {
        match base {
            BaseType::Primitive(p) => decode_prim(r, *p),
            BaseType::String { bound } => Ok(Value::String(r.str_ref(*bound)?.to_owned())),
            BaseType::WString { bound } => Ok(Value::String(r.wstring(*bound)?)),
            BaseType::Message(m) => self.message(r, self.nested(m), false),
        }
    }

    fn field(&self, r: &mut CdrReader<'_>, ty: &FieldType) -> R<Value> {
        let n = match ty.array {
            ArrayKind::Single => return self.single(r, &ty.base),
            ArrayKind::Fixed(n) => n,
            ArrayKind::Bounded(b) => r.count(min_size(&ty.base), Some(b))?,
            ArrayKind::Unbounded => r.count(min_size(&ty.base), None)?,
        };
        if let BaseType::Primitive(p) = ty.base {
            return decode_prim_array(r, p, n);
        }
        let mut items = Vec::with_capacity(n.min(r.remaining()));
        for i in 0..n {
            items.push(self.single(r, &ty.base).map_err(|e| e.at(Seg::Index(i)))?);
        }
        Ok(Value::Array(items))
    }
}

/// Smallest wire size of one element, to bound sequence counts before allocating; 0 for
/// primitives, whose whole array is length-checked (after its alignment) before it is read.
fn min_size(b: &BaseType) -> usize {
    match b {
        BaseType::Primitive(_) => 0,
        BaseType::String { .. } | BaseType::WString { .. } => 4,
        BaseType::Message(_) => 1,
    }
}

/// Decode `bytes` (a whole CDR message, header included) as `type_name` from `registry`.
pub fn decode(registry: &MessageRegistry, type_name: &str, bytes: &[u8]) -> Result<Value, McapError> {
    decode_with_end(registry, type_name, bytes).map(|(v, _)| v)
}

/// Like [`decode`], also returning the offset (header included) after the last decoded byte;
/// `bytes.len() - end` is the trailing padding.
pub fn decode_with_end(registry: &MessageRegistry, type_name: &str, bytes: &[u8]) -> Result<(Value, usize), McapError> {
    let def = registry.get(type_name).ok_or_else(|| McapError::UnknownType(type_name.to_string()))?;
    decode_def(registry, def, bytes)
}

fn decode_def(registry: &MessageRegistry, def: &MessageDefinition, bytes: &[u8]) -> Result<(Value, usize), McapError> {
    if bytes.is_empty() && def.fields.is_empty() {
        return Ok((Value::Struct(Vec::new()), 0));
    }
    let mut r = CdrReader::new(bytes)?;
    let v = Ctx { registry }.message(&mut r, def, true).map_err(|e| e.into_error(&def.name))?;
    Ok((v, r.offset()))
}

/// A decoder for one channel: checks the encodings and parses the schema once.
#[derive(Debug, Clone)]
pub struct ChannelDecoder {
    registry: MessageRegistry,
    def: Arc<MessageDefinition>,
}

impl ChannelDecoder {
    /// From the channel's `message_encoding` and its schema's name, encoding and data.
    /// Refuses any message encoding but `cdr` and any schema encoding but `ros2msg`.
    pub fn new(
        message_encoding: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema_data: &[u8],
    ) -> Result<Self, McapError> {
        if message_encoding != "cdr" {
            return Err(McapError::UnsupportedMessageEncoding(message_encoding.to_string()));
        }
        if schema_encoding != "ros2msg" {
            return Err(McapError::UnsupportedSchemaEncoding {
                encoding: schema_encoding.to_string(),
                schema: schema_name.to_string(),
            });
        }
        let text =
            std::str::from_utf8(schema_data).map_err(|e| McapError::SchemaNotUtf8(format!("{schema_name}: {e}")))?;
        let registry = ros2msg::parse_schema(schema_name, text)?;
        let def = registry.get(schema_name).cloned().ok_or_else(|| McapError::UnknownType(schema_name.to_string()))?;
        Ok(ChannelDecoder { registry, def })
    }

    /// From an MCAP channel (with its schema).
    pub fn for_channel(channel: &mcap::Channel<'_>) -> Result<Self, McapError> {
        if channel.message_encoding != "cdr" {
            return Err(McapError::UnsupportedMessageEncoding(channel.message_encoding.clone()));
        }
        let schema = channel.schema.as_ref().ok_or_else(|| McapError::NoSchema(channel.topic.clone()))?;
        Self::new(&channel.message_encoding, &schema.name, &schema.encoding, &schema.data)
    }

    pub fn registry(&self) -> &MessageRegistry {
        &self.registry
    }

    /// The channel's message type.
    pub fn definition(&self) -> &Arc<MessageDefinition> {
        &self.def
    }

    pub fn decode(&self, bytes: &[u8]) -> Result<Value, McapError> {
        decode_def(&self.registry, &self.def, bytes).map(|(v, _)| v)
    }

    /// See [`decode_with_end`].
    pub fn decode_with_end(&self, bytes: &[u8]) -> Result<(Value, usize), McapError> {
        decode_def(&self.registry, &self.def, bytes)
    }
}

/// One-shot: decode a message of `channel` (parses the schema each call; keep a
/// [`ChannelDecoder`] per channel for many messages).
pub fn decode_for_channel(channel: &mcap::Channel<'_>, bytes: &[u8]) -> Result<Value, McapError> {
    ChannelDecoder::for_channel(channel)?.decode(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basic_alignment_and_errors() {
        let reg = ros2msg::parse_schema("a/M", "uint8 a\nfloat64 b\nstring s\n").unwrap();
        let mut m = vec![0, 1, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
        m.extend(2.5f64.to_le_bytes());
        m.extend([3, 0, 0, 0, b'h', b'i', 0]);
        let v = decode(&reg, "a/M", &m).unwrap();
        assert_eq!(v.get("a"), Some(&Value::U8(7)));
        assert_eq!(v.get("b"), Some(&Value::F64(2.5)));
        assert_eq!(v.get("s").and_then(Value::as_str), Some("hi"));
        let e = decode(&reg, "a/M", &m[..m.len() - 2]).unwrap_err();
        let McapError::Data { path, offset, .. } = &e else { panic!("{e}") };
        assert_eq!((path.as_str(), *offset), ("s", 20), "{e}");
        let mut be = m.clone();
        be[1] = 2;
        assert!(matches!(decode(&reg, "a/M", &be), Err(McapError::Encapsulation(_))));
    }
}
