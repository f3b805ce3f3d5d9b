//! `legd`: the bench daemon. Runs experiments on request (`leg run`, `leg stop`, `leg status` over a
//! same-user Unix socket), one at a time, each through the session code of `leg_daemon::session`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use leg_daemon::cli::run::DeviceArgs;

/// The leg bench daemon.
#[derive(Debug, Parser)]
#[command(name = "legd", version, about)]
struct Args {
    /// Command socket (default: $LEG_SOCKET, $XDG_RUNTIME_DIR/leg/legd.sock or /tmp/leg-UID/legd.sock).
    #[arg(long)]
    socket: Option<PathBuf>,
    /// Directory legd writes recordings in, and only in: a client names a file or a relative path
    /// below it (absolute paths, `..`, symbolic links out of it and existing files are refused).
    #[arg(long, default_value = "sessions")]
    output_dir: PathBuf,
    /// Devices and session options.
    #[command(flatten)]
    devices: DeviceArgs,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let a = Args::parse();
    match leg_daemon::cli::run::daemon(&a.devices, a.socket, a.output_dir) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("legd: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
