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
//! Files: this one holds [`run_session`]; `options.rs`, `report.rs` and `error.rs` what goes in and
//! comes out; `phases.rs` the
//! session's phases (pre-flight, devices, recording, threads, enable and prime, hand-over, finish);
//! `guard.rs` the guard that owns what the phases set up and takes it down in one order on every
//! exit path (its `Drop` covers early returns and panics); `control_thread.rs` the control thread;
//! `records.rs` the session description and sensor samples for the recording.

mod control_thread;
mod error;
mod guard;
pub mod inject;
mod options;
mod phases;
mod records;
mod report;
pub mod sink;

pub use error::SessionError;
pub use options::{EstimatorOptions, SessionControl, SessionOptions};
pub use report::{SessionReport, recover_command};

use phases::Session;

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
    phases::pre_flight(o, ctl)?;
    let mut session = Session::open_devices(o, rt, ctl)?;
    session.start_recording()?;
    session.start_threads()?;
    let primed = session.enable_and_prime()?;
    let stopped = session.hand_over(primed);
    session.finish(stopped)
}
