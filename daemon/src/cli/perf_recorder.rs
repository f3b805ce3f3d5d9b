//! `leg perf-recorder`: sustained recorder throughput, CPU per message and RSS growth; with
//! `--paced-hz`, a paced synthetic recording (used by the crash-recovery test).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, ValueEnum};
use leg_recorder::WriterOptions;
use leg_recorder::perf::{PerfOptions, paced, throughput};
use leg_recorder::writer::ChunkCompression;

/// Chunk compression choice.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum CompressionArg {
    /// Zstandard.
    Zstd,
    /// LZ4.
    Lz4,
    /// None.
    None,
}

/// Arguments of `leg perf-recorder`.
#[derive(Debug, Args)]
pub struct PerfRecorderArgs {
    /// Messages to write.
    #[arg(long, default_value_t = 10_000_000)]
    pub messages: u64,
    /// Output file; defaults to a temporary file that is deleted afterwards.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Recorder queue capacity (records).
    #[arg(long, default_value_t = leg_recorder::recorder::DEFAULT_QUEUE_CAPACITY)]
    pub queue: usize,
    /// Chunk compression.
    #[arg(long, value_enum, default_value = "zstd")]
    pub compression: CompressionArg,
    /// Instead of the throughput benchmark, record at this rate (Hz, wall-clock host times) with the
    /// never-blocking producer; requires --output and --seconds.
    #[arg(long)]
    pub paced_hz: Option<f64>,
    /// Duration of the paced recording, s.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Replace an existing `--output` file.
    #[arg(long)]
    pub overwrite: bool,
}

/// Run `leg perf-recorder`.
pub fn run(args: &PerfRecorderArgs) -> Result<()> {
    if let Some(hz) = args.paced_hz {
        let Some(path) = &args.output else {
            bail!("--paced-hz needs --output");
        };
        if !(hz > 0.0 && args.seconds > 0.0) {
            bail!("--paced-hz and --seconds must be positive");
        }
        let r = paced(path, hz, args.seconds, args.queue, args.overwrite, |n| {
            eprintln!("recorded {n} samples");
        })?;
        println!(
            "paced: {} samples offered, {} records dropped, {} messages written to {}",
            r.offered,
            r.dropped,
            r.summary.messages,
            r.summary.path.display()
        );
        return Ok(());
    }
    let path = match &args.output {
        Some(p) => p.clone(),
        None => std::env::temp_dir().join(format!("leg-perf-recorder-{}.mcap", std::process::id())),
    };
    let writer = WriterOptions {
        compression: match args.compression {
            CompressionArg::Zstd => ChunkCompression::Zstd,
            CompressionArg::Lz4 => ChunkCompression::Lz4,
            CompressionArg::None => ChunkCompression::None,
        },
        // Without --output: the benchmark's own scratch file (named by this process's id).
        overwrite: args.overwrite || args.output.is_none(),
        ..WriterOptions::default()
    };
    let r = throughput(&PerfOptions {
        messages: args.messages,
        path: path.clone(),
        queue: args.queue,
        writer,
    })?;
    println!(
        "recorder benchmark: {} messages of {} B (protobuf payload), {:?} chunks",
        r.messages, r.payload_bytes, args.compression
    );
    println!("  wall time          {:.3} s", r.seconds);
    println!("  sustained rate     {:.0} messages/s", r.messages_per_s);
    println!(
        "  CPU per message    {:.0} ns (process user+sys, {:.2} cores busy)",
        r.cpu_ns_per_message, r.cpu_utilisation
    );
    println!("  RSS start          {} KiB", r.rss_start_kib);
    println!("  RSS after 10 %     {} KiB", r.rss_warm_kib);
    println!(
        "  RSS end            {} KiB (peak {} KiB)",
        r.rss_end_kib, r.rss_peak_kib
    );
    println!(
        "  RSS growth         {} KiB from start, {} KiB after warm-up",
        r.rss_end_kib.saturating_sub(r.rss_start_kib),
        r.rss_end_kib.saturating_sub(r.rss_warm_kib)
    );
    println!(
        "  file               {} bytes ({:.1} B/message)",
        r.file_bytes,
        r.file_bytes as f64 / r.messages.max(1) as f64
    );
    println!("  dropped            {}", r.dropped);
    if args.output.is_none() {
        let _ = std::fs::remove_file(&path);
    }
    Ok(())
}
