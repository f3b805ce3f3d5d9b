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
    #[command(flatten)]
    verbosity: leg_daemon::logging::Verbosity,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the simulated bench with a knee excitation and write the session.
    Sim(cli::sim::SimArgs),
    /// Check an experiment against the rig's limits, or design a Fourier excitation.
    Excite(cli::excite::ExciteArgs),
    /// Identify β1…β9 from a session and validate the models against the Hall benchmark.
    Identify(leg_analysis::identify::IdentifyArgs),
    /// Search a session for physical effects the model lacks, add them, and show the gap shrink
    /// (the rig's `[effects]` are ignored).
    Discrepancy(leg_analysis::discrepancy::DiscrepancyArgs),
    /// Run the online filters (UKF, EKF) over a session and score q1, q̇1 against the Hall benchmark.
    Estimate(leg_analysis::estimate::EstimateArgs),
    /// Import an interchange CSV into a session recording (MCAP).
    Import(cli::import::ImportArgs),
    /// Export a session recording (MCAP) as an interchange CSV.
    Export(cli::export::ExportArgs),
    /// Show a session's channels, counts, rates, duration, gaps and metadata.
    Inspect(cli::inspect::InspectArgs),
    /// Restore a truncated recording (crashed writer) into a valid MCAP file.
    Recover(cli::recover::RecoverArgs),
    /// Benchmark the recorder: sustained messages/s, CPU per message, RSS growth.
    #[command(alias = "bench-recorder")]
    PerfRecorder(cli::perf_recorder::PerfRecorderArgs),
    /// Show the daemon's live state (read-only) in the terminal.
    Watch(cli::watch::WatchArgs),
    /// Benchmark the daemon's cycle against a bare loop on the simulated bench (timing, CPU, RSS, bus load).
    #[command(alias = "bench-daemon")]
    PerfDaemon(cli::perf_daemon::PerfDaemonArgs),
    /// Benchmark live state: publish cost and publish→subscriber latency.
    #[command(alias = "bench-live")]
    PerfLive(cli::perf_live::PerfLiveArgs),
    /// Run an experiment: through the daemon, or with `--sim` on the simulated bench in this process.
    Run(cli::run::RunArgs),
    /// Known-truth studies: `identify` (Monte Carlo, every method) and `walker` (Table 3.3).
    Study(leg_analysis::study::StudyArgs),
    /// Stop the experiment the daemon is running (torque zero, quick stop, recording finalized).
    Stop(cli::run::ClientArgs),
    /// Show what the daemon is doing.
    Status(cli::run::ClientArgs),
    /// Commission and check a CiA 402 drive over CAN (`leg drive check`).
    Drive(cli::drive::DriveArgs),
    /// Commission and check the sensor board (`leg board check`).
    Board(cli::board::BoardArgs),
    /// Publish deterministic demo live state and events (for tests and client development).
    #[command(hide = true)]
    LiveDemo(cli::live_demo::LiveDemoArgs),
}

fn main() -> ExitCode {
    // A file-size limit must fail the recording's writes, not kill the process (see there).
    leg_daemon::rt::sched::ignore_file_size_signal();
    let mut cli = Cli::parse();
    leg_daemon::logging::init(
        tracing_subscriber::filter::LevelFilter::WARN,
        &cli.verbosity,
    );
    if let Command::Run(a) = &mut cli.command {
        a.quiet = cli.verbosity.quiet > 0;
    }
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
        Command::Excite(a) => cli::excite::run(a),
        Command::Identify(a) => leg_analysis::identify::run(a),
        Command::Discrepancy(a) => leg_analysis::discrepancy::run(a),
        Command::Estimate(a) => leg_analysis::estimate::run(a),
        Command::Import(a) => cli::import::run(a),
        Command::Export(a) => cli::export::run(a),
        Command::Inspect(a) => cli::inspect::run(a),
        Command::Recover(a) => cli::recover::run(a),
        Command::PerfRecorder(a) => cli::perf_recorder::run(a),
        Command::Watch(a) => cli::watch::run(a),
        Command::PerfLive(a) => cli::perf_live::run(a),
        Command::PerfDaemon(a) => cli::perf_daemon::run(a),
        Command::LiveDemo(a) => cli::live_demo::run(a),
        Command::Drive(a) => cli::drive::run(a),
        Command::Board(a) => cli::board::run(a),
        Command::Run(a) => cli::run::run(a),
        Command::Study(a) => leg_analysis::study::run(a),
        Command::Stop(a) => cli::run::stop(a),
        Command::Status(a) => cli::run::status(a),
    }
}
