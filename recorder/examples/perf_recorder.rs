//! The recorder benchmark without the rest of the `leg` binary (same code as `leg perf-recorder`):
//! `cargo run --release -p leg-recorder --example perf_recorder -- [MESSAGES] [zstd|lz4|none]`.

use leg_recorder::WriterOptions;
use leg_recorder::perf::{PerfOptions, throughput};
use leg_recorder::writer::ChunkCompression;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let messages: u64 = match std::env::args().nth(1) {
        Some(n) => n.parse()?,
        None => 10_000_000,
    };
    let compression = match std::env::args().nth(2).as_deref() {
        None | Some("zstd") => ChunkCompression::Zstd,
        Some("lz4") => ChunkCompression::Lz4,
        Some("none") => ChunkCompression::None,
        Some(other) => {
            return Err(format!("unknown compression {other:?} (zstd, lz4 or none)").into());
        }
    };
    let path = std::env::temp_dir().join(format!("leg-perf-recorder-{}.mcap", std::process::id()));
    let r = throughput(&PerfOptions {
        messages,
        path: path.clone(),
        queue: leg_recorder::recorder::DEFAULT_QUEUE_CAPACITY,
        writer: WriterOptions {
            compression,
            // The benchmark's own scratch file (named by this process's id).
            overwrite: true,
            ..WriterOptions::default()
        },
    })?;
    let _ = std::fs::remove_file(&path);
    println!("{r:#?}");
    println!(
        "{:.0} msg/s, {:.0} ns CPU/msg, RSS growth {} KiB from start, {} KiB after warm-up",
        r.messages_per_s,
        r.cpu_ns_per_message,
        r.rss_end_kib.saturating_sub(r.rss_start_kib),
        r.rss_end_kib.saturating_sub(r.rss_warm_kib)
    );
    Ok(())
}
