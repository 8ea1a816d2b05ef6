//! ros2msg schema text, as an MCAP Schema record carries it, parsed into a registry.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = scizor_mcap::ros2msg::parse_schema("fuzz_msgs/msg/Root", text);
    }
});
