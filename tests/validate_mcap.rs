//! validate as a doctor on MCAP recordings: the foxglove conformance files and the rosbag2 /
//! rerun recordings, clean and with records mutated byte by byte; `--fix` rebuilding the
//! summary from the records.

mod common;

use std::path::{Path, PathBuf};

use common::{cli, contents, diagnose, fixture, s};

const TALKER: &str = "mcap/rosbag2/talker/talker.mcap"; // zstd chunk with CRC, full summary
const UNCOMPRESSED: &str = "mcap/rosbag2/convert_b/rewriter_b_0.mcap"; // uncompressed chunk, CRC 0

/// A top-level record: opcode, file offset of the opcode, body length.
#[derive(Clone, Copy, Debug)]
struct Frame {
    op: u8,
    at: usize,
    len: usize,
}

impl Frame {
    fn body(&self) -> usize {
        self.at + 9
    }
}

/// The records between `start` and `end` of `bytes` (the file after its magic, or a chunk's
/// records), stopping at the Footer.
fn frames(bytes: &[u8], start: usize, end: usize) -> Vec<Frame> {
    let mut out = Vec::new();
    let mut at = start;
    while at + 9 <= end {
        let op = bytes[at];
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        out.push(Frame { op, at, len });
        if op == 0x02 {
            break;
        }
        at += 9 + len;
    }
    out
}

/// The records inside an uncompressed Chunk record.
fn chunk_frames(bytes: &[u8], chunk: Frame) -> Vec<Frame> {
    let body = chunk.body();
    let compression_len = u32::from_le_bytes(bytes[body + 28..body + 32].try_into().unwrap()) as usize;
    assert_eq!(compression_len, 0, "an uncompressed chunk");
    let records = body + 32 + 8;
    let records_len = u64::from_le_bytes(bytes[body + 32..body + 40].try_into().unwrap()) as usize;
    frames(bytes, records, records + records_len)
}

fn put_u64(bytes: &mut [u8], at: usize, value: u64) {
    bytes[at..at + 8].copy_from_slice(&value.to_le_bytes());
}

fn get_u64(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap())
}

/// Writes `fixture` changed by `mutate` into `dir` and returns its path.
fn mutated(dir: &Path, fixture_path: &str, mutate: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let mut bytes = std::fs::read(fixture(fixture_path)).unwrap();
    mutate(&mut bytes);
    let path = dir.join(Path::new(fixture_path).file_name().unwrap());
    std::fs::write(&path, bytes).unwrap();
    path
}

/// Zeroes the Footer's summary CRC, so a summary edited on purpose is not refused for it.
fn unset_summary_crc(bytes: &mut [u8]) {
    let at = bytes.len() - 8 - 4;
    bytes[at..at + 4].copy_from_slice(&[0; 4]);
}

#[test]
fn clean_recordings_have_no_errors_and_no_finding_the_mutations_below_provoke() {
    for name in [
        TALKER,
        UNCOMPRESSED,
        "mcap/rosbag2/cdr_test/cdr_test_0.mcap",
        "mcap/rerun/rosbag2_2025_09_10-13_03_56_0.mcap",
        "mcap/rerun/simple-protobuf.mcap",
        "mcap/rerun/foxglove_log.mcap",
        "mcap/rerun/simple_protobuf_vec3.mcap",
        "mcap/conformance/OneMessage/OneMessage-ch-chx-mx-rch-rsh-st-sum.mcap",
    ] {
        let d = diagnose(&fixture(name), &["--strict"]);
        assert_eq!((d.status, d.codes()), (0, Vec::<String>::new()), "{name}: {:#?}", d.findings());
    }
}

#[test]
fn a_chunk_whose_records_fail_its_crc_is_caught_with_its_offset() {
    let dir = tempfile::tempdir().unwrap();
    let mut chunk_at = 0;
    let path = mutated(dir.path(), UNCOMPRESSED, |bytes| {
        let chunk = frames(bytes, 8, bytes.len()).into_iter().find(|f| f.op == 0x06).unwrap();
        chunk_at = chunk.at;
        bytes[chunk.body() + 24..chunk.body() + 28].copy_from_slice(&0xdead_beef_u32.to_le_bytes());
    });
    let d = diagnose(&path, &[]);
    assert_eq!((d.status, d.codes()), (1, vec!["MC003".to_string()]));
    let f = d.finding("MC003");
    assert_eq!(f["offset"].as_u64(), Some(chunk_at as u64));
    assert!(f["message"].as_str().unwrap().contains("chunk CRC mismatch: stored deadbeef"), "{f}");
    let refused = cli(&["validate", s(&path), "--fix", s(&dir.path().join("fixed.mcap"))]);
    assert_eq!(refused.status, 1);
    assert!(refused.stderr.contains("cannot be fixed losslessly"), "{}", refused.stderr);
    assert!(!dir.path().join("fixed.mcap").exists());
}

#[test]
fn a_damaged_summary_is_caught_and_rebuilt_from_the_records() {
    let dir = tempfile::tempdir().unwrap();
    let path = mutated(dir.path(), TALKER, |bytes| {
        let schema = frames(bytes, 8, bytes.len()).into_iter().filter(|f| f.op == 0x03).nth(1).unwrap();
        bytes[schema.at + 9 + schema.len - 1] ^= 0x20; // the last byte of the repeated schema's text
    });
    let before = contents(&path);
    let d = diagnose(&path, &[]);
    assert_eq!((d.status, d.codes()), (1, vec!["MC011".to_string()]));
    assert!(d.finding("MC011")["message"].as_str().unwrap().contains("summary CRC mismatch"));

    let fixed = dir.path().join("fixed.mcap");
    let run = cli(&["validate", s(&path), "--fix", s(&fixed), "--strict", "--json"]);
    assert_eq!(run.status, 0, "{}{}", run.stdout, run.stderr);
    assert_eq!(run.json()["fixed"]["repairs"][0]["code"], "MC011");
    assert_eq!(contents(&path), before, "--fix changed its input");
    // Every message is still there, in the same topics.
    let info = |p: &Path| cli(&["info", s(p), "--json"]).ok().json();
    let (was, now) = (info(&fixture(TALKER)), info(&fixed));
    assert_eq!(was["topics"], now["topics"]);
    assert_eq!(now["attributes"]["indexed"], "true");
}

#[test]
fn statistics_that_do_not_match_the_messages_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let path = mutated(dir.path(), TALKER, |bytes| {
        let stats = frames(bytes, 8, bytes.len()).into_iter().find(|f| f.op == 0x0b).unwrap();
        // message_count (8), schema_count (2), channel_count, attachment_count,
        // metadata_count, chunk_count (4 each), then message_start_time.
        let start = stats.body() + 26;
        let was = get_u64(bytes, start);
        put_u64(bytes, start, was - 1_000);
        unset_summary_crc(bytes);
    });
    let d = diagnose(&path, &[]);
    assert_eq!((d.status, d.codes()), (0, vec!["MC012".to_string()]));
    let f = d.finding("MC012");
    assert_eq!((f["severity"].as_str(), f["key"].as_str()), (Some("warning"), Some("Statistics")));
    assert!(f["message"].as_str().unwrap().contains("message_start_time"), "{f}");
    // A real writer's slip of the same kind: rosbag2's go writer left log time 0 out.
    let real = diagnose(&fixture("mcap/rosbag2/convert_a/rewriter_a_0.mcap"), &[]);
    assert_eq!(real.codes(), ["MC012"]);
    let fixed = dir.path().join("fixed.mcap");
    cli(&["validate", s(&path), "--fix", s(&fixed), "--strict"]).ok();
}

#[test]
fn a_message_index_pointing_at_the_wrong_message_is_caught() {
    let dir = tempfile::tempdir().unwrap();
    let mut index_at = 0;
    let path = mutated(dir.path(), TALKER, |bytes| {
        let index = frames(bytes, 8, bytes.len()).into_iter().find(|f| f.op == 0x07).unwrap();
        index_at = index.at;
        // channel_id (2), entries' byte length (4), then (log_time, offset) pairs.
        let entries = index.body() + 6;
        let second_offset = get_u64(bytes, entries + 16 + 8);
        put_u64(bytes, entries + 8, second_offset);
    });
    let d = diagnose(&path, &[]);
    assert_eq!(d.status, 1, "{:#?}", d.findings());
    let f = d.finding("MC013");
    assert!(f["message"].as_str().unwrap().contains("where no such message starts"), "{f}");
    assert_eq!(f["offset"].as_u64(), Some(index_at as u64), "{f}");
    let fixed = dir.path().join("fixed.mcap");
    cli(&["validate", s(&path), "--fix", s(&fixed), "--strict"]).ok();
}

#[test]
fn channels_with_unknown_or_no_schemas_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let path = mutated(dir.path(), UNCOMPRESSED, |bytes| {
        let chunk = frames(bytes, 8, bytes.len()).into_iter().find(|f| f.op == 0x06).unwrap();
        let channel = chunk_frames(bytes, chunk).into_iter().find(|f| f.op == 0x04).unwrap();
        bytes[channel.body() + 2..channel.body() + 4].copy_from_slice(&99u16.to_le_bytes());
    });
    let d = diagnose(&path, &[]);
    assert_eq!(d.status, 1);
    let f = d.finding("MC020");
    assert!(f["message"].as_str().unwrap().contains("references schema 99"), "{f}");
    assert!(f["key"].is_string());
    let refused = cli(&["validate", s(&path), "--fix", s(&dir.path().join("fixed.mcap"))]);
    assert_eq!(refused.status, 1);

    let schemaless = fixture("mcap/conformance/OneSchemalessMessage/OneSchemalessMessage-ch-chx-mx-rch-st-sum.mcap");
    let d = diagnose(&schemaless, &[]);
    assert_eq!((d.status, d.codes()), (0, vec!["MC021".to_string()]));
    assert_eq!(d.finding("MC021")["severity"], "warning");
}

#[test]
fn messages_out_of_log_time_order_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let mut second_at = 0;
    let path = mutated(dir.path(), UNCOMPRESSED, |bytes| {
        let chunk = frames(bytes, 8, bytes.len()).into_iter().find(|f| f.op == 0x06).unwrap();
        let messages: Vec<Frame> = chunk_frames(bytes, chunk).into_iter().filter(|f| f.op == 0x05).collect();
        // channel_id (2), sequence (4), then log_time: the second message goes back in time.
        let second = get_u64(bytes, messages[1].body() + 6);
        put_u64(bytes, messages[0].body() + 6, second + 1_000);
        second_at = messages[1].at;
    });
    let d = diagnose(&path, &[]);
    let f = d.finding("MC030");
    assert_eq!(f["severity"], "warning");
    assert_eq!(f["offset"].as_u64(), Some(second_at as u64), "the first message that goes back in time");
    // The conformance set's TenMessages are out of order by design (0, 2, 1, 3, 3, 5, 4, ...).
    let ten = diagnose(&fixture("mcap/conformance/TenMessages/TenMessages-ch-chx-mx-rch-rsh-st-sum.mcap"), &[]);
    assert_eq!(ten.codes(), ["MC030"]);
    assert!(ten.finding("MC030")["message"].as_str().unwrap().starts_with("2 message(s)"));
}

#[test]
fn a_missing_or_incomplete_summary_is_a_warning_and_fix_writes_one() {
    let dir = tempfile::tempdir().unwrap();
    let bare = fixture("mcap/conformance/TenMessages/TenMessages.mcap");
    let d = diagnose(&bare, &[]);
    assert_eq!((d.status, d.codes()), (0, vec!["MC030".to_string(), "MC010".to_string()]));
    let fixed = dir.path().join("fixed.mcap");
    let run = cli(&["validate", s(&bare), "--fix", s(&fixed), "--json"]);
    assert_eq!(run.status, 0, "{}", run.stderr);
    let after = common::codes_of(&run.json()["fixed"]["findings"]);
    assert_eq!(after, ["MC030"], "the order of messages is the recording's, kept");

    let partial = fixture("mcap/conformance/OneMessage/OneMessage-ch-chx-mx-rch-st.mcap");
    let d = diagnose(&partial, &[]);
    assert_eq!((d.status, d.codes()), (0, vec!["MC014".to_string()]));
}

#[test]
fn a_truncated_recording_is_caught_at_its_offset() {
    let dir = tempfile::tempdir().unwrap();
    let path = mutated(dir.path(), TALKER, |bytes| bytes.truncate(2000));
    let d = diagnose(&path, &[]);
    assert_eq!((d.status, d.codes()), (1, vec!["MC002".to_string()]));
    assert_eq!(d.finding("MC002")["offset"].as_u64(), Some(45), "the chunk the file ends in");
}

#[test]
fn a_schemaless_channel_a_message_on_no_channel_and_a_malformed_record_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let channel_in_chunk = |bytes: &mut Vec<u8>, at: usize, value: u16| {
        let chunk = frames(bytes, 8, bytes.len()).into_iter().find(|f| f.op == 0x06).unwrap();
        let frame = chunk_frames(bytes, chunk).into_iter().find(|f| f.op == 0x04).unwrap();
        bytes[frame.body() + at..frame.body() + at + 2].copy_from_slice(&value.to_le_bytes());
    };
    let schemaless = mutated(dir.path(), UNCOMPRESSED, |bytes| channel_in_chunk(bytes, 2, 0));
    let f = diagnose(&schemaless, &[]).finding("MC021");
    assert_eq!(f["severity"], "warning");
    assert!(f["message"].as_str().unwrap().ends_with("has no schema"), "{f}");

    let sub = dir.path().join("orphan");
    std::fs::create_dir(&sub).unwrap();
    let orphan = mutated(&sub, UNCOMPRESSED, |bytes| {
        let chunk = frames(bytes, 8, bytes.len()).into_iter().find(|f| f.op == 0x06).unwrap();
        let message = chunk_frames(bytes, chunk).into_iter().find(|f| f.op == 0x05).unwrap();
        bytes[message.body()..message.body() + 2].copy_from_slice(&77u16.to_le_bytes());
    });
    let d = diagnose(&orphan, &[]);
    assert_eq!(d.status, 1);
    assert!(d.finding("MC022")["message"].as_str().unwrap().contains("channel 77"), "{:#?}", d.findings());

    let sub = dir.path().join("malformed");
    std::fs::create_dir(&sub).unwrap();
    let malformed = mutated(&sub, UNCOMPRESSED, |bytes| {
        let chunk = frames(bytes, 8, bytes.len()).into_iter().find(|f| f.op == 0x06).unwrap();
        let first = chunk_frames(bytes, chunk)[0];
        bytes[first.at] = 0x00; // opcode 0 is invalid
    });
    let d = diagnose(&malformed, &[]);
    assert_eq!((d.status, d.codes()), (1, vec!["MC004".to_string()]));
    assert!(d.finding("MC004")["message"].as_str().unwrap().contains("invalid opcode"));

    let not_mcap = dir.path().join("noise.mcap");
    std::fs::write(&not_mcap, b"certainly not an MCAP recording").unwrap();
    let d = diagnose(&not_mcap, &["--from", "mcap"]);
    assert_eq!((d.status, d.codes()), (1, vec!["MC001".to_string()]));
}
