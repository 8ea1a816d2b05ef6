//! Deterministic mutants of a dataset: one damage to one file (or to the file list of a folder
//! format), chosen by a seeded generator, so a failing mutant is reproduced by its seed and
//! number alone.
//!
//! Byte damage aims at structure as often as at random offsets: each format's own landmarks
//! (Parquet footers, MCAP record headers, TFRecord length fields, HDF5 object signatures, MP4
//! boxes) are found by walking or scanning the file, because random bytes of a large file land
//! mostly in payload, where a reader has the least to check.

use std::path::{Path, PathBuf};

use scizor_convert::curation::dedup::SplitMix64;

use crate::common::files_under;

/// The dedup k-means' SplitMix64 (one generator in the project), so a mutant depends on
/// nothing but its seed; offsets are drawn modulo, which the regression cases are numbered by.
pub struct Rng(SplitMix64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(SplitMix64::new(seed))
    }

    pub fn next(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// What a mutant did, for the report and for reproducing a failure by hand.
#[derive(Debug, Clone)]
pub struct Mutation {
    /// The damaged file, relative to the dataset root ("" for a single-file dataset).
    pub file: String,
    pub kind: &'static str,
    pub detail: String,
}

/// Offsets worth damaging in `bytes`, by what the file is.
pub fn landmarks(name: &str, bytes: &[u8]) -> Vec<usize> {
    let mut at = Vec::new();
    if name.ends_with(".parquet") {
        parquet_landmarks(bytes, &mut at);
    } else if name.ends_with(".mcap") {
        mcap_landmarks(bytes, &mut at);
    } else if name.contains(".tfrecord") {
        tfrecord_landmarks(bytes, &mut at);
    } else if name.ends_with(".hdf5") || name.ends_with(".h5") {
        for signature in [&b"\x89HDF"[..], b"TREE", b"HEAP", b"SNOD", b"OHDR", b"OCHK", b"BTHD", b"FRHP", b"GCOL"] {
            scan(bytes, signature, 0, &mut at);
        }
    } else if name.ends_with(".mp4") {
        for box_type in [&b"ftyp"[..], b"moov", b"mvhd", b"trak", b"stsd", b"stsz", b"stco", b"co64", b"stss", b"mdat"]
        {
            scan(bytes, box_type, 4, &mut at);
        }
    }
    at.retain(|&o| o < bytes.len());
    at.sort_unstable();
    at.dedup();
    at
}

/// Every occurrence of `needle`, `back` bytes before it (an MP4 box starts with its size).
fn scan(bytes: &[u8], needle: &[u8], back: usize, at: &mut Vec<usize>) {
    let mut found = 0;
    for (i, window) in bytes.windows(needle.len()).enumerate() {
        if window == needle {
            at.push(i.saturating_sub(back));
            found += 1;
            if found == 64 {
                break;
            }
        }
    }
}

fn le_u64(bytes: &[u8], at: usize) -> Option<u64> {
    bytes.get(at..at + 8).map(|b| u64::from_le_bytes(b.try_into().unwrap()))
}

fn parquet_landmarks(bytes: &[u8], at: &mut Vec<usize>) {
    let n = bytes.len();
    if n < 12 {
        return;
    }
    at.extend([0, n - 8, n - 4]);
    let footer = u32::from_le_bytes(bytes[n - 8..n - 4].try_into().unwrap()) as usize;
    if let Some(start) = n.checked_sub(8 + footer) {
        at.extend([start, start + footer / 2]);
    }
}

fn mcap_landmarks(bytes: &[u8], at: &mut Vec<usize>) {
    // Magic, then records: opcode (1 byte), length (u64), body.
    let mut offset = 8;
    at.push(0);
    while offset + 9 <= bytes.len() && at.len() < 400 {
        at.extend([offset, offset + 1, offset + 9]);
        let Some(len) = le_u64(bytes, offset + 1) else { break };
        if bytes[offset] == 0x06 {
            // A chunk: its records-length field and the first record inside it.
            at.extend([offset + 9 + 24, offset + 9 + 32]);
        }
        let Some(next) = usize::try_from(len).ok().and_then(|l| (offset + 9).checked_add(l)) else { break };
        offset = next;
    }
    if bytes.len() > 8 {
        at.push(bytes.len() - 8);
    }
}

fn tfrecord_landmarks(bytes: &[u8], at: &mut Vec<usize>) {
    // Records: length (u64), masked CRC of the length (u32), data, masked CRC of the data (u32).
    let mut offset = 0;
    while offset + 12 <= bytes.len() && at.len() < 400 {
        at.extend([offset, offset + 8, offset + 12]);
        let Some(len) = le_u64(bytes, offset) else { break };
        let Some(next) = usize::try_from(len).ok().and_then(|l| offset.checked_add(16 + l)) else { break };
        at.push(next.saturating_sub(4));
        offset = next;
    }
}

/// One random damage to `root` (a file, or a folder whose files are all candidates); returns
/// what was done.
pub fn mutate(root: &Path, rng: &mut Rng) -> Mutation {
    let files = files_of(root);
    assert!(!files.is_empty(), "{} has no files to damage", root.display());
    let is_folder = root.is_dir();
    let (path, relative) = rng.pick(&files).clone();
    let name = relative.clone();
    let json = name.ends_with(".json") || name.ends_with(".jsonl");
    // Folder formats also lose or empty a file; JSON metadata gets wrong types and missing keys.
    let choice = rng.below(if is_folder { 10 } else { 8 });
    match choice {
        8 => {
            std::fs::remove_file(&path).unwrap();
            return Mutation { file: relative, kind: "deleted", detail: String::new() };
        }
        9 => {
            std::fs::write(&path, b"").unwrap();
            return Mutation { file: relative, kind: "emptied", detail: String::new() };
        }
        6 | 7 if json => {
            let detail = damage_json(&path, rng);
            return Mutation { file: relative, kind: "json", detail };
        }
        _ => {}
    }
    let mut bytes = std::fs::read(&path).unwrap();
    let marks = landmarks(&name, &bytes);
    let len = bytes.len();
    if len == 0 {
        std::fs::write(&path, b"\0").unwrap();
        return Mutation { file: relative, kind: "filled", detail: String::new() };
    }
    // Half of the offsets are structural where the file has landmarks.
    let offset = |rng: &mut Rng| -> (usize, &'static str) {
        if !marks.is_empty() && rng.below(2) == 0 {
            let base = *rng.pick(&marks);
            ((base + rng.below(4)).min(len - 1), "landmark")
        } else {
            (rng.below(len), "random")
        }
    };
    let (kind, detail) = match choice % 4 {
        0 => {
            let (at, how) = offset(rng);
            bytes.truncate(at);
            ("truncated", format!("at {at} of {len} ({how})"))
        }
        1 => {
            let flips = 1 + rng.below(8);
            let mut spots = Vec::new();
            let (base, how) = offset(rng);
            for _ in 0..flips {
                let at = (base + rng.below(64)).min(len - 1);
                bytes[at] ^= 1 << rng.below(8);
                spots.push(at);
            }
            ("bit-flips", format!("{flips} near {base} ({how}): {spots:?}"))
        }
        2 => {
            let (at, how) = offset(rng);
            let size = [8, 64, 512, 4096][rng.below(4)];
            let end = (at + size).min(len);
            bytes[at..end].fill(0);
            ("zeroed", format!("{}..{end} ({how})", at))
        }
        _ => {
            let (at, how) = offset(rng);
            let size = 1 + rng.below(16);
            let end = (at + size).min(len);
            for b in &mut bytes[at..end] {
                *b = rng.next() as u8;
            }
            ("random-bytes", format!("{at}..{end} ({how})"))
        }
    };
    std::fs::write(&path, &bytes).unwrap();
    Mutation { file: relative, kind, detail }
}

/// Removes one key or gives one value the wrong type, somewhere in a JSON file (one line of a
/// JSON-lines file).
fn damage_json(path: &Path, rng: &mut Rng) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines_format = path.extension().is_some_and(|e| e == "jsonl");
    let mut docs: Vec<String> =
        if lines_format { text.lines().map(str::to_string).collect() } else { vec![text.clone()] };
    if docs.is_empty() {
        return "empty".into();
    }
    let which = rng.below(docs.len());
    let Ok(mut value) = serde_json::from_str::<serde_json::Value>(&docs[which]) else {
        return "not JSON".into();
    };
    // Every value's JSON pointer; one is removed (an object member) or given another type.
    let mut pointers = Vec::new();
    collect_pointers(&value, String::new(), &mut pointers);
    let pointer = rng.pick(&pointers).clone();
    let detail = match pointer.rsplit_once('/') {
        Some((parent, key)) if rng.below(2) == 0 && value.pointer(parent).is_some_and(|p| p.is_object()) => {
            let key = key.replace("~1", "/").replace("~0", "~");
            value.pointer_mut(parent).and_then(|p| p.as_object_mut()).map(|m| m.shift_remove(&key));
            format!("line {which}: removed {pointer}")
        }
        _ => {
            let node = value.pointer_mut(&pointer).unwrap();
            *node = match node {
                serde_json::Value::String(_) => serde_json::json!(-1),
                serde_json::Value::Number(_) => serde_json::json!("NaN"),
                serde_json::Value::Bool(_) => serde_json::Value::Null,
                serde_json::Value::Null => serde_json::json!({}),
                serde_json::Value::Array(_) => serde_json::json!({"not": "a list"}),
                serde_json::Value::Object(_) => serde_json::json!([1, 2, 3]),
            };
            format!("line {which}: retyped {pointer}")
        }
    };
    docs[which] = value.to_string();
    let out = if lines_format { docs.join("\n") + "\n" } else { docs.remove(0) };
    std::fs::write(path, out).unwrap();
    detail
}

fn collect_pointers(value: &serde_json::Value, at: String, out: &mut Vec<String>) {
    if out.len() > 10_000 {
        return;
    }
    match value {
        serde_json::Value::Object(m) => {
            for (k, v) in m {
                collect_pointers(v, format!("{at}/{}", k.replace('~', "~0").replace('/', "~1")), out);
            }
        }
        serde_json::Value::Array(a) => {
            for (i, v) in a.iter().enumerate().take(64) {
                collect_pointers(v, format!("{at}/{i}"), out);
            }
        }
        _ => {}
    }
    out.push(at);
}

/// The files of a dataset (a file alone, or a folder's), with their names relative to its root.
pub fn files_of(root: &Path) -> Vec<(PathBuf, String)> {
    if root.is_file() {
        return vec![(root.to_path_buf(), root.file_name().unwrap().to_string_lossy().into_owned())];
    }
    files_under(root)
}

/// A digest of every file's name and bytes under `root`, to prove an input was not touched.
pub fn tree_digest(root: &Path) -> String {
    use sha2::{Digest, Sha256};
    let mut hasher = Sha256::new();
    for (path, relative) in files_of(root) {
        hasher.update(relative.as_bytes());
        hasher.update(std::fs::read(&path).unwrap());
    }
    format!("{:x}", hasher.finalize())
}
