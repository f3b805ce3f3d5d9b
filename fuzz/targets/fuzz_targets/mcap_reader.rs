//! Fuzz target `mcap_reader`: the check [`leg_fuzz_checks::mcap_reader`] on libFuzzer's inputs.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| leg_fuzz_checks::mcap_reader(data));
