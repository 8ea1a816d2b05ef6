//! TFRecord framing (lengths and masked CRCs) and the tf.train.Example inside each record.
#![no_main]
use libfuzzer_sys::fuzz_target;
use prost::Message;
use scizor_rlds::example::{count_elements, Example};
use scizor_rlds::tfrecord;

fuzz_target!(|data: &[u8]| {
    // The bytes as a shard, and as one record's payload.
    if let Ok(spans) = tfrecord::scan(data) {
        for (index, span) in spans.iter().enumerate().take(1000) {
            if let Ok(payload) = tfrecord::payload(data, index, *span) {
                decode(payload);
            }
        }
    }
    decode(data);
});

fn decode(payload: &[u8]) {
    let _ = count_elements(payload, "steps/action");
    if let Ok(example) = Example::decode(bytes::Bytes::copy_from_slice(payload)) {
        for entry in example.entries() {
            if let Some(kind) = entry.kind() {
                let n = kind.len();
                let _ = kind.slice(0, n / 2);
            }
        }
    }
}
