//! `legd`: the bench daemon. Runs experiments on request (`leg run`, `leg stop`, `leg status` over a
//! same-user Unix socket), one at a time, each through the session code of `leg_daemon::session`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use leg_daemon::cli::run::DeviceArgs;
use leg_daemon::server::ClientLimits;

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
    /// Longest request line a client may send [KiB].
    #[arg(long, default_value_t = 1024)]
    max_request_kib: usize,
    /// Seconds a client may stay silent before its next request; then legd closes the connection.
    #[arg(long, default_value_t = 60.0)]
    client_idle_s: f64,
    /// Clients served at once.
    #[arg(long, default_value_t = 16)]
    max_clients: usize,
    /// Devices and session options.
    #[command(flatten)]
    devices: DeviceArgs,
    #[command(flatten)]
    verbosity: leg_daemon::logging::Verbosity,
}

fn main() -> ExitCode {
    // A file-size limit must fail the recording's writes, not kill the process (see there).
    leg_daemon::rt::sched::ignore_file_size_signal();
    let a = Args::parse();
    leg_daemon::logging::init(tracing_subscriber::filter::LevelFilter::INFO, &a.verbosity);
    let limits = ClientLimits {
        max_request_bytes: a.max_request_kib.saturating_mul(1024),
        idle_timeout: match Duration::try_from_secs_f64(a.client_idle_s) {
            Ok(d) if !d.is_zero() => d,
            _ => {
                eprintln!(
                    "legd: error: --client-idle-s must be a positive number of seconds, got {}",
                    a.client_idle_s
                );
                return ExitCode::FAILURE;
            }
        },
        max_clients: a.max_clients.max(1),
    };
    match leg_daemon::cli::run::daemon(&a.devices, a.socket, a.output_dir, limits) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("legd: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
