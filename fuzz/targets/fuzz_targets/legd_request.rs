//! Fuzz target `legd_request`: the check [`leg_fuzz_checks::legd_request`] on libFuzzer's inputs.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| leg_fuzz_checks::legd_request(data));
