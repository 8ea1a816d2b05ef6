//! MCAP records, summary, index and message views, and validate's checks, over any bytes (McapFile maps a file, so
//! each input is written to one in memory-backed /dev/shm where there is one).
#![no_main]
use libfuzzer_sys::fuzz_target;
use scizor_mcap::records::{McapFile, MessageFilter};

fuzz_target!(|data: &[u8]| {
    let dir = if std::path::Path::new("/dev/shm").is_dir() { "/dev/shm" } else { "/tmp" };
    let path = format!("{dir}/scizor-fuzz-mcap-{}.mcap", std::process::id());
    std::fs::write(&path, data).unwrap();
    if let Ok(file) = McapFile::open(&path) {
        for record in file.records().take(10_000) {
            if record.is_err() {
                break;
            }
        }
        let _ = file.summary();
        let _ = file.topic_infos();
        let _ = file.index_status();
        for message in file.messages(&MessageFilter::all()).take(10_000) {
            if message.is_err() {
                break;
            }
        }
        let _ = file.verify_message_indexes();
        let mut cursor = file.message_cursor(&MessageFilter::all());
        for _ in 0..10_000 {
            match cursor.next() {
                Some(Ok(_)) => {}
                _ => break,
            }
        }
    }
    // The doctor reads every part of the file again, with its own checks.
    let _ = scizor_mcap::validate::validate(std::path::Path::new(&path));
});
