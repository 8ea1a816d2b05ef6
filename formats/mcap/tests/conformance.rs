//! The record reader against the foxglove MCAP conformance suite (all 416 files, expected
//! reader output in the `.json` next to each `.mcap`) and against real rosbag2 / rerun files.
//!
//! Fixtures: `$SCIZOR_FIXTURES`, else `<repo>/../shared/fixtures`. A missing fixture fails.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use scizor_mcap::records::{McapFile, MessageFilter, Record};
use serde_json::{json, Value};

fn fixtures() -> PathBuf {
    let dir = match std::env::var_os("SCIZOR_FIXTURES") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures"),
    };
    assert!(dir.is_dir(), "fixture directory {} not found (set SCIZOR_FIXTURES)", dir.display());
    dir
}

fn fixture(rel: &str) -> PathBuf {
    let p = fixtures().join(rel);
    assert!(p.is_file(), "fixture {} is missing", p.display());
    p
}

fn open(rel: &str) -> McapFile {
    let p = fixture(rel);
    McapFile::open(&p).unwrap_or_else(|e| panic!("opening {}: {e}", p.display()))
}

// ---------------------------------------------------------------------------------------------
// Conversion to the conformance JSON form

fn int(v: impl Into<u64>) -> Value {
    Value::String(v.into().to_string())
}

fn bytes(b: &[u8]) -> Value {
    Value::Array(b.iter().map(|&x| int(x)).collect())
}

fn str_map(m: &BTreeMap<String, String>) -> Value {
    Value::Object(m.iter().map(|(k, v)| (k.clone(), Value::String(v.clone()))).collect())
}

fn int_map<K: ToString, V: Copy + Into<u64>>(m: &BTreeMap<K, V>) -> Value {
    Value::Object(m.iter().map(|(k, v)| (k.to_string(), int(*v))).collect())
}

/// `{"type": T, "fields": [[name, value], ...]}` with the fields sorted by name.
fn rec(ty: &str, mut fields: Vec<(&str, Value)>) -> Value {
    fields.sort_by(|a, b| a.0.cmp(b.0));
    let fields: Vec<Value> = fields.into_iter().map(|(k, v)| json!([k, v])).collect();
    json!({"type": ty, "fields": fields})
}

fn s(v: &str) -> Value {
    Value::String(v.to_string())
}

fn record_json(r: &Record<'_>) -> Value {
    match r {
        Record::Header(h) => rec("Header", vec![("library", s(&h.library)), ("profile", s(&h.profile))]),
        Record::Footer(f) => rec(
            "Footer",
            vec![
                ("summary_crc", int(f.summary_crc)),
                ("summary_offset_start", int(f.summary_offset_start)),
                ("summary_start", int(f.summary_start)),
            ],
        ),
        Record::Schema { header, data } => rec(
            "Schema",
            vec![
                ("data", bytes(data)),
                ("encoding", s(&header.encoding)),
                ("id", int(header.id)),
                ("name", s(&header.name)),
            ],
        ),
        Record::Channel(c) => rec(
            "Channel",
            vec![
                ("id", int(c.id)),
                ("message_encoding", s(&c.message_encoding)),
                ("metadata", str_map(&c.metadata)),
                ("schema_id", int(c.schema_id)),
                ("topic", s(&c.topic)),
            ],
        ),
        Record::Message { header, data } => rec(
            "Message",
            vec![
                ("channel_id", int(header.channel_id)),
                ("data", bytes(data)),
                ("log_time", int(header.log_time)),
                ("publish_time", int(header.publish_time)),
                ("sequence", int(header.sequence)),
            ],
        ),
        Record::ChunkIndex(c) => rec(
            "ChunkIndex",
            vec![
                ("chunk_length", int(c.chunk_length)),
                ("chunk_start_offset", int(c.chunk_start_offset)),
                ("compressed_size", int(c.compressed_size)),
                ("compression", s(&c.compression)),
                ("message_end_time", int(c.message_end_time)),
                ("message_index_length", int(c.message_index_length)),
                ("message_index_offsets", int_map(&c.message_index_offsets)),
                ("message_start_time", int(c.message_start_time)),
                ("uncompressed_size", int(c.uncompressed_size)),
            ],
        ),
        // The expected output has no crc field for attachments.
        Record::Attachment { header, data, .. } => rec(
            "Attachment",
            vec![
                ("create_time", int(header.create_time)),
                ("data", bytes(data)),
                ("log_time", int(header.log_time)),
                ("media_type", s(&header.media_type)),
                ("name", s(&header.name)),
            ],
        ),
        Record::AttachmentIndex(a) => rec(
            "AttachmentIndex",
            vec![
                ("create_time", int(a.create_time)),
                ("data_size", int(a.data_size)),
                ("length", int(a.length)),
                ("log_time", int(a.log_time)),
                ("media_type", s(&a.media_type)),
                ("name", s(&a.name)),
                ("offset", int(a.offset)),
            ],
        ),
        Record::Statistics(st) => rec(
            "Statistics",
            vec![
                ("attachment_count", int(st.attachment_count)),
                ("channel_count", int(st.channel_count)),
                ("channel_message_counts", int_map(&st.channel_message_counts)),
                ("chunk_count", int(st.chunk_count)),
                ("message_count", int(st.message_count)),
                ("message_end_time", int(st.message_end_time)),
                ("message_start_time", int(st.message_start_time)),
                ("metadata_count", int(st.metadata_count)),
                ("schema_count", int(st.schema_count)),
            ],
        ),
        Record::Metadata(m) => rec("Metadata", vec![("metadata", str_map(&m.metadata)), ("name", s(&m.name))]),
        Record::MetadataIndex(m) => {
            rec("MetadataIndex", vec![("length", int(m.length)), ("name", s(&m.name)), ("offset", int(m.offset))])
        }
        Record::SummaryOffset(o) => rec(
            "SummaryOffset",
            vec![
                ("group_length", int(o.group_length)),
                ("group_opcode", int(o.group_opcode)),
                ("group_start", int(o.group_start)),
            ],
        ),
        Record::DataEnd(d) => rec("DataEnd", vec![("data_section_crc", int(d.data_section_crc))]),
        Record::Chunk { .. } | Record::MessageIndex(_) => {
            panic!("records() must flatten chunks and leave out message indexes")
        }
        Record::Unknown { opcode, data } => rec("Unknown", vec![("data", bytes(data)), ("opcode", int(*opcode))]),
    }
}

fn conformance_files() -> Vec<PathBuf> {
    let root = fixtures().join("mcap/conformance");
    assert!(root.is_dir(), "conformance fixtures {} missing", root.display());
    let mut out = Vec::new();
    let mut stack = vec![root];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "mcap") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Checks one file; `Err` explains the first difference.
fn check_conformance(mcap: &Path) -> Result<(), String> {
    let json_path = mcap.with_extension("json");
    let expected: Value = serde_json::from_str(
        &std::fs::read_to_string(&json_path).map_err(|e| format!("{}: {e}", json_path.display()))?,
    )
    .map_err(|e| format!("{}: {e}", json_path.display()))?;
    let expected = expected["records"].as_array().ok_or("expected JSON has no records array")?;
    let file = McapFile::open(mcap).map_err(|e| e.to_string())?;
    let mut actual = Vec::new();
    for r in file.records() {
        actual.push(record_json(&r.map_err(|e| e.to_string())?.record));
    }
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        if a != e {
            return Err(format!("record {i}: got {a}, expected {e}"));
        }
    }
    if actual.len() != expected.len() {
        return Err(format!("{} records, expected {}", actual.len(), expected.len()));
    }
    Ok(())
}

#[test]
fn conformance_all_416_files() {
    let files = conformance_files();
    assert_eq!(files.len(), 416, "expected 416 conformance .mcap files");
    let mut failures = Vec::new();
    for f in &files {
        if let Err(e) = check_conformance(f) {
            failures.push(format!("{}: {e}", f.display()));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} conformance files differ:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}

/// The higher-level views agree with the raw records on every conformance file, whichever
/// path (summary or linear) they take.
#[test]
fn conformance_summary_and_messages_agree_with_records() {
    let mut indexed = 0;
    for f in conformance_files() {
        let file = McapFile::open(&f).unwrap();
        let mut msgs = Vec::new();
        let mut channels = BTreeMap::new();
        let mut schemas = BTreeMap::new();
        let (mut n_meta, mut n_att) = (0, 0);
        for r in file.records() {
            match r.unwrap().record {
                Record::Message { header, data } => {
                    msgs.push((header.channel_id, header.sequence, header.log_time, data.to_vec()))
                }
                Record::Channel(c) => {
                    channels.insert(c.id, c.topic.clone());
                }
                Record::Schema { header, .. } => {
                    schemas.insert(header.id, header.name.clone());
                }
                Record::Metadata(_) => n_meta += 1,
                Record::Attachment { .. } => n_att += 1,
                _ => {}
            }
        }
        let sum = file.summary().unwrap_or_else(|e| panic!("{}: summary: {e}", f.display()));
        if sum.indexed {
            indexed += 1;
        }
        let ctx = format!("{} (indexed: {})", f.display(), sum.indexed);
        assert_eq!(sum.message_count, msgs.len() as u64, "{ctx}");
        assert_eq!(
            sum.channels.iter().map(|c| (c.channel.id, c.channel.topic.clone())).collect::<BTreeMap<_, _>>(),
            channels,
            "{ctx}"
        );
        assert_eq!(sum.schemas.len(), schemas.len(), "{ctx}");
        assert_eq!(sum.metadata.len(), n_meta, "{ctx}");
        assert_eq!(sum.attachments.len(), n_att, "{ctx}");
        for a in &sum.attachments {
            assert_eq!(file.attachment_data(a).unwrap(), &[1, 2, 3], "{ctx}");
            assert_eq!((a.name.as_str(), a.log_time, a.create_time, a.data_len), ("myFile", 2, 1, 3), "{ctx}");
        }
        for m in &sum.metadata {
            assert_eq!(m.name, "myMetadata", "{ctx}");
            assert_eq!(m.metadata.get("foo").map(String::as_str), Some("bar"), "{ctx}");
        }
        let got: Vec<_> = file
            .messages(&MessageFilter::all())
            .map(|m| {
                let m = m.unwrap();
                (m.channel_id(), m.sequence, m.log_time, m.data.to_vec())
            })
            .collect();
        assert_eq!(got, msgs, "{ctx}");
        // TenMessages has out-of-order log times 0,2,1,3,3,5,4,7,8,9: [2, 5) = 2,3,3,4 (and 1 < 2).
        let ranged = file
            .messages(&MessageFilter::all().time_range(Some(2), Some(5)))
            .map(|m| m.unwrap().log_time)
            .collect::<Vec<_>>();
        let want: Vec<u64> = msgs.iter().map(|m| m.2).filter(|t| (2..5).contains(t)).collect();
        assert_eq!(ranged, want, "{ctx}");
    }
    eprintln!("conformance: {indexed} of 416 files read through their summary, the rest linearly");
    assert!(indexed > 0, "no conformance file was read through its summary");
}

// ---------------------------------------------------------------------------------------------
// rosbag2 and rerun files

fn topic_counts(file: &McapFile) -> BTreeMap<String, u64> {
    file.topic_infos().unwrap().into_iter().map(|t| (t.topic, t.message_count)).collect()
}

#[test]
fn talker_topic_infos() {
    let file = open("mcap/rosbag2/talker/talker.mcap");
    let sum = file.summary().unwrap();
    assert!(sum.indexed, "talker has a valid summary: {:?}", sum.notes);
    assert_eq!(sum.profile, "ros2");
    assert_eq!(sum.chunks.compressions, vec!["zstd".to_string()]);
    let infos = file.topic_infos().unwrap();
    let topics: Vec<_> = infos.iter().map(|t| t.topic.as_str()).collect();
    assert_eq!(topics, ["/parameter_events", "/rosout", "/topic"], "sorted by topic");
    let by: HashMap<_, _> = infos.iter().map(|t| (t.topic.as_str(), t)).collect();
    let topic = by["/topic"];
    assert_eq!(topic.schema_name, "std_msgs/msg/String");
    assert_eq!(topic.message_encoding, "cdr");
    assert_eq!(topic.message_count, 10);
    assert!(topic.first_log_time_ns.unwrap() <= topic.last_log_time_ns.unwrap());
    assert_eq!(by["/rosout"].message_count, 10);
    assert_eq!(by["/rosout"].schema_name, "rcl_interfaces/msg/Log");
    let pe = by["/parameter_events"];
    assert_eq!(pe.message_count, 0);
    assert_eq!((pe.first_log_time_ns, pe.last_log_time_ns), (None, None));
    // The JSON form `info --json` prints.
    let v = serde_json::to_value(pe).unwrap();
    let keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
    assert_eq!(
        keys.iter().map(String::as_str).collect::<std::collections::BTreeSet<_>>(),
        ["topic", "schema_name", "message_encoding", "message_count", "first_log_time_ns", "last_log_time_ns"]
            .into_iter()
            .collect()
    );
}

#[test]
fn only_topics_lists_channels_without_messages() {
    let file = open("mcap/rosbag2/cpp_bags/only_topics.mcap");
    let sum = file.summary().unwrap();
    assert!(sum.indexed, "{:?}", sum.notes);
    assert_eq!(sum.channels.len(), 3);
    let counts = topic_counts(&file);
    assert_eq!(counts.len(), 3);
    assert_eq!(counts["/parameter_events"], 7);
    assert_eq!(counts.values().sum::<u64>(), 7);
    assert!(counts.contains_key("/rosout") && counts.contains_key("/events/write_split"));
    // The schemas of the summary-only channels are known.
    for c in &sum.channels {
        assert!(c.channel.schema.is_some(), "{} has no schema", c.channel.topic);
    }
    // Two rosbag2 metadata records (placeholder + final).
    assert_eq!(sum.metadata.iter().filter(|m| m.name == "rosbag2").count(), 2);
    // The linear path finds the same channels (the summary-only ones are in the summary
    // section, which the linear scan also reads).
    let lin: Vec<_> = file.messages_linear(&MessageFilter::all()).map(|m| m.unwrap().log_time).collect();
    assert_eq!(lin.len(), 7);
}

#[test]
fn truncated_file_falls_back_to_linear() {
    let src = fixture("mcap/rosbag2/talker/talker.mcap");
    let bytes = std::fs::read(&src).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("talker_cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();

    let original = McapFile::open(&src).unwrap();
    let file = McapFile::open(&cut).unwrap();
    assert!(file.index_status().is_err());
    let sum = file.summary().unwrap();
    assert!(!sum.indexed);
    assert!(!sum.notes.is_empty());
    assert_eq!(topic_counts(&file), topic_counts(&original));
    assert_eq!(file.topic_infos().unwrap(), original.topic_infos().unwrap());

    let key = |m: scizor_mcap::records::MessageView<'_>| {
        (m.topic().to_string(), m.sequence, m.log_time, m.publish_time, m.data.to_vec())
    };
    let want: Vec<_> = original.messages(&MessageFilter::all()).map(|m| key(m.unwrap())).collect();
    let got: Vec<_> = file
        .messages(&MessageFilter::all())
        .map(|m| key(m.unwrap_or_else(|e| panic!("linear fallback failed: {e}"))))
        .collect();
    assert_eq!(got.len(), 20);
    assert_eq!(got, want);

    // The raw record stream reads up to the cut and then names file and offset.
    let last = file.records().last().unwrap();
    let err = last.expect_err("a truncated file ends with an error");
    assert!(err.is_truncation(), "{err}");
    assert_eq!(err.path(), Some(cut.as_path()));
    assert!(err.offset().unwrap() < bytes.len() as u64 - 100);
    assert!(err.to_string().contains("talker_cut.mcap"), "{err}");
}

#[test]
fn not_an_mcap_is_rejected_with_path() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bogus.mcap");
    std::fs::write(&p, b"definitely not an mcap file").unwrap();
    let err = McapFile::open(&p).unwrap_err();
    assert!(err.to_string().contains("bogus.mcap") && err.offset() == Some(0), "{err}");
}

#[test]
fn wbag_filters() {
    let path = fixture("mcap/rosbag2/wbag/wbag_0.mcap");
    let file = McapFile::open(&path).unwrap();
    assert!(file.index_status().is_ok(), "{:?}", file.index_status());

    // Independent expectation: the mcap crate's own linear message stream.
    let bytes = std::fs::read(&path).unwrap();
    let all: Vec<(String, u64)> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time)
        })
        .collect();
    assert_eq!(all.len(), 1246);
    let count = |topics: &[&str], start: Option<u64>, end: Option<u64>| {
        all.iter()
            .filter(|(t, lt)| {
                (topics.is_empty() || topics.contains(&t.as_str()))
                    && start.is_none_or(|s| *lt >= s)
                    && end.is_none_or(|e| *lt < e)
            })
            .count()
    };
    let first = all.iter().map(|m| m.1).min().unwrap();
    let last = all.iter().map(|m| m.1).max().unwrap();
    let mid = (first + last) / 2;
    let cases: Vec<(Vec<&str>, Option<u64>, Option<u64>)> = vec![
        (vec![], None, None),
        (vec!["AAA"], None, None),
        (vec!["AAA", "HHH"], None, None),
        (vec![], Some(mid), None),
        (vec![], None, Some(mid)),
        (vec!["BBB"], Some(first + 100), Some(mid)),
        (vec!["CCC"], Some(mid), Some(mid)),
        (vec![], Some(last), Some(last + 1)),
        (vec!["no/such/topic"], None, None),
    ];
    for (topics, start, end) in cases {
        let filter = MessageFilter::all().topics(topics.iter().copied()).time_range(start, end);
        let filter = if topics.is_empty() { MessageFilter { topics: None, ..filter } } else { filter };
        let want = count(&topics, start, end);
        let indexed: Vec<_> = file.messages(&filter).map(|m| m.unwrap()).collect();
        let linear: Vec<_> = file.messages_linear(&filter).map(|m| m.unwrap()).collect();
        assert_eq!(indexed.len(), want, "indexed {topics:?} [{start:?}, {end:?})");
        assert_eq!(linear.len(), want, "linear {topics:?} [{start:?}, {end:?})");
        for m in &indexed {
            assert!(topics.is_empty() || topics.contains(&m.topic()));
            assert!(start.is_none_or(|s| m.log_time >= s) && end.is_none_or(|e| m.log_time < e));
        }
        let k = |v: &[scizor_mcap::records::MessageView<'_>]| {
            v.iter().map(|m| (m.channel_id(), m.sequence, m.log_time)).collect::<Vec<_>>()
        };
        assert_eq!(k(&indexed), k(&linear), "same messages in the same (file) order");
    }
    // Summary counts match too; 8 channels, 8 schemas with identical content kept apart.
    let sum = file.summary().unwrap();
    assert_eq!(sum.channels.len(), 8);
    assert_eq!(sum.schemas.len(), 8);
    assert_eq!(sum.message_count, 1246);
    assert_eq!(
        sum.channel(sum.channels[0].channel.id).unwrap().message_count,
        count(&[sum.channels[0].channel.topic.as_str()], None, None) as u64
    );
}

/// Every real file: the indexed and the linear paths agree with each other and with the mcap
/// crate's own reader, and the summary counts match.
#[test]
fn real_files_indexed_and_linear_agree() {
    let files = [
        "mcap/rosbag2/talker/talker.mcap",
        "mcap/rosbag2/wbag/wbag_0.mcap",
        "mcap/rosbag2/wbag/wbag_1.mcap",
        "mcap/rosbag2/wbag/wbag_2.mcap",
        "mcap/rosbag2/wbag/wbag_3.mcap",
        "mcap/rosbag2/wbag/wbag_4.mcap",
        "mcap/rosbag2/multiple_files/multiple_files_0.mcap",
        "mcap/rosbag2/multiple_files/multiple_files_1.mcap",
        "mcap/rosbag2/multiple_files/multiple_files_2.mcap",
        "mcap/rosbag2/convert_a/rewriter_a_0.mcap",
        "mcap/rosbag2/convert_b/rewriter_b_0.mcap",
        "mcap/rosbag2/cdr_test/cdr_test_0.mcap",
        "mcap/rosbag2/wrong_rmw_test/wrong_rmw_test_0.mcap",
        "mcap/rosbag2/bag_with_topics_and_service_events/bag_with_topics_and_service_events.mcap",
        "mcap/rosbag2/test_bag_for_seek/test_bag_for_seek_0.mcap",
        "mcap/rosbag2/cpp_bags/only_topics.mcap",
        "mcap/rosbag2/cpp_bags/only_services.mcap",
        "mcap/rosbag2/cpp_bags/topics_and_services.mcap",
        "mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap",
        "mcap/rerun/simple-protobuf.mcap",
        "mcap/rerun/simple_protobuf_vec3.mcap",
        "mcap/rerun/foxglove_log.mcap",
    ];
    let mut report = Vec::new();
    for rel in files {
        let path = fixture(rel);
        let file = McapFile::open(&path).unwrap();
        let sum = file.summary().unwrap_or_else(|e| panic!("{rel}: {e}"));
        report.push(format!("{rel}: indexed={} notes={:?}", sum.indexed, sum.notes));
        let bytes = std::fs::read(&path).unwrap();
        let reference: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.id, m.sequence, m.log_time, m.data.to_vec())
            })
            .collect();
        let key = |m: scizor_mcap::records::MessageView<'_>| (m.channel_id(), m.sequence, m.log_time, m.data.to_vec());
        let indexed: Vec<_> = file.messages(&MessageFilter::all()).map(|m| key(m.unwrap())).collect();
        let linear: Vec<_> = file.messages_linear(&MessageFilter::all()).map(|m| key(m.unwrap())).collect();
        assert_eq!(indexed, reference, "{rel}");
        assert_eq!(linear, reference, "{rel}");
        assert_eq!(sum.message_count, reference.len() as u64, "{rel}");
        let mut per: BTreeMap<u16, u64> = BTreeMap::new();
        for m in &reference {
            *per.entry(m.0).or_default() += 1;
        }
        for c in &sum.channels {
            assert_eq!(c.message_count, per.get(&c.channel.id).copied().unwrap_or(0), "{rel} channel {}", c.channel.id);
        }
        // Every record is readable through records() as well.
        let n = file
            .records()
            .inspect(|r| {
                if let Err(e) = r {
                    panic!("{rel}: {e}")
                }
            })
            .count();
        assert!(n > 0);
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn rerun_file_summary() {
    let file = open("mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap");
    let sum = file.summary().unwrap();
    assert!(sum.indexed, "{:?}", sum.notes);
    assert_eq!(sum.schemas.len(), 29);
    assert_eq!(sum.channels.len(), 32);
    assert_eq!(sum.message_count, 194);
    assert_eq!(sum.chunks.count, 2);
    assert_eq!(sum.chunks.compressions, vec![String::new()]);
    assert_eq!(sum.chunks.target_chunk_size, Some(sum.chunks.uncompressed_sizes[0]));
    let joint = file
        .topic_infos()
        .unwrap()
        .into_iter()
        .filter(|t| t.schema_name == "sensor_msgs/msg/JointState")
        .map(|t| t.message_count)
        .sum::<u64>();
    assert_eq!(joint, 15);
    // Uncompressed chunks: message data borrows from the map.
    let m = file.messages(&MessageFilter::all()).next().unwrap().unwrap();
    assert!(matches!(m.data, std::borrow::Cow::Borrowed(_)));
}

#[test]
fn damaged_summary_falls_back_to_linear() {
    let src = fixture("mcap/rosbag2/wbag/wbag_0.mcap");
    let mut bytes = std::fs::read(&src).unwrap();
    let original = McapFile::open(&src).unwrap();
    let len = bytes.len();
    // summary_start is the first field of the Footer (29 bytes + 8 magic from the end).
    let footer = len - 8 - 29;
    let summary_start = u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().unwrap()) as usize;
    let victim = (summary_start + footer) / 2;
    bytes[victim] ^= 0x5a;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("damaged.mcap");
    std::fs::write(&p, &bytes).unwrap();
    let file = McapFile::open(&p).unwrap();
    let reason = file.index_status().unwrap_err();
    assert!(reason.contains("CRC"), "{reason}");
    let sum = file.summary().unwrap();
    assert!(!sum.indexed);
    assert_eq!(topic_counts(&file), topic_counts(&original));
    assert_eq!(
        file.messages(&MessageFilter::all().topic("AAA")).count(),
        original.messages(&MessageFilter::all().topic("AAA")).count()
    );
}

/// The fixtures hold no lz4 file: write one (and zstd / uncompressed ones) with the crate's
/// writer, with several chunks, an empty channel, an attachment and metadata.
#[test]
fn written_files_all_compressions() {
    use mcap::records::{MessageHeader, Metadata};
    let dir = tempfile::tempdir().unwrap();
    for (name, compression) in
        [("none", None), ("zstd", Some(mcap::Compression::Zstd)), ("lz4", Some(mcap::Compression::Lz4))]
    {
        let p = dir.path().join(format!("{name}.mcap"));
        {
            let f = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
            let mut w = mcap::WriteOptions::new()
                .compression(compression)
                .chunk_size(Some(4096))
                .profile("ros2")
                .create(f)
                .unwrap();
            let schema = w.add_schema("std_msgs/msg/String", "ros2msg", b"string data").unwrap();
            let a = w.add_channel(schema, "/a", "cdr", &BTreeMap::new()).unwrap();
            let b = w.add_channel(schema, "/b", "cdr", &BTreeMap::new()).unwrap();
            let _empty = w.add_channel(schema, "/empty", "cdr", &BTreeMap::new()).unwrap();
            for i in 0..500u32 {
                let ch = if i % 3 == 0 { b } else { a };
                let payload = vec![(i % 251) as u8; 40];
                w.write_to_known_channel(
                    &MessageHeader {
                        channel_id: ch,
                        sequence: i,
                        log_time: 1000 + i as u64 * 10,
                        publish_time: 1000 + i as u64 * 10,
                    },
                    &payload,
                )
                .unwrap();
            }
            w.attach(&mcap::Attachment {
                log_time: 5,
                create_time: 6,
                name: "calib.yaml".into(),
                media_type: "text/yaml".into(),
                data: std::borrow::Cow::Borrowed(b"k: v\n"),
            })
            .unwrap();
            w.write_metadata(&Metadata {
                name: "rosbag2".into(),
                metadata: [("k".to_string(), "v".to_string())].into(),
            })
            .unwrap();
            w.finish().unwrap();
        }
        let file = McapFile::open(&p).unwrap();
        let sum = file.summary().unwrap();
        assert!(sum.indexed, "{name}: {:?}", sum.notes);
        assert_eq!(sum.chunks.compressions, vec![if name == "none" { String::new() } else { name.to_string() }]);
        assert!(sum.chunks.count > 3, "{name}: {} chunks", sum.chunks.count);
        assert!(sum.chunks.target_chunk_size.unwrap() >= 4096, "{name}");
        assert_eq!(sum.profile, "ros2");
        assert_eq!(sum.attachments.len(), 1);
        assert_eq!(file.attachment_data(&sum.attachments[0]).unwrap(), b"k: v\n");
        assert_eq!(sum.metadata.len(), 1);
        let counts = topic_counts(&file);
        assert_eq!(counts, [("/a".to_string(), 333), ("/b".to_string(), 167), ("/empty".to_string(), 0)].into());
        // [2000, 3000): log times 1000 + 10 i, i in 100..200; on /b: i % 3 == 0.
        let f = MessageFilter::all().topic("/b").time_range(Some(2000), Some(3000));
        let want = (100..200).filter(|i| i % 3 == 0).count();
        assert_eq!(file.messages(&f).count(), want, "{name}");
        assert_eq!(file.messages_linear(&f).count(), want, "{name}");
        for m in file.messages(&f) {
            let m = m.unwrap();
            assert_eq!(m.data.as_ref(), &vec![(m.sequence % 251) as u8; 40][..]);
        }
        // records(): all 500 messages inline, no Chunk / MessageIndex.
        let n = file.records().filter(|r| matches!(r.as_ref().unwrap().record, Record::Message { .. })).count();
        assert_eq!(n, 500, "{name}");
        // Linear summary agrees with the indexed one.
        let mut cut = std::fs::read(&p).unwrap();
        cut.truncate(cut.len() - 10);
        let pc = dir.path().join(format!("{name}_cut.mcap"));
        std::fs::write(&pc, &cut).unwrap();
        let lin = McapFile::open(&pc).unwrap().summary().unwrap();
        assert!(!lin.indexed);
        assert_eq!(lin.topic_infos(), sum.topic_infos(), "{name}");
        assert_eq!(lin.chunks, sum.chunks, "{name}");
        assert_eq!(lin.attachments, sum.attachments, "{name}");
        assert_eq!(lin.metadata, sum.metadata, "{name}");
        assert_eq!(lin.schemas, sum.schemas, "{name}");
    }
}
