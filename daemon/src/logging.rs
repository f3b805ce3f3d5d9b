//! Log set-up shared by `leg` and `legd`: how much is shown (`-q` / `-v`, or `RUST_LOG`) and how.
//!
//! `leg` shows warnings and errors by default, `legd` information too. Each `-v` shows one level
//! more (info, debug, trace), each `-q` one level less (`leg -q`: errors only; `-qq`: nothing).
//! `RUST_LOG`, when set, overrides both (the `tracing-subscriber` filter syntax, e.g.
//! `RUST_LOG=leg_daemon::session=debug`). Colour codes are written only when stderr is a terminal
//! and `NO_COLOR` is unset, so that logs redirected to files or the journal stay plain text.

use std::io::IsTerminal;

use tracing_subscriber::EnvFilter;
use tracing_subscriber::filter::LevelFilter;

/// `-q` / `-v`, counted; flatten into a command's arguments.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct Verbosity {
    /// Fewer messages: once, errors only (and no progress bar); twice, none.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub quiet: u8,
    /// More messages: info, then debug, then trace.
    #[arg(short, long, action = clap::ArgAction::Count, global = true, conflicts_with = "quiet")]
    pub verbose: u8,
}

/// The levels from least to most shown.
const LEVELS: [LevelFilter; 6] = [
    LevelFilter::OFF,
    LevelFilter::ERROR,
    LevelFilter::WARN,
    LevelFilter::INFO,
    LevelFilter::DEBUG,
    LevelFilter::TRACE,
];

impl Verbosity {
    /// The level shown, starting from `default` and moved by the counts.
    pub fn level(&self, default: LevelFilter) -> LevelFilter {
        let base = LEVELS.iter().position(|l| *l == default).unwrap_or(2) as i32;
        let at = (base + i32::from(self.verbose) - i32::from(self.quiet)).clamp(0, 5);
        LEVELS[at as usize]
    }
}

/// Whether to colour what goes to stderr: a terminal, and `NO_COLOR` unset.
pub fn stderr_wants_colour() -> bool {
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none()
}

/// Where the Foxglove SDK reports a viewer's connection ending without a close handshake (a
/// viewer closed, a laptop gone to sleep), at ERROR: routine for the live view, so shown only from
/// DEBUG on.
const VIEWER_DISCONNECTS: &str = "foxglove::websocket::connected_client::poller";

/// The filter at `default` moved by `v` (without `RUST_LOG`).
pub fn filter(default: LevelFilter, v: &Verbosity) -> EnvFilter {
    let level = v.level(default);
    let f = EnvFilter::default().add_directive(level.into());
    if level < LevelFilter::DEBUG {
        match format!("{VIEWER_DISCONNECTS}=off").parse() {
            Ok(d) => f.add_directive(d),
            Err(_) => f,
        }
    } else {
        f
    }
}

/// Install the process's log subscriber (stderr), at `default` moved by `v`, unless `RUST_LOG`
/// says otherwise.
pub fn init(default: LevelFilter, v: &Verbosity) {
    let filter = match std::env::var("RUST_LOG") {
        Ok(spec) if !spec.trim().is_empty() => EnvFilter::new(spec),
        _ => filter(default, v),
    };
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(stderr_wants_colour())
        .with_writer(std::io::stderr)
        .init();
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(quiet: u8, verbose: u8) -> Verbosity {
        Verbosity { quiet, verbose }
    }

    #[test]
    fn viewer_disconnects_are_quiet_below_debug() {
        let info = filter(LevelFilter::INFO, &v(0, 0)).to_string();
        assert!(
            info.contains(&format!("{VIEWER_DISCONNECTS}=off")),
            "{info}"
        );
        let debug = filter(LevelFilter::INFO, &v(0, 1)).to_string();
        assert!(!debug.contains(VIEWER_DISCONNECTS), "{debug}");
    }

    #[test]
    fn each_flag_moves_one_level_and_stops_at_the_ends() {
        let warn = LevelFilter::WARN;
        assert_eq!(v(0, 0).level(warn), LevelFilter::WARN);
        assert_eq!(v(1, 0).level(warn), LevelFilter::ERROR);
        assert_eq!(v(2, 0).level(warn), LevelFilter::OFF);
        assert_eq!(v(9, 0).level(warn), LevelFilter::OFF);
        assert_eq!(v(0, 1).level(warn), LevelFilter::INFO);
        assert_eq!(v(0, 3).level(warn), LevelFilter::TRACE);
        assert_eq!(v(0, 9).level(warn), LevelFilter::TRACE);
        assert_eq!(v(1, 0).level(LevelFilter::INFO), LevelFilter::WARN);
    }
}
