//! Why a session could not run.

use leg_drivers::cia402::State;

use crate::devices;
use crate::experiment::preflight;

/// Errors of a session that prevent it from running (faults during the run are not errors: they
/// end the experiment and are reported in [`SessionReport`]). Each failure after the recording was
/// started is recorded in it too, with the drive's state after its safe stop where it was enabled.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The experiment breaks the rig's limits on the model: refused before any torque.
    #[error("{0} (nothing was sent to the drive)")]
    Refused(preflight::PreflightError),
    /// The output exists (or its `.tmp`): refused before any device was opened.
    #[error("{0} (no device was opened)")]
    Output(leg_recorder::OutputError),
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
    /// The drive reports its velocity in another unit than the rig's `[drive]` section says: the
    /// drive was not enabled.
    #[error("drive profile: {0} (the drive was not enabled)")]
    DriveProfile(String),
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
