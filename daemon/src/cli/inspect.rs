//! `leg inspect`: channels, counts, rates, duration, gaps and metadata of a session.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use leg_recorder::Session;

/// Arguments of `leg inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// Session file (MCAP).
    pub session: PathBuf,
}

/// Run `leg inspect`.
pub fn run(args: &InspectArgs) -> Result<()> {
    let session = Session::load(&args.session)?;
    print!("{}", leg_recorder::inspect::report(&session));
    Ok(())
}
