//! Compiles `proto/` with the pure-Rust `protox` (no system `protoc`): the FileDescriptorSet is both
//! the input of `prost-build` and the MCAP schema data written into every recording.

use std::path::PathBuf;

use prost::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let proto = "proto/leg/recorder/v1/messages.proto";
    println!("cargo:rerun-if-changed={proto}");
    let out = PathBuf::from(std::env::var("OUT_DIR")?);

    // With source info (comments) for the generated Rust docs.
    let documented = protox::Compiler::new(["proto"])?
        .include_source_info(true)
        .include_imports(true)
        .open_files([proto])?
        .file_descriptor_set();
    // Without source info for the schema data stored in recordings (smaller; decoders ignore comments).
    let compact = protox::Compiler::new(["proto"])?
        .include_source_info(false)
        .include_imports(true)
        .open_files([proto])?
        .file_descriptor_set();
    std::fs::write(out.join("leg_recorder_v1.fds"), compact.encode_to_vec())?;

    prost_build::Config::new().compile_fds(documented)?;
    Ok(())
}
