//! Fuzz target `interchange_csv`: the check [`leg_fuzz_checks::interchange_csv`] on libFuzzer's inputs.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| leg_fuzz_checks::interchange_csv(data));
