//! Fault injection into a session on the simulated bench (for the fault tests and demonstrations):
//! `KIND@SECONDS[:ARG]`, e.g. `board-close@2`, `board-garbage@2`, `heartbeat-stop@2`,
//! `emcy@2:0x2310`, `stall@2:50` (a 50 ms stall of the control thread), `record-error@2` (every
//! write of the recording's file fails from then on with EIO).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use leg_recorder::writer::WriteErrorSwitch;

use crate::devices::{BoardLine, SimBench};
use crate::rt::clock::now_ns;

/// What to inject.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InjectionKind {
    /// Close the simulated board's serial line.
    BoardClose,
    /// Replace the simulated board's frames by line noise.
    BoardGarbage,
    /// Stop the simulated drive's heartbeat.
    HeartbeatStop,
    /// The simulated drive signals an error (EMCY with this code, Fault state).
    Emcy {
        /// CiA 301 error code.
        code: u16,
    },
    /// The control thread stalls this long once.
    Stall {
        /// Stall [ms].
        ms: u64,
    },
    /// Every later write of the recording's file fails (an I/O error, not a full disk).
    RecordError,
}

/// One injection at an experiment time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Injection {
    /// Experiment time [s].
    pub at_s: f64,
    /// What.
    pub kind: InjectionKind,
}

impl std::str::FromStr for Injection {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |why: &str| {
            format!(
                "fault injection {s:?}: {why} (expected KIND@SECONDS[:ARG], KIND one of board-close, board-garbage, heartbeat-stop, emcy, stall, record-error)"
            )
        };
        let (kind, rest) = s.split_once('@').ok_or_else(|| bad("missing @"))?;
        let (at, arg) = match rest.split_once(':') {
            Some((a, b)) => (a, Some(b)),
            None => (rest, None),
        };
        let at_s: f64 = at.parse().map_err(|_| bad("time is not a number"))?;
        if !(at_s.is_finite() && at_s >= 0.0) {
            return Err(bad("time must be ≥ 0"));
        }
        let kind = match kind {
            "board-close" => InjectionKind::BoardClose,
            "board-garbage" => InjectionKind::BoardGarbage,
            "heartbeat-stop" => InjectionKind::HeartbeatStop,
            "emcy" => {
                let a = arg.unwrap_or("0x2310");
                let code = u16::from_str_radix(a.trim_start_matches("0x"), 16)
                    .map_err(|_| bad("EMCY code must be hexadecimal"))?;
                InjectionKind::Emcy { code }
            }
            "stall" => InjectionKind::Stall {
                ms: arg
                    .unwrap_or("50")
                    .parse()
                    .map_err(|_| bad("stall must be whole milliseconds"))?,
            },
            "record-error" => InjectionKind::RecordError,
            _ => return Err(bad("unknown kind")),
        };
        Ok(Self { at_s, kind })
    }
}

/// Start the task that performs the device and recording injections (stalls are done by the
/// control thread) once the experiment, started at `start_ns` (0 until it starts), reaches their
/// time. `record_error` trips the recording's write errors.
pub fn spawn(
    rt: &tokio::runtime::Handle,
    injections: &[Injection],
    sim: Option<&SimBench>,
    record_error: Option<WriteErrorSwitch>,
    start_ns: Arc<AtomicU64>,
) -> Option<tokio::task::JoinHandle<()>> {
    let list: Vec<Injection> = injections
        .iter()
        .copied()
        .filter(|i| !matches!(i.kind, InjectionKind::Stall { .. }))
        .collect();
    if list.is_empty() {
        return None;
    }
    let Some(sim) = sim else {
        tracing::warn!("fault injection needs the simulated bench; ignored");
        return None;
    };
    let board = sim.board.as_ref().map(|b| b.control.clone());
    let drive = sim.drive.as_ref().map(|d| d.handle.plant());
    // Run where the simulated devices' I/O lives.
    let rt = sim.handle().unwrap_or_else(|| rt.clone());
    Some(rt.spawn(async move {
        let mut list = list;
        list.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        for i in list {
            loop {
                let s = start_ns.load(Ordering::Acquire);
                if s != 0 && now_ns() >= s + (i.at_s * 1e9) as u64 {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
            tracing::info!("injecting {:?} at t = {} s", i.kind, i.at_s);
            match i.kind {
                InjectionKind::BoardClose => {
                    if let Some(b) = &board {
                        b.set(BoardLine::Closed);
                    }
                }
                InjectionKind::BoardGarbage => {
                    if let Some(b) = &board {
                        b.set(BoardLine::Garbage);
                    }
                }
                InjectionKind::HeartbeatStop => {
                    if let Some(d) = &drive {
                        d.stop_heartbeat();
                    }
                }
                InjectionKind::Emcy { code } => {
                    if let Some(d) = &drive
                        && let Err(e) = d.inject_fault(code).await
                    {
                        tracing::warn!("EMCY injection failed: {e}");
                    }
                }
                InjectionKind::RecordError => {
                    if let Some(w) = &record_error {
                        w.trip();
                    }
                }
                InjectionKind::Stall { .. } => {}
            }
        }
    }))
}
