//! What the robomimic driver parses out of attribute and group-name strings itself (libhdf5
//! reads the bytes; crashes there are the supervisor's to contain): `env_args` JSON for the
//! control frequency, and demo and filter-key names.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = scizor_robomimic::control_frequency(Some(text));
        let _ = scizor_robomimic::demo_number(text);
        let _ = scizor_robomimic::must_be_per_step(text);
    }
});
