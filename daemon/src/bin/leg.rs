//! `leg`: the bench's command-line tool.

use anyhow::Result;
use clap::{Parser, Subcommand};
use leg_daemon::cli;

/// Tools for the underactuated leg test bench: simulate, record, identify, drive.
#[derive(Debug, Parser)]
#[command(name = "leg", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the simulated bench with a knee excitation and write the session.
    Sim(cli::sim::SimArgs),
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match &cli.command {
        Command::Sim(a) => cli::sim::run(a),
    }
}
