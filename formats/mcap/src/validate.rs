//! `validate` for MCAP, in the manner of `mcap doctor`: the data section read record by
//! record (chunk CRCs checked), then the summary section compared with what the records
//! hold, each finding with a code of [`CHECKS`]; and `validate --fix`, a rewrite from the
//! records alone, which rebuilds the summary, the indexes and the statistics.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use mcap::records::Record;
use scizor_episode::{Check, DriverError, Finding, FixReport};

use crate::error::McapError;
use crate::records::{McapFile, MessageFilter, INCOMPLETE_SUMMARY};
use crate::rewrite::Rewriter;

pub const NOT_MCAP: Check =
    Check::error("MC001", "the file opens and starts with the MCAP magic", "not an MCAP file, or unreadable");
pub const TRUNCATED: Check = Check::error(
    "MC002",
    "the data section ends with a whole record",
    "the recording was cut off; everything before the offset is readable (`convert` keeps it)",
);
pub const CHUNK_CRC: Check = Check::error(
    "MC003",
    "every chunk's records match the chunk's CRC",
    "the chunk is damaged; its messages cannot be trusted",
);
pub const MALFORMED: Check =
    Check::error("MC004", "every record parses", "a damaged record; the file cannot be read past it");
pub const NO_SUMMARY: Check = Check::warning(
    "MC010",
    "the file has a summary section",
    "readers fall back to a linear scan (slow, no seeking); `validate --fix` writes one",
)
.fixable();
pub const SUMMARY_UNUSABLE: Check = Check::error(
    "MC011",
    "the summary section is intact (CRC, offsets)",
    "indexed readers fail or read wrong data; `validate --fix` rebuilds it from the records",
)
.fixable();
pub const SUMMARY_INCOMPLETE: Check = Check::warning(
    "MC014",
    "the summary section can drive indexed reading (statistics, repeated schemas and channels, chunk indexes)",
    "valid MCAP, but readers scan linearly; `validate --fix` writes a complete summary",
)
.fixable();
pub const STATISTICS: Check = Check::warning(
    "MC012",
    "the Statistics record matches the messages",
    "tools report wrong counts and time ranges; `validate --fix` rebuilds the statistics",
)
.fixable();
pub const INDEX: Check = Check::error(
    "MC013",
    "the chunk and message indexes find every message",
    "indexed readers miss or misplace messages; `validate --fix` rebuilds the indexes",
)
.fixable();
pub const UNKNOWN_SCHEMA: Check = Check::error(
    "MC020",
    "every channel's schema is defined",
    "the channel's messages cannot be decoded; restore the Schema record",
);
pub const SCHEMALESS: Check = Check::warning(
    "MC021",
    "every channel has a schema",
    "a schemaless channel's messages are opaque bytes to every decoder; record with a schema",
);
pub const UNKNOWN_CHANNEL: Check = Check::error(
    "MC022",
    "every message's channel is defined before it",
    "the message cannot be attributed to a topic",
);
pub const LOG_TIME_ORDER: Check = Check::warning(
    "MC030",
    "messages are in log-time order",
    "readers that stream in file order see time go backwards; `convert` or `mcap sort` reorders",
);

/// Every code MCAP's validate reports.
pub static CHECKS: &[Check] = &[
    NOT_MCAP,
    TRUNCATED,
    CHUNK_CRC,
    MALFORMED,
    NO_SUMMARY,
    SUMMARY_UNUSABLE,
    STATISTICS,
    INDEX,
    UNKNOWN_SCHEMA,
    SCHEMALESS,
    UNKNOWN_CHANNEL,
    LOG_TIME_ORDER,
];

/// Per channel: how many messages, and the wrapping sum of their fingerprints (an
/// order-independent digest, so the indexed read may yield them in another order).
type Tally = BTreeMap<u16, (u64, u64)>;

/// A message's identity for comparing two reads of it: times, sequence and payload.
fn fingerprint(log_time: u64, publish_time: u64, sequence: u32, data: &[u8]) -> u64 {
    let mix = |mut z: u64| {
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    let payload = crate::records::crc32(data) as u64 | (data.len() as u64) << 32;
    [log_time, publish_time, sequence as u64, payload].into_iter().fold(0, |h, v| mix(h ^ mix(v)))
}

fn add(tally: &mut Tally, channel: u16, print: u64) {
    let entry = tally.entry(channel).or_default();
    entry.0 += 1;
    entry.1 = entry.1.wrapping_add(print);
}

/// What the records hold, counted in one linear pass.
#[derive(Default)]
struct Counted {
    per_channel: Tally,
    start: Option<u64>,
    end: Option<u64>,
    statistics: Option<mcap::records::Statistics>,
    /// Whether the data section read to its end without error.
    complete: bool,
    /// Whether a record after DataEnd failed to parse (reported as MC011 by the scan).
    summary_damaged: bool,
}

pub fn validate(path: &Path) -> Result<Vec<Finding>, DriverError> {
    let file = match McapFile::open(path) {
        Ok(f) => f,
        Err(e) => return Ok(vec![finding(&NOT_MCAP, path, e)]),
    };
    let mut found = Vec::new();
    let counted = scan(&file, &mut found);
    if !counted.complete || counted.summary_damaged {
        return Ok(found);
    }
    match file.index_status() {
        Err(reason) if reason.contains("no summary section") => {
            found.push(NO_SUMMARY.found(reason).file(path));
            return Ok(found);
        }
        Err(reason) if reason.starts_with(INCOMPLETE_SUMMARY) => {
            found.push(SUMMARY_INCOMPLETE.found(reason).file(path));
            // The Statistics record may still be there to compare.
            if let Some(stats) = &counted.statistics {
                check_statistics(path, stats, &counted, &mut found);
            }
            return Ok(found);
        }
        Err(reason) => {
            found.push(SUMMARY_UNUSABLE.found(format!("the summary section is not usable: {reason}")).file(path));
            return Ok(found);
        }
        Ok(()) => {}
    }
    if let Some(stats) = &counted.statistics {
        check_statistics(path, stats, &counted, &mut found);
    }
    let mut indexed = Tally::new();
    for message in file.messages(&MessageFilter::all()) {
        match message {
            Ok(m) => add(&mut indexed, m.channel_id(), fingerprint(m.log_time, m.publish_time, m.sequence, &m.data)),
            Err(e) => {
                found.push(finding(&INDEX, path, e));
                return Ok(found);
            }
        }
    }
    if let Err(e) = file.verify_message_indexes() {
        found.push(finding(&INDEX, path, e));
    }
    if indexed != counted.per_channel {
        let total = |m: &Tally| m.values().map(|(n, _)| n).sum::<u64>();
        let (through, held) = (total(&indexed), total(&counted.per_channel));
        let what = if through == held {
            format!("reading through the indexes finds {through} messages, as many as the data section holds, but not the same ones")
        } else {
            format!("reading through the indexes finds {through} messages, the data section holds {held}")
        };
        found.push(INDEX.found(what).file(path));
    }
    Ok(found)
}

fn finding(check: &Check, path: &Path, error: McapError) -> Finding {
    let offset = error.offset();
    let mut f = check.found(error.located(path).message).file(path);
    f.offset = offset;
    f
}

/// The linear pass: framing, chunk CRCs, channels against schemas, messages against
/// channels, log-time order.
fn scan(file: &McapFile, found: &mut Vec<Finding>) -> Counted {
    let path = file.path();
    let mut counted = Counted::default();
    let mut schemas: BTreeSet<u16> = BTreeSet::new();
    let mut channels: BTreeMap<u16, (u16, String)> = BTreeMap::new();
    let mut last_log_time: Option<u64> = None;
    let mut out_of_order: Option<(u64, u64, u64, u64)> = None; // (count, offset, before, at)
    let mut past_data_end = false;
    for record in file.records() {
        let view = match record {
            Ok(v) => v,
            // The data section is whole; what follows DataEnd is the summary's.
            Err(e) if past_data_end => {
                let offset = e.offset();
                let mut f = SUMMARY_UNUSABLE
                    .found(format!("the summary section is damaged: {}", e.located(path).message))
                    .file(path);
                f.offset = offset;
                found.push(f);
                counted.summary_damaged = true;
                break;
            }
            Err(e) => {
                let check = match &e {
                    McapError::Truncated { .. } => &TRUNCATED,
                    McapError::ChunkCrc { .. } => &CHUNK_CRC,
                    McapError::UnknownChannel { .. } => &UNKNOWN_CHANNEL,
                    _ => &MALFORMED,
                };
                found.push(finding(check, path, e));
                return counted;
            }
        };
        match view.record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id);
            }
            Record::Channel(c) => {
                channels.entry(c.id).or_insert((c.schema_id, c.topic));
            }
            Record::Message { header, data } => {
                if !channels.contains_key(&header.channel_id) {
                    found.push(
                        UNKNOWN_CHANNEL
                            .found(format!(
                                "message on channel {}, which no Channel record before it defines",
                                header.channel_id
                            ))
                            .file(path)
                            .offset(view.offset),
                    );
                    return counted;
                }
                let print = fingerprint(header.log_time, header.publish_time, header.sequence, &data);
                add(&mut counted.per_channel, header.channel_id, print);
                counted.start = Some(counted.start.map_or(header.log_time, |s| s.min(header.log_time)));
                counted.end = Some(counted.end.map_or(header.log_time, |s| s.max(header.log_time)));
                if let Some(before) = last_log_time.filter(|&b| header.log_time < b) {
                    let entry = out_of_order.get_or_insert((0, view.offset, before, header.log_time));
                    entry.0 += 1;
                }
                last_log_time = Some(last_log_time.map_or(header.log_time, |b| b.max(header.log_time)));
            }
            Record::Statistics(s) => counted.statistics = Some(s),
            Record::DataEnd(_) if view.chunk_offset.is_none() => past_data_end = true,
            _ => {}
        }
    }
    counted.complete = true;
    for (id, (schema_id, topic)) in &channels {
        if *schema_id == 0 {
            found.push(SCHEMALESS.found(format!("channel {id} has no schema")).file(path).key(topic.clone()));
        } else if !schemas.contains(schema_id) {
            found.push(
                UNKNOWN_SCHEMA
                    .found(format!("channel {id} references schema {schema_id}, which the file does not define"))
                    .file(path)
                    .key(topic.clone()),
            );
        }
    }
    if let Some((count, offset, before, at)) = out_of_order {
        found.push(
            LOG_TIME_ORDER
                .found(format!(
                    "{count} message(s) earlier than one before them; the first has log time {at} after {before}"
                ))
                .file(path)
                .offset(offset),
        );
    }
    counted
}

fn check_statistics(path: &Path, stats: &mcap::records::Statistics, counted: &Counted, found: &mut Vec<Finding>) {
    let messages: u64 = counted.per_channel.values().map(|(n, _)| n).sum();
    let mut wrong = Vec::new();
    if stats.message_count != messages {
        wrong.push(format!("message_count {} (the data hold {messages})", stats.message_count));
    }
    if messages > 0 {
        if Some(stats.message_start_time) != counted.start {
            wrong.push(format!(
                "message_start_time {} (the data start at {})",
                stats.message_start_time,
                counted.start.unwrap_or(0)
            ));
        }
        if Some(stats.message_end_time) != counted.end {
            wrong.push(format!(
                "message_end_time {} (the data end at {})",
                stats.message_end_time,
                counted.end.unwrap_or(0)
            ));
        }
    }
    let stored: BTreeMap<u16, u64> =
        stats.channel_message_counts.iter().filter(|(_, n)| **n > 0).map(|(k, v)| (*k, *v)).collect();
    let held: BTreeMap<u16, u64> = counted.per_channel.iter().map(|(k, (n, _))| (*k, *n)).collect();
    if !stats.channel_message_counts.is_empty() && stored != held {
        wrong.push("channel_message_counts differ from the messages per channel".into());
    }
    if !wrong.is_empty() {
        found.push(
            STATISTICS.found(format!("the Statistics record says {}", wrong.join(", "))).file(path).key("Statistics"),
        );
    }
}

/// Rewrites `path` to `output` from its records alone. Refused when the data section itself
/// is damaged: a rewrite would then lose what cannot be read, which is not a fix.
pub fn fix(path: &Path, output: &Path) -> Result<FixReport, DriverError> {
    let findings = validate(path)?;
    if let Some(f) = findings.iter().find(|f| {
        [TRUNCATED.code, CHUNK_CRC.code, MALFORMED.code, UNKNOWN_CHANNEL.code, NOT_MCAP.code, UNKNOWN_SCHEMA.code]
            .contains(&f.code)
    }) {
        return Err(DriverError::new(
            path,
            format!("cannot be fixed losslessly ({} {}): {}", f.code, f.severity, f.message),
        ));
    }
    let file = McapFile::open(path).map_err(|e| e.located(path))?;
    let summary = file.linear_summary_of_records().map_err(|e| e.located(path))?;
    let mut rewriter = Rewriter::create_indexed(&summary, output).map_err(|e| e.located(output))?;
    rewriter.add_linear(&file, &summary).map_err(|e| e.located(path))?;
    rewriter.finish().map_err(|e| e.located(output))?;
    let mut report = FixReport::default();
    for f in findings.iter().filter(|f| f.fixable) {
        let check = CHECKS.iter().find(|c| c.code == f.code).expect("a code of CHECKS");
        report.add(check, format!("summary, indexes and statistics rebuilt from the records ({})", f.message));
    }
    Ok(report)
}
