//! `leg recover`: restore a truncated recording (crashed writer) into a valid MCAP file.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

/// Arguments of `leg recover`.
#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// Damaged recording (typically `NAME.mcap.tmp` left by a crash).
    pub input: PathBuf,
    /// Output file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output file; without it an existing one is refused before the input is
    /// read.
    #[arg(long)]
    pub overwrite: bool,
}

/// Run `leg recover`.
pub fn run(args: &RecoverArgs) -> Result<()> {
    let r = leg_recorder::recover::recover(&args.input, &args.output, args.overwrite)?;
    eprintln!(
        "recovered {} messages on {} channels, {} metadata records, {} attachments into {}",
        r.messages,
        r.channels,
        r.metadata,
        r.attachments,
        r.output.display()
    );
    match &r.damage {
        Some(d) => eprintln!("input was damaged: {d}"),
        None => eprintln!("input was complete"),
    }
    Ok(())
}
