//! `leg`: the bench's command-line tool.

use std::process::ExitCode;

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
    /// Identify β1…β9 from a session and validate the models against the Hall benchmark.
    Identify(cli::identify::IdentifyArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match dispatch(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // `{:#}` prints the whole context chain on one line, without a backtrace.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn dispatch(cli: &Cli) -> Result<()> {
    match &cli.command {
        Command::Sim(a) => cli::sim::run(a),
        Command::Identify(a) => cli::identify::run(a),
    }
}
