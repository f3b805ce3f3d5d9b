//! Fuzz target `sdo_response`: the check [`leg_fuzz_checks::sdo_response`] on libFuzzer's inputs.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| leg_fuzz_checks::sdo_response(data));
