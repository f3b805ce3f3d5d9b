//! Fuzz target `rig_toml`: the check [`leg_fuzz_checks::rig_toml`] on libFuzzer's inputs.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| leg_fuzz_checks::rig_toml(data));
