//! ROS 2 `.msg` schema text (MCAP schema encoding `ros2msg`) parsed into a resolved registry of
//! message definitions.
//!
//! Layout of the schema data (format-mcap.md §3, §6): the top-level definition first, then each
//! dependency preceded by a line of `=` (80 of them in practice; any line made only of three or
//! more `=` is accepted) and a line `MSG: pkg/msg/Type` (also `pkg/Type`).
//!
//! A definition line is `TYPE NAME`, `TYPE NAME DEFAULT` (the default is ignored: it does not
//! change the wire format) or `TYPE NAME=VALUE` (a constant, never serialized). `#` starts a
//! comment. Types: the primitives, `string`, `wstring`, `string<=N`, `wstring<=N`, `pkg/Type`,
//! `pkg/msg/Type` or a bare `Type` (same package as the definition using it; a bare `Header`
//! that the package does not define is `std_msgs/msg/Header`), each optionally with `[]`
//! (sequence), `[<=N]` (bounded sequence) or `[N]` (fixed array).
//!
//! Names are matched on (package, type) with the interface folder (`msg`, `srv`, `action`)
//! ignored, so `test_msgs/BasicTypes` and `test_msgs/msg/BasicTypes` are the same type.
//!
//! Service definitions: rosbag2 has written `pkg/srv/X_Event` schemas whose text is the `.srv`
//! file (request fields, `---`, response fields) while the payload is the real event message
//! `service_msgs/msg/ServiceEventInfo info`, `X_Request[<=1] request`, `X_Response[<=1] response`
//! (seen in the ros2/rosbag2 test bags). Such a definition is expanded into those three types.
//! `builtin_interfaces/msg/{Time,Duration}`, `std_msgs/msg/Header` and
//! `service_msgs/msg/ServiceEventInfo` are known even when the schema text omits them.

use std::collections::HashMap;
use std::fmt;
use std::sync::Arc;

use crate::error::McapError;

/// A primitive (fixed-size) ROS 2 type. `byte` and `char` are kept apart from `uint8` so the
/// definition round-trips; all three are one unsigned byte on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PrimitiveType {
    Bool,
    Byte,
    Char,
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
    Float32,
    Float64,
}

impl PrimitiveType {
    /// Size on the wire in bytes (also its CDR alignment).
    pub fn size(self) -> usize {
        use PrimitiveType::*;
        match self {
            Bool | Byte | Char | Int8 | UInt8 => 1,
            Int16 | UInt16 => 2,
            Int32 | UInt32 | Float32 => 4,
            Int64 | UInt64 | Float64 => 8,
        }
    }

    /// The `.msg` spelling.
    pub fn name(self) -> &'static str {
        use PrimitiveType::*;
        match self {
            Bool => "bool",
            Byte => "byte",
            Char => "char",
            Int8 => "int8",
            UInt8 => "uint8",
            Int16 => "int16",
            UInt16 => "uint16",
            Int32 => "int32",
            UInt32 => "uint32",
            Int64 => "int64",
            UInt64 => "uint64",
            Float32 => "float32",
            Float64 => "float64",
        }
    }

    /// Parse a `.msg` primitive name.
    pub fn from_name(s: &str) -> Option<Self> {
        use PrimitiveType::*;
        Some(match s {
            "bool" => Bool,
            "byte" => Byte,
            "char" => Char,
            "int8" => Int8,
            "uint8" => UInt8,
            "int16" => Int16,
            "uint16" => UInt16,
            "int32" => Int32,
            "uint32" => UInt32,
            "int64" => Int64,
            "uint64" => UInt64,
            "float32" => Float32,
            "float64" => Float64,
            _ => return None,
        })
    }

    /// One unsigned byte (`uint8`, `byte`, `char`): arrays of these decode to raw bytes.
    pub fn is_byte_like(self) -> bool {
        matches!(self, PrimitiveType::UInt8 | PrimitiveType::Byte | PrimitiveType::Char)
    }
}

/// The element type of a field (without its array suffix).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BaseType {
    Primitive(PrimitiveType),
    /// `string` or `string<=N`.
    String {
        bound: Option<usize>,
    },
    /// `wstring` or `wstring<=N`.
    WString {
        bound: Option<usize>,
    },
    /// A nested message, by its resolved canonical name (`pkg/msg/Type`), a key of the registry.
    Message(String),
}

impl fmt::Display for BaseType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BaseType::Primitive(p) => f.write_str(p.name()),
            BaseType::String { bound: None } => f.write_str("string"),
            BaseType::String { bound: Some(n) } => write!(f, "string<={n}"),
            BaseType::WString { bound: None } => f.write_str("wstring"),
            BaseType::WString { bound: Some(n) } => write!(f, "wstring<={n}"),
            BaseType::Message(m) => f.write_str(m),
        }
    }
}

/// Array suffix of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArrayKind {
    /// No suffix: one value.
    Single,
    /// `T[N]`: exactly N elements, no count on the wire.
    Fixed(usize),
    /// `T[<=N]`: u32 count (at most N), then the elements.
    Bounded(usize),
    /// `T[]`: u32 count, then the elements.
    Unbounded,
}

/// A field's full type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldType {
    pub base: BaseType,
    pub array: ArrayKind,
}

impl fmt::Display for FieldType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.base)?;
        match self.array {
            ArrayKind::Single => Ok(()),
            ArrayKind::Fixed(n) => write!(f, "[{n}]"),
            ArrayKind::Bounded(n) => write!(f, "[<={n}]"),
            ArrayKind::Unbounded => f.write_str("[]"),
        }
    }
}

/// A serialized field.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub name: Arc<str>,
    pub ty: FieldType,
}

/// A constant (`TYPE NAME=VALUE`): part of the definition, not of the payload. `value` is the
/// text after `=` (comment removed, trimmed; for strings the quotes are removed).
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    pub name: String,
    pub ty: BaseType,
    pub value: String,
}

/// One resolved message type.
#[derive(Debug, Clone, PartialEq)]
pub struct MessageDefinition {
    /// Canonical name `pkg/msg/Type` (or `pkg/srv/Type`, ... when the schema said so).
    pub name: String,
    pub fields: Vec<Field>,
    pub constants: Vec<Constant>,
}

impl MessageDefinition {
    /// The package (`std_msgs` for `std_msgs/msg/Header`).
    pub fn package(&self) -> &str {
        self.name.split('/').next().unwrap_or("")
    }
}

/// Resolved message definitions of one schema (the main type and all it depends on).
#[derive(Debug, Clone, Default)]
pub struct MessageRegistry {
    defs: HashMap<String, Arc<MessageDefinition>>,
    /// (package, type) -> canonical name
    index: HashMap<(String, String), String>,
    main: Option<String>,
}

/// Split a type name into (package, interface folder, type): `pkg/Type`, `pkg/msg/Type`.
/// A bare `Type` gives an empty package.
pub fn split_type_name(name: &str) -> Option<(&str, Option<&str>, &str)> {
    let parts: Vec<&str> = name.split('/').collect();
    let ok = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    match parts.as_slice() {
        [t] if ok(t) => Some(("", None, t)),
        [p, t] if ok(p) && ok(t) => Some((p, None, t)),
        [p, d, t] if ok(p) && ok(d) && ok(t) => Some((p, Some(d), t)),
        _ => None,
    }
}

/// `pkg/Type` -> `pkg/msg/Type`; three-part names are kept.
pub fn canonical_name(name: &str) -> Option<String> {
    let (p, d, t) = split_type_name(name)?;
    if p.is_empty() {
        return None;
    }
    Some(format!("{p}/{}/{t}", d.unwrap_or("msg")))
}

impl MessageRegistry {
    /// Look a type up by any spelling: `pkg/Type` or `pkg/<folder>/Type`.
    pub fn get(&self, name: &str) -> Option<&Arc<MessageDefinition>> {
        if let Some(d) = self.defs.get(name) {
            return Some(d);
        }
        let (p, _, t) = split_type_name(name)?;
        let canon = self.index.get(&(p.to_string(), t.to_string()))?;
        self.defs.get(canon)
    }

    /// The main (top-level) type of the schema, when built by [`parse_schema`].
    pub fn main(&self) -> Option<&Arc<MessageDefinition>> {
        self.main.as_deref().and_then(|m| self.defs.get(m))
    }

    /// Canonical names of all definitions.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.defs.keys().map(String::as_str)
    }

    pub fn len(&self) -> usize {
        self.defs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.defs.is_empty()
    }
}

// ---------------------------------------------------------------------------------------------
// Parsing

/// A field whose message type is not resolved yet.
#[derive(Debug, Clone)]
struct RawField {
    name: Arc<str>,
    base: RawBase,
    array: ArrayKind,
    line: usize,
}

#[derive(Debug, Clone)]
enum RawBase {
    Resolved(BaseType),
    Named(String),
}

#[derive(Debug, Clone)]
struct RawDef {
    canonical: String,
    package: String,
    fields: Vec<RawField>,
    constants: Vec<Constant>,
}

const BUILTIN_DEFS: &[(&str, &str)] = &[
    ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n"),
    ("builtin_interfaces/msg/Duration", "int32 sec\nuint32 nanosec\n"),
    ("std_msgs/msg/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
    (
        "service_msgs/msg/ServiceEventInfo",
        "uint8 REQUEST_SENT = 0\nuint8 REQUEST_RECEIVED = 1\nuint8 RESPONSE_SENT = 2\n\
         uint8 RESPONSE_RECEIVED = 3\nuint8 event_type\nbuiltin_interfaces/Time stamp\n\
         char[16] client_gid\nint64 sequence_number\n",
    ),
];

fn is_separator(line: &str) -> bool {
    let t = line.trim();
    t.len() >= 3 && t.bytes().all(|b| b == b'=')
}

/// Parse the `ros2msg` schema data of an MCAP Schema record named `name` into a registry.
pub fn parse_schema(name: &str, text: &str) -> Result<MessageRegistry, McapError> {
    let main = canonical_name(name).ok_or_else(|| McapError::BadTypeName(name.to_string()))?;
    let mut raw: Vec<RawDef> = Vec::new();

    // Split into sections: (type name, first line number, lines).
    let mut sections: Vec<(String, Vec<(usize, &str)>)> = vec![(main.clone(), Vec::new())];
    let mut expect_header = false;
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        if is_separator(line) {
            expect_header = true;
            continue;
        }
        if expect_header {
            let t = line.trim();
            if t.is_empty() {
                continue;
            }
            expect_header = false;
            if let Some(rest) = t.strip_prefix("MSG:") {
                let n = rest.trim();
                let canon = canonical_name(n).ok_or_else(|| McapError::SchemaSyntax {
                    type_name: main.clone(),
                    line: lineno,
                    text: line.to_string(),
                    message: "bad type name after MSG:".into(),
                })?;
                sections.push((canon, Vec::new()));
                continue;
            }
            let message = if t.starts_with("IDL:") {
                "IDL section in a ros2msg schema (ros2idl is not supported)"
            } else {
                "expected `MSG: pkg/Type` after a separator line"
            };
            return Err(McapError::SchemaSyntax {
                type_name: main.clone(),
                line: lineno,
                text: line.to_string(),
                message: message.into(),
            });
        }
        sections.last_mut().expect("one section").1.push((lineno, line));
    }

    for (canon, lines) in &sections {
        for def in parse_section(canon, lines)? {
            raw.push(def);
        }
    }
    for (n, t) in BUILTIN_DEFS {
        let lines: Vec<(usize, &str)> = t.lines().enumerate().map(|(i, l)| (i + 1, l)).collect();
        raw.extend(parse_section(n, &lines)?);
    }

    // Index by (package, type); schema text wins over the built-ins (those come last).
    let mut index: HashMap<(String, String), String> = HashMap::new();
    let mut by_canon: HashMap<String, RawDef> = HashMap::new();
    for def in raw {
        let (p, _, t) = split_type_name(&def.canonical).expect("canonical names are valid");
        let key = (p.to_string(), t.to_string());
        if let Some(existing) = index.get(&key) {
            let prev = &by_canon[existing];
            if !same_raw(prev, &def) && !BUILTIN_DEFS.iter().any(|(n, _)| *n == def.canonical) {
                return Err(McapError::SchemaConflict(def.canonical));
            }
            continue;
        }
        index.insert(key, def.canonical.clone());
        by_canon.insert(def.canonical.clone(), def);
    }

    // Resolve names.
    let mut defs: HashMap<String, Arc<MessageDefinition>> = HashMap::new();
    for (canon, def) in &by_canon {
        let mut fields = Vec::with_capacity(def.fields.len());
        for f in &def.fields {
            let base = match &f.base {
                RawBase::Resolved(b) => b.clone(),
                RawBase::Named(n) => {
                    let target = resolve_name(&index, &def.package, n).ok_or_else(|| McapError::SchemaUnknownType {
                        type_name: canon.clone(),
                        field: f.name.to_string(),
                        referenced: n.clone(),
                        line: f.line,
                    })?;
                    BaseType::Message(target)
                }
            };
            fields.push(Field { name: f.name.clone(), ty: FieldType { base, array: f.array } });
        }
        defs.insert(
            canon.clone(),
            Arc::new(MessageDefinition { name: canon.clone(), fields, constants: def.constants.clone() }),
        );
    }

    // Reject recursive definitions (they could never be serialized and would not terminate).
    let mut state: HashMap<&str, u8> = HashMap::new();
    fn visit<'a>(
        n: &'a str,
        defs: &'a HashMap<String, Arc<MessageDefinition>>,
        state: &mut HashMap<&'a str, u8>,
    ) -> Result<(), McapError> {
        match state.get(n) {
            Some(2) => return Ok(()),
            Some(1) => return Err(McapError::Recursive(n.to_string())),
            _ => {}
        }
        state.insert(n, 1);
        for f in &defs[n].fields {
            if let BaseType::Message(m) = &f.ty.base {
                visit(m.as_str(), defs, state)?;
            }
        }
        state.insert(n, 2);
        Ok(())
    }
    for n in defs.keys() {
        visit(n.as_str(), &defs, &mut state)?;
    }

    let main_key = {
        let (p, _, t) = split_type_name(&main).expect("valid");
        index.get(&(p.to_string(), t.to_string())).cloned()
    };
    Ok(MessageRegistry { defs, index, main: main_key })
}

/// Two definitions of one type agree when their field names and array shapes agree (the type
/// names may be spelled differently: `Time` vs `builtin_interfaces/msg/Time`).
fn same_raw(a: &RawDef, b: &RawDef) -> bool {
    a.fields.len() == b.fields.len()
        && a.fields.iter().zip(&b.fields).all(|(x, y)| x.name == y.name && x.array == y.array)
}

fn resolve_name(index: &HashMap<(String, String), String>, package: &str, name: &str) -> Option<String> {
    let (p, _, t) = split_type_name(name)?;
    if p.is_empty() {
        if let Some(c) = index.get(&(package.to_string(), t.to_string())) {
            return Some(c.clone());
        }
        if t == "Header" {
            return index.get(&("std_msgs".to_string(), "Header".to_string())).cloned();
        }
        return None;
    }
    index.get(&(p.to_string(), t.to_string())).cloned()
}

/// Parse one section; a service definition (`---`) may give several types.
fn parse_section(canon: &str, lines: &[(usize, &str)]) -> Result<Vec<RawDef>, McapError> {
    let (package, folder, short) = split_type_name(canon).expect("canonical");
    let parts: Vec<&[(usize, &str)]> = lines.split(|(_, l)| l.trim() == "---").collect();
    if parts.len() == 1 {
        return Ok(vec![parse_fields(canon, package, lines)?]);
    }
    let folder = folder.unwrap_or("srv");
    let unsupported = |message: String| McapError::SchemaUnsupported { type_name: canon.to_string(), message };
    if parts.len() != 2 {
        return Err(unsupported(format!(
            "{} `---` separators (an action definition?) cannot be decoded as one message",
            parts.len() - 1
        )));
    }
    if let Some(base) = short.strip_suffix("_Event") {
        let req = format!("{package}/{folder}/{base}_Request");
        let resp = format!("{package}/{folder}/{base}_Response");
        let event_text = format!(
            "service_msgs/msg/ServiceEventInfo info\n{base}_Request[<=1] request\n{base}_Response[<=1] response\n"
        );
        let event_lines: Vec<(usize, &str)> = event_text.lines().map(|l| (0, l)).collect();
        return Ok(vec![
            parse_fields(canon, package, &event_lines)?,
            parse_fields(&req, package, parts[0])?,
            parse_fields(&resp, package, parts[1])?,
        ]);
    }
    if short.ends_with("_Request") {
        return Ok(vec![parse_fields(canon, package, parts[0])?]);
    }
    if short.ends_with("_Response") {
        return Ok(vec![parse_fields(canon, package, parts[1])?]);
    }
    Err(unsupported("a service definition (`---`) for a type not named *_Request, *_Response or *_Event".into()))
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic()) && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

fn strip_comment(s: &str) -> &str {
    match s.find('#') {
        Some(i) => &s[..i],
        None => s,
    }
}

fn parse_fields(canon: &str, package: &str, lines: &[(usize, &str)]) -> Result<RawDef, McapError> {
    let mut fields = Vec::new();
    let mut constants = Vec::new();
    for &(lineno, line) in lines {
        let err = |message: &str| McapError::SchemaSyntax {
            type_name: canon.to_string(),
            line: lineno,
            text: line.to_string(),
            message: message.to_string(),
        };
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let split = t.find(char::is_whitespace).ok_or_else(|| err("a type without a field name"))?;
        let (type_tok, rest) = (&t[..split], t[split..].trim_start());
        let name_len = rest.find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).unwrap_or(rest.len());
        let name = &rest[..name_len];
        if !is_identifier(name) {
            return Err(err("bad field name"));
        }
        let after = rest[name_len..].trim_start();
        let (base, array) = parse_type(type_tok).map_err(|m| err(&m))?;

        if let Some(value) = after.strip_prefix('=') {
            // Constant.
            let base = match base {
                RawBase::Resolved(
                    b @ (BaseType::Primitive(_) | BaseType::String { .. } | BaseType::WString { .. }),
                ) if array == ArrayKind::Single => b,
                _ => return Err(err("constants must have a primitive or string type")),
            };
            let value = match base {
                BaseType::String { .. } | BaseType::WString { .. } => unquote(value.trim()),
                _ => strip_comment(value).trim().to_string(),
            };
            if value.is_empty() && !matches!(base, BaseType::String { .. } | BaseType::WString { .. }) {
                return Err(err("constant without a value"));
            }
            constants.push(Constant { name: name.to_string(), ty: base, value });
            continue;
        }
        // `TYPE NAME`, `TYPE NAME DEFAULT`, `TYPE NAME # comment`: the default is not decoded.
        if !after.is_empty() && !after.starts_with('#') && !rest[name_len..].starts_with(char::is_whitespace) {
            return Err(err("unexpected text after the field name"));
        }
        fields.push(RawField { name: Arc::from(name), base, array, line: lineno });
    }
    Ok(RawDef { canonical: canon.to_string(), package: package.to_string(), fields, constants })
}

fn unquote(v: &str) -> String {
    for q in ['"', '\''] {
        if v.len() >= 2 && v.starts_with(q) {
            if let Some(end) = v[1..].rfind(q) {
                return v[1..1 + end].to_string();
            }
        }
    }
    v.to_string()
}

fn parse_bound(s: &str) -> Result<usize, String> {
    s.trim().parse::<usize>().map_err(|_| format!("bad bound `{s}`"))
}

fn parse_type(tok: &str) -> Result<(RawBase, ArrayKind), String> {
    let (base_tok, array) = match tok.find('[') {
        Some(i) => {
            let inner = tok[i + 1..].strip_suffix(']').ok_or_else(|| format!("bad array suffix in `{tok}`"))?;
            let kind = if inner.is_empty() {
                ArrayKind::Unbounded
            } else if let Some(n) = inner.strip_prefix("<=") {
                ArrayKind::Bounded(parse_bound(n)?)
            } else {
                ArrayKind::Fixed(parse_bound(inner)?)
            };
            (&tok[..i], kind)
        }
        None => (tok, ArrayKind::Single),
    };
    if let Some(p) = PrimitiveType::from_name(base_tok) {
        return Ok((RawBase::Resolved(BaseType::Primitive(p)), array));
    }
    let base = match base_tok {
        "string" => BaseType::String { bound: None },
        "wstring" => BaseType::WString { bound: None },
        _ => {
            if let Some(n) = base_tok.strip_prefix("string<=") {
                BaseType::String { bound: Some(parse_bound(n)?) }
            } else if let Some(n) = base_tok.strip_prefix("wstring<=") {
                BaseType::WString { bound: Some(parse_bound(n)?) }
            } else if split_type_name(base_tok).is_some() {
                return Ok((RawBase::Named(base_tok.to_string()), array));
            } else {
                return Err(format!("bad type `{base_tok}`"));
            }
        }
    };
    Ok((RawBase::Resolved(base), array))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_fields_constants_defaults_and_dependencies() {
        let text = "# comment\nuint8 A = 2 # c\nstring S=\"x # y\"\nint32 x 5\nstring<=4[<=3] s\n\
                    Point[2] pts\nHeader header\n\
                    ================================================================================\n\
                    MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y 1.0\n";
        let r = parse_schema("geometry_msgs/Foo", text).unwrap();
        let d = r.get("geometry_msgs/msg/Foo").unwrap();
        assert_eq!(d.fields.len(), 4);
        assert_eq!(d.constants.len(), 2);
        assert_eq!(d.constants[0].value, "2");
        assert_eq!(d.constants[1].value, "x # y");
        assert_eq!(d.fields[1].ty.to_string(), "string<=4[<=3]");
        assert_eq!(d.fields[2].ty.to_string(), "geometry_msgs/msg/Point[2]");
        assert_eq!(d.fields[3].ty.to_string(), "std_msgs/msg/Header");
        assert!(r.get("geometry_msgs/Point").is_some());
        assert_eq!(r.main().unwrap().name, "geometry_msgs/msg/Foo");
    }

    #[test]
    fn errors_name_type_and_line() {
        let e = parse_schema("a/B", "int32 x\nint32[ y\n").unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        let e = parse_schema("a/B", "int32 x\nMissing y\n").unwrap_err();
        assert!(matches!(e, McapError::SchemaUnknownType { line: 2, .. }), "{e}");
    }
}
