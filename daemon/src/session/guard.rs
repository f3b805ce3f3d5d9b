//! The session's one clean-up path: [`SessionGuard`] owns everything a session sets up that must be
//! stopped, joined or finished — the drive, the drive bridge, the recording, the logger and control
//! threads, the fault injections — and stops it in one fixed order, whichever way the session ends:
//! the normal end ([`SessionGuard::stop`], then [`SessionGuard::end_recording`]), a failure that
//! is named ([`SessionGuard::fail`]), or an early return or a panic unwinding through the session
//! thread (its `Drop`).
//!
//! The order ([`SessionGuard::stop`]): the control thread told there is no go (if it never got one)
//! and joined; the drive's safe stop by SDO (once enabling it was attempted); an EMCY that came after
//! the last cycle recorded; the fault injections aborted; the drive bridge aborted and awaited (its
//! end closes the drive-record queue); the logger joined (it drains every stream and lets go of the
//! recorder). Then the end is recorded and the recording finished and renamed into place, and last
//! the simulated devices, if any, are dropped.

use std::sync::Arc;
use std::time::Instant;

use leg_drivers::canopen::master::Master;
use leg_drivers::cia402::State;
use leg_drivers::cia402::drive::{Drive, DriveError};
use leg_recorder::Recorder;
use leg_recorder::convert::event;
use leg_recorder::record::Record;
use leg_recorder::schema::pb;

use crate::devices::SimBench;
use crate::devices::rt_links::DriveCells;
use crate::rt::clock::now_ns;

use super::control_thread::{ControlEnd, ControlThread, Go};
use super::error::SessionError;
use super::sink::{self, Logger, LoggerReport};

/// A failure that ends a session early, as the guard records it and reports it.
pub(super) enum Failure {
    /// A thread could not be started.
    Spawn {
        /// Which (`logger`, `control`).
        thread: &'static str,
        /// Why.
        cause: std::io::Error,
    },
    /// The sensor board's real-time reader was already taken.
    BoardLinkInUse,
    /// Enabling the drive failed.
    EnableFailed(DriveError),
    /// No first data within 2 s of enabling the drive.
    NotPrimed {
        /// What was missing.
        what: &'static str,
    },
    /// The logger thread ended before the experiment could start.
    LoggerEnded,
    /// The control thread panicked (or ended without running the experiment).
    ControlThreadPanicked,
    /// The logger thread panicked.
    LoggerThreadPanicked,
}

impl Failure {
    /// The record that says what happened and the text of the `stop` event, given the drive's state
    /// after the safe stop.
    fn recorded(&self, state: Option<State>) -> (Record, String) {
        let fault_event = |what: String| (event(now_ns(), 0.0, "fault", &what), what);
        let fault_record = |source: &str, code: u32, message: String| {
            Record::Fault(pb::Fault {
                host_time_ns: now_ns(),
                source: source.into(),
                code,
                severity: "fatal".into(),
                message,
            })
        };
        match self {
            Self::Spawn { thread, cause } => {
                fault_event(format!("starting the {thread} thread: {cause}"))
            }
            Self::BoardLinkInUse => fault_event(SessionError::BoardLinkInUse.to_string()),
            Self::EnableFailed(e) => (
                fault_record(
                    "drive",
                    crate::live::fault::DRIVE_FAULT,
                    format!("enabling the drive failed: {e}; drive left in {state:?}"),
                ),
                "drive could not be enabled".into(),
            ),
            Self::NotPrimed { what } => {
                let what = SessionError::NotPrimed { what, state }.to_string();
                (
                    fault_record("session", crate::live::fault::OTHER, what.clone()),
                    what,
                )
            }
            Self::LoggerEnded => {
                let what = SessionError::LoggerEnded { state }.to_string();
                (
                    fault_record("session", crate::live::fault::OTHER, what.clone()),
                    what,
                )
            }
            Self::ControlThreadPanicked => fault_event("control thread panicked".into()),
            Self::LoggerThreadPanicked => fault_event("logger thread panicked".into()),
        }
    }

    /// Whether an error finishing the recording is reported instead of this failure (before the
    /// experiment) or only logged (a thread that could not start or panicked).
    fn finish_error_wins(&self) -> bool {
        matches!(
            self,
            Self::BoardLinkInUse
                | Self::EnableFailed(_)
                | Self::NotPrimed { .. }
                | Self::LoggerEnded
        )
    }

    /// The error the session returns.
    fn into_error(self, state: Option<State>) -> SessionError {
        match self {
            Self::Spawn { thread, cause } => SessionError::Spawn { thread, cause },
            Self::BoardLinkInUse => SessionError::BoardLinkInUse,
            Self::EnableFailed(cause) => SessionError::DriveNotEnabled { cause, state },
            Self::NotPrimed { what } => SessionError::NotPrimed { what, state },
            Self::LoggerEnded => SessionError::LoggerEnded { state },
            Self::ControlThreadPanicked => SessionError::ControlThreadPanicked,
            Self::LoggerThreadPanicked => SessionError::LoggerThreadPanicked,
        }
    }
}

/// The drive's safe stop by SDO was done.
#[derive(Debug, Clone, Copy)]
pub(super) struct SafeStop {
    /// The drive's state after it (`None`: the statusword was unreadable).
    pub state: Option<State>,
}

/// What [`SessionGuard::stop`] collected while stopping everything.
pub(super) struct Stopped {
    /// The control thread's end (`None`: there was none to join).
    pub control: Option<std::thread::Result<Option<ControlEnd>>>,
    /// The drive's safe stop (`None`: not needed, the drive was never enabled).
    pub safe_stop: Option<SafeStop>,
    /// Wall time from the go to the safe stop [s] (0 without a go).
    pub wall_s: f64,
    /// The logger's end (`None`: there was none to join).
    pub logger: Option<std::thread::Result<LoggerReport>>,
}

/// Owns what a session has set up so far and takes it down, in order, on every exit path (see the
/// module docs). Each part is taken as it is stopped, so stopping twice does nothing the second time
/// and `Drop` only handles what was not stopped yet.
pub(super) struct SessionGuard<'a> {
    rt: &'a tokio::runtime::Handle,
    /// The drive (started up; enabled once [`enabling`](Self::enabling) was called).
    pub drive: Drive,
    /// The drive link's CANopen master.
    pub master: Master,
    /// The drive's cells, shared with the bridge and the control thread.
    pub cells: Arc<DriveCells>,
    /// The simulated devices, if any (dropped after the recording is finished).
    pub sim: Option<SimBench>,
    /// Enabling the drive was attempted: it needs the safe stop.
    drive_enabled: bool,
    bridge: Option<tokio::task::JoinHandle<()>>,
    recorder: Option<Arc<Recorder>>,
    logger: Option<Logger>,
    control: Option<ControlThread>,
    inject: Option<tokio::task::JoinHandle<()>>,
    /// When the control thread got its go.
    went: Option<Instant>,
}

impl<'a> SessionGuard<'a> {
    /// Guard the opened devices and the running drive bridge.
    pub fn new(
        rt: &'a tokio::runtime::Handle,
        drive: Drive,
        master: Master,
        cells: Arc<DriveCells>,
        sim: Option<SimBench>,
        bridge: tokio::task::JoinHandle<()>,
    ) -> Self {
        Self {
            rt,
            drive,
            master,
            cells,
            sim,
            drive_enabled: false,
            bridge: Some(bridge),
            recorder: None,
            logger: None,
            control: None,
            inject: None,
            went: None,
        }
    }

    /// The runtime the session's I/O runs on.
    pub fn rt(&self) -> &'a tokio::runtime::Handle {
        self.rt
    }

    /// The recording, from here on finished on every exit path.
    pub fn set_recorder(&mut self, recorder: Recorder) {
        self.recorder = Some(Arc::new(recorder));
    }

    /// Queue `r` for the recording (nothing without one).
    pub fn record(&self, r: Record) {
        if let Some(rec) = &self.recorder {
            rec.try_record(r);
        }
    }

    /// A handle on the recording, for the logger.
    pub fn recorder(&self) -> Option<Arc<Recorder>> {
        self.recorder.clone()
    }

    /// Messages the recorder dropped so far.
    pub fn recorder_dropped(&self) -> u64 {
        self.recorder.as_ref().map_or(0, |r| r.dropped())
    }

    /// The logger thread, from here on joined on every exit path.
    pub fn set_logger(&mut self, logger: Logger) {
        self.logger = Some(logger);
    }

    /// The logger thread, if started.
    pub fn logger(&self) -> Option<&Logger> {
        self.logger.as_ref()
    }

    /// The control thread, from here on told and joined on every exit path.
    pub fn set_control(&mut self, control: ControlThread) {
        self.control = Some(control);
    }

    /// The drive is about to be enabled: from here on it gets the safe stop on every exit path.
    pub fn enabling(&mut self) {
        self.drive_enabled = true;
    }

    /// The fault-injection task, from here on aborted on every exit path.
    pub fn set_inject(&mut self, task: Option<tokio::task::JoinHandle<()>>) {
        self.inject = task;
    }

    /// Give the control thread its go (the experiment's wall time starts now). Returns `false` if
    /// there is no control thread.
    pub fn go(&mut self, go: Go) -> bool {
        let Some(control) = self.control.as_mut() else {
            return false;
        };
        self.went = Some(Instant::now());
        control.go(go);
        true
    }

    /// Stop everything that runs, in the order of the module docs; after a go, this waits for the
    /// experiment to end. Each part is stopped once.
    pub fn stop(&mut self) -> Stopped {
        // The control thread first: it holds the drive's cyclic link until it ends.
        let control = self.control.take().map(ControlThread::join);
        // Whatever happened: the drive's safe stop by SDO right away.
        let safe_stop = std::mem::take(&mut self.drive_enabled).then(|| SafeStop {
            state: self.rt.block_on(self.drive.safe_stop()),
        });
        let went = self.went.take();
        // An EMCY that arrived after the last cycle (e.g. behind the Fault statusword that ended it).
        if went.is_some()
            && let Some(code) = self.cells.take_emcy()
        {
            self.record(sink::emcy_event(
                now_ns(),
                0.0,
                code,
                "after the last cycle",
            ));
        }
        let wall_s = went.map_or(0.0, |t0| t0.elapsed().as_secs_f64());
        if let Some(t) = self.inject.take() {
            t.abort();
        }
        // The bridge's end closes the drive-record queue; the logger then drains what is left of
        // every stream and ends, releasing its handle on the recorder — also when the control
        // thread panicked, so that the recording can be finished either way.
        if let Some(bridge) = self.bridge.take() {
            bridge.abort();
            // Wait for the cancelled task to be dropped: with it go the master's hooks and the
            // sender of the drive-record queue.
            let _ = self.rt.block_on(bridge);
        }
        let logger = self.logger.take().map(Logger::join);
        Stopped {
            control,
            safe_stop,
            wall_s,
            logger,
        }
    }

    /// Record the `stop` event (`what`), finish the recording and rename it into place; returns its
    /// message count (0 when no recording was started). Call after [`stop`](Self::stop).
    pub fn end_recording(&mut self, what: &str) -> Result<u64, SessionError> {
        let Some(recorder) = self.recorder.take() else {
            return Ok(0);
        };
        recorder.try_record(event(now_ns(), 0.0, "stop", what));
        match Arc::try_unwrap(recorder) {
            Ok(r) => Ok(r.finish()?.messages),
            Err(_) => Err(SessionError::RecorderShared),
        }
    }

    /// End the session on `failure`: everything stopped, the failure and the drive's state recorded,
    /// the recording finished. Returns the error the session returns.
    pub fn fail(&mut self, failure: Failure) -> SessionError {
        let (state, finished) = self.close(|stop| failure.recorded(stop.and_then(|s| s.state)));
        let finish_error_wins = failure.finish_error_wins();
        let error = failure.into_error(state.and_then(|s| s.state));
        match finished {
            Err(e) if finish_error_wins => e,
            Err(e) => {
                tracing::error!("finishing the recording: {e}");
                error
            }
            Ok(_) => error,
        }
    }

    /// The clean-up of every early end: [`stop`](Self::stop), then the record `end` makes of the
    /// safe stop's result, then [`end_recording`](Self::end_recording) with its text.
    fn close(
        &mut self,
        end: impl FnOnce(Option<SafeStop>) -> (Record, String),
    ) -> (Option<SafeStop>, Result<u64, SessionError>) {
        let safe_stop = self.stop().safe_stop;
        let (record, what) = end(safe_stop);
        self.record(record);
        let finished = self.end_recording(&what);
        self.sim = None;
        (safe_stop, finished)
    }

    /// Nothing left to stop or finish.
    fn settled(&self) -> bool {
        !self.drive_enabled
            && self.control.is_none()
            && self.logger.is_none()
            && self.bridge.is_none()
            && self.inject.is_none()
            && self.recorder.is_none()
    }
}

impl Drop for SessionGuard<'_> {
    /// A session left without a named end (an error passed on by `?`, a panic): the same clean-up,
    /// the recording saying so.
    fn drop(&mut self) {
        if self.settled() {
            return;
        }
        let why = if std::thread::panicking() {
            "the session thread panicked"
        } else {
            "the session ended early"
        };
        tracing::warn!("{why}: stopping the session");
        let (_, finished) = self.close(|stop| {
            let what = match stop {
                Some(s) => format!("{why}; drive left in {:?}", s.state),
                None => why.to_string(),
            };
            (event(now_ns(), 0.0, "fault", &what), what)
        });
        if let Err(e) = finished {
            tracing::error!("finishing the recording: {e}");
        }
    }
}
