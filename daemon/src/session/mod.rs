//! One experiment session end to end: pre-flight refusal, devices up, drive enabled, the control
//! thread at 1 kHz, the recorder, and an orderly end whatever happens.
//!
//! Threads: the caller's (which waits), the **control thread** (`leg-control`: SCHED_FIFO and
//! `mlockall` when permitted, absolute-deadline sleeps, no allocation or blocking), the **logger**
//! (`leg-logger`, woken after each cycle: live state and events over iceoryx2; cycle records, TPDO
//! sets and board samples → recorder messages), the **recorder** (`leg-recorder`: MCAP writer), and
//! the tokio runtime's workers (CAN and serial I/O, the drive bridge, fault injection, signals).
//! Hand-offs: lock-free cells for the latest device data, bounded lock-free queues for records.
//!
//! However the experiment ends (finished, fault, stop request, signal) the same path follows: torque
//! zero and quick stop from the control thread in the faulting cycle, then the drive's safe stop by
//! SDO (quick stop, disable voltage), the fault and the drive's final state recorded, the recording
//! finished and renamed into place. A session that cannot reach the experiment (a thread that does
//! not start, the board link taken, the drive not enabled or not primed, the logger gone) and one
//! whose thread panics take the same clean-up: the safe stop once enabling the drive was attempted,
//! the failure recorded, the recording finished.
//!
//! Files: this one holds the options, the report, the errors and [`run_session`]; `phases.rs` the
//! session's phases (pre-flight, devices, recording, threads, enable and prime, hand-over, finish);
//! `guard.rs` the guard that owns what the phases set up and takes it down in one order on every
//! exit path (its `Drop` covers early returns and panics); `control_thread.rs` the control thread;
//! `records.rs` the session description and sensor samples for the recording.

mod control_thread;
mod guard;
pub mod inject;
mod phases;
mod records;
pub mod sink;

use std::path::PathBuf;
use std::sync::Arc;

use leg_drivers::cia402::State;
use leg_estimator::RigConfig;

use crate::control::cycle::{Outcome, StopFlag};
use crate::devices::{self, DeviceOptions};
use crate::experiment::ExperimentSpec;
use crate::experiment::preflight;
use crate::live::LiveConfig;
use inject::Injection;
use phases::Session;
use sink::SinkCounters;

/// Errors of a session that prevent it from running (faults during the run are not errors: they
/// end the experiment and are reported in [`SessionReport`]). Each failure after the recording was
/// started is recorded in it too, with the drive's state after its safe stop where it was enabled.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The experiment breaks the rig's limits on the model: refused before any torque.
    #[error("{0} (nothing was sent to the drive)")]
    Refused(preflight::PreflightError),
    /// The devices could not be brought up.
    #[error(transparent)]
    Devices(#[from] devices::DeviceError),
    /// The recording could not be created or finished.
    #[error("recording: {0}")]
    Recorder(leg_recorder::RecorderError),
    /// The recording could not be finished: something still held it.
    #[error("recorder still shared")]
    RecorderShared,
    /// A session thread could not be started.
    #[error("starting the {thread} thread: {cause}")]
    Spawn {
        /// Which thread (`logger`, `control`).
        thread: &'static str,
        /// Why (part of the message).
        cause: std::io::Error,
    },
    /// The sensor board's real-time reader was already taken: nothing was enabled.
    #[error("sensor-board link already in use")]
    BoardLinkInUse,
    /// Enabling the drive failed; it got the safe stop. (The message is the one the drive's other
    /// bring-up errors have.)
    #[error("drive start-up: {cause}")]
    DriveNotEnabled {
        /// Why (part of the message).
        cause: leg_drivers::cia402::drive::DriveError,
        /// The drive's state after the safe stop (`None`: unreadable).
        state: Option<State>,
    },
    /// The first drive feedback or board sample did not come within 2 s of enabling the drive; it
    /// got the safe stop.
    #[error("no {what} within 2 s of enabling the drive; drive left in {state:?}")]
    NotPrimed {
        /// What did not come.
        what: &'static str,
        /// The drive's state after the safe stop (`None`: unreadable).
        state: Option<State>,
    },
    /// The logger thread ended before the experiment; the drive got the safe stop.
    #[error("the logger thread ended before the experiment; drive left in {state:?}")]
    LoggerEnded {
        /// The drive's state after the safe stop (`None`: unreadable).
        state: Option<State>,
    },
    /// The control thread panicked (the drive got the safe stop, the recording was finished).
    #[error("the control thread panicked")]
    ControlThreadPanicked,
    /// The logger thread panicked (the drive got the safe stop, the recording was finished).
    #[error("the logger thread panicked")]
    LoggerThreadPanicked,
}

impl From<preflight::PreflightError> for SessionError {
    fn from(e: preflight::PreflightError) -> Self {
        Self::Refused(e)
    }
}

impl From<leg_recorder::RecorderError> for SessionError {
    fn from(e: leg_recorder::RecorderError) -> Self {
        Self::Recorder(e)
    }
}

/// Everything a session needs.
#[derive(Debug, Clone)]
pub struct SessionOptions {
    /// The rig.
    pub rig: RigConfig,
    /// The rig file's text, stored in the recording (the embedded default when `None`).
    pub rig_text: Option<String>,
    /// The experiment.
    pub spec: ExperimentSpec,
    /// The experiment file's text, stored in the recording.
    pub spec_text: String,
    /// Devices to use.
    pub devices: DeviceOptions,
    /// Output MCAP path.
    pub output: PathBuf,
    /// Live state over iceoryx2 (None: off).
    pub live: Option<LiveConfig>,
    /// Faults to inject (tests, demonstrations).
    pub injections: Vec<Injection>,
    /// Override of the stall limit [ms].
    pub stall_limit_ms: Option<u32>,
    /// SCHED_FIFO priority to ask for on the control thread.
    pub rt_priority: i32,
    /// CPU wake-up latency limit [µs] held for the session (on its CPUs when it is pinned, else on
    /// every CPU; see [`crate::rt::cpu_latency`]); `None`: none asked for.
    pub cpu_latency_us: Option<u32>,
    /// The online estimator of q1 run in the cycle (None: off).
    pub estimator: Option<EstimatorOptions>,
}

/// The online estimator the control thread runs.
#[derive(Debug, Clone)]
pub struct EstimatorOptions {
    /// UKF or EKF.
    pub kind: leg_estimator::online::FilterKind,
    /// Sensors it uses.
    pub sensors: leg_estimator::online::SensorSet,
    /// Identified parameters (`leg identify --json`); the rig's nominal values when `None` or
    /// unusable (with a warning, recorded in the session).
    pub params: Option<PathBuf>,
}

/// Shared with the caller while a session runs: stop it, watch its progress.
#[derive(Debug, Default, Clone)]
pub struct SessionControl {
    /// Stop request (signals, `leg stop`).
    pub stop: Arc<StopFlag>,
    /// Progress counters.
    pub counters: Arc<SinkCounters>,
}

/// How a session went.
#[derive(Debug, Clone)]
pub struct SessionReport {
    /// The recording.
    pub output: PathBuf,
    /// Experiment name.
    pub experiment: String,
    /// Devices used.
    pub devices: String,
    /// The control loop's outcome (cycles, fault, timing).
    pub outcome: Outcome,
    /// Records the control thread could not hand to the logger.
    pub dropped_cycle_records: u64,
    /// Messages dropped by the recorder.
    pub recorder_dropped: u64,
    /// Messages in the recording.
    pub messages: u64,
    /// Sensor-board samples recorded.
    pub sensor_samples: u64,
    /// Sensor-board decoder: frames with a bad CRC or framing.
    pub sensor_errors: u64,
    /// CAN frames sent by the control thread.
    pub frames_sent: u64,
    /// Drive feedback sets (TPDO1 + TPDO2) received and recorded.
    pub drive_feedback_messages: u64,
    /// The drive's CiA 402 state after the safe stop (None: unreadable).
    pub drive_state: Option<State>,
    /// The simulated drive's account, if simulated.
    pub sim_drive: Option<devices::sim::SimDriveReport>,
    /// SCHED_FIFO / mlockall / CPU-latency warnings.
    pub rt_warnings: Vec<String>,
    /// The CPU wake-up latency limit held during the session [µs] (None: none asked for, or not
    /// permitted).
    pub cpu_latency_us: Option<u32>,
    /// The CPUs that limit was held on; `None`: every CPU (or no limit held).
    pub cpu_latency_cpus: Option<Vec<usize>>,
    /// The CPUs the session's threads could run on (`--cpu`).
    pub cpus: Vec<usize>,
    /// Wall time of the control loop [s].
    pub wall_s: f64,
    /// Cost of the online filter's steps on the control thread (None: no filter ran).
    pub filter_cost: Option<crate::rt::timing::DurationHistogram>,
}

impl SessionReport {
    /// A short multi-line summary.
    pub fn summary(&self) -> String {
        use std::fmt::Write;
        let o = &self.outcome;
        let mut s = String::new();
        let _ = writeln!(s, "recording: {}", self.output.display());
        let end = match &o.fault {
            None => "finished".to_string(),
            Some(f) => format!("ended by fault: {f}"),
        };
        let _ = writeln!(
            s,
            "experiment {:?}: {} cycles in {:.1} s, {end}",
            self.experiment, o.cycles, self.wall_s
        );
        let _ = writeln!(
            s,
            "timing: lateness p50 {:.0} µs, p99 {:.0} µs, max {:.1} ms; work p99.9 {:.0} µs; {} late cycles, {} grid points skipped",
            o.stats.lateness.quantile_ns(0.5) as f64 * 1e-3,
            o.stats.lateness.quantile_ns(0.99) as f64 * 1e-3,
            o.stats.lateness.max_ns() as f64 * 1e-6,
            o.stats.work.quantile_ns(0.999) as f64 * 1e-3,
            o.stats.late_cycles,
            o.stats.skipped_cycles
        );
        let _ = writeln!(
            s,
            "recorded {} messages ({} sensor samples, {} bad sensor frames); dropped: {} cycle records, {} messages",
            self.messages,
            self.sensor_samples,
            self.sensor_errors,
            self.dropped_cycle_records,
            self.recorder_dropped
        );
        let _ = write!(
            s,
            "drive after stop: {}",
            self.drive_state
                .map_or("unknown (statusword unreadable)".to_string(), |st| format!(
                    "\"{st}\""
                ))
        );
        s
    }
}

/// Run one session on the runtime `rt` (call from a thread that is not a runtime worker).
///
/// The session's phases in order; whatever they set up is taken down by one guard on every exit
/// path, the normal end included (see the module docs).
pub fn run_session(
    o: &SessionOptions,
    rt: &tokio::runtime::Handle,
    ctl: &SessionControl,
) -> Result<SessionReport, SessionError> {
    // This thread orchestrates the motor (enable, hand-over, safe stop): it must not wait behind
    // ordinary processes either, so it runs at SCHED_FIFO below the I/O threads when permitted.
    // Back to the caller's policy when the session ends; helper threads are spawned at the default
    // policy (they would inherit this one).
    let _restore = crate::rt::sched::SchedGuard::save();
    let _ = crate::rt::sched::try_fifo((o.rt_priority - 30).max(1));
    phases::pre_flight(o)?;
    let mut session = Session::open_devices(o, rt, ctl)?;
    session.start_recording()?;
    session.start_threads()?;
    let primed = session.enable_and_prime()?;
    let stopped = session.hand_over(primed);
    session.finish(stopped)
}
