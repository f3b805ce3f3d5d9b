//! Fuzz target `slcan_parser`: the check [`leg_fuzz_checks::slcan_parser`] on libFuzzer's inputs.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| leg_fuzz_checks::slcan_parser(data));
