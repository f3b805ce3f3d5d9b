//! Fuzz target `sensor_board_decoder`: the check [`leg_fuzz_checks::sensor_board_decoder`] on libFuzzer's inputs.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| leg_fuzz_checks::sensor_board_decoder(data));
