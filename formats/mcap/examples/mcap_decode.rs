//! Read-and-decode throughput of the MCAP reader and the schema-driven CDR decoder: opens a
//! file, reads its messages through [`McapFile::message_cursor`] (each chunk decompressed into
//! one reused buffer, messages framed in place and borrowed, not copied), builds one [`ChannelDecoder`] per cdr/ros2msg channel (once, from the summary), decodes
//! every message of those channels in file order (Image and CompressedImage through the typed
//! fast paths, which borrow the pixels) and prints one JSON line
//! `{"messages", "bytes", "seconds"}`: messages decoded, their total payload bytes, and the
//! seconds the open-read-decode loop took. Used by `bench/run_mcap_bench.sh`.
//!
//!     cargo run --release --example mcap_decode -p scizor-mcap -- FILE.mcap
//!
//! Messages on channels that are not cdr + ros2msg are counted apart (`skipped`) and not
//! decoded; a message that fails to decode is an error (exit 1).

use std::collections::HashMap;
use std::hint::black_box;
use std::process::ExitCode;
use std::time::Instant;

use scizor_mcap::cdr::ChannelDecoder;
use scizor_mcap::records::{ChannelInfo, McapFile, MessageFilter};

fn main() -> ExitCode {
    let Some(path) = std::env::args_os().nth(1) else {
        eprintln!("usage: mcap_decode FILE.mcap");
        return ExitCode::from(2);
    };
    match run(std::path::Path::new(&path)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mcap_decode: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(path: &std::path::Path) -> Result<(), String> {
    let t0 = Instant::now();
    let file = McapFile::open(path).map_err(|e| e.to_string())?;
    let summary = file.summary().map_err(|e| e.to_string())?;
    // One decoder per channel, built once; `None` for channels that are not cdr + ros2msg.
    let mut decoders: HashMap<u16, Option<ChannelDecoder>> = HashMap::new();
    for c in &summary.channels {
        decoders.insert(c.channel.id, decoder_for(&c.channel)?);
    }
    let (mut messages, mut bytes, mut skipped) = (0u64, 0u64, 0u64);
    // The lending cursor: message data borrowed from the map or the reused chunk buffer.
    let mut cursor = file.message_cursor(&MessageFilter::all());
    while let Some(m) = cursor.next() {
        let m = m.map_err(|e| e.to_string())?;
        let id = m.channel.id;
        let decoder = match decoders.get(&id) {
            Some(d) => d,
            // A channel the summary did not list (linear scan of a damaged file): build it now.
            None => decoders.entry(id).or_insert(decoder_for(&m.channel)?),
        };
        let Some(decoder) = decoder else {
            skipped += 1;
            continue;
        };
        let where_ = |e: scizor_mcap::McapError| {
            format!("message at offset {} on {} (log time {}): {e}", m.offset, m.channel.topic, m.log_time)
        };
        // Images through the typed paths, which borrow the pixels instead of copying them (what
        // the driver's mapping does too); everything else through the schema-driven decoder.
        match m.channel.schema_name() {
            "sensor_msgs/msg/Image" => {
                black_box(scizor_mcap::cdr::decode_image(&m.data).map_err(where_)?);
            }
            "sensor_msgs/msg/CompressedImage" => {
                black_box(scizor_mcap::cdr::decode_compressed_image(&m.data).map_err(where_)?);
            }
            _ => {
                black_box(decoder.decode(&m.data).map_err(where_)?);
            }
        }
        messages += 1;
        bytes += m.data.len() as u64;
    }
    let seconds = t0.elapsed().as_secs_f64();
    let mut out = serde_json::json!({ "messages": messages, "bytes": bytes, "seconds": (seconds * 1e4).round() / 1e4 });
    if skipped > 0 {
        out["skipped"] = skipped.into();
    }
    println!("{out}");
    Ok(())
}

/// The decoder of a cdr + ros2msg channel, `None` for any other channel.
fn decoder_for(ch: &ChannelInfo) -> Result<Option<ChannelDecoder>, String> {
    match &ch.schema {
        Some(s) if ch.message_encoding == "cdr" && s.encoding == "ros2msg" => {
            ChannelDecoder::new(&ch.message_encoding, &s.name, &s.encoding, &s.data)
                .map(Some)
                .map_err(|e| format!("channel {} ({}): {e}", ch.id, ch.topic))
        }
        _ => Ok(None),
    }
}
