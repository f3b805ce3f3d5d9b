//! The session's control thread (`leg-control`): spawned before the drive is enabled so that its
//! real-time set-up (SCHED_FIFO, `mlockall`) is done early, then parked until the session gives it
//! the go — or tells it there is none — and from the go on it runs the experiment at 1 kHz
//! ([`run_experiment`]) without allocating or blocking.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use crate::control::cycle::{CycleHook, LoopConfig, Outcome, StopFlag, run_experiment};
use crate::devices::rt_links::{RtDrive, RtSensor};
use crate::experiment::control::KneeController;
use crate::rt::clock::now_ns;
use crate::rt::sched::try_realtime;
use crate::rt::timing::DurationHistogram;
use crate::safety::{SafetyConfig, SafetyLayer};

use super::sink::{self, OnlineFilter, RtSink, SinkCounters};

/// What the control thread gets once the drive is enabled and primed.
pub(super) struct Go {
    /// The drive's real-time link.
    pub drive: RtDrive,
    /// The sensor board's real-time link.
    pub sensor: RtSensor,
    /// The cycle records, to the logger.
    pub tx: crossbeam_channel::Sender<sink::RtMsg>,
    /// The fault that ends the experiment, to the logger.
    pub fault_tx: crossbeam_channel::Sender<sink::RtMsg>,
    /// The logger thread, woken after each cycle.
    pub logger: std::thread::Thread,
    /// The online estimator, if it runs.
    pub filter: Option<OnlineFilter>,
    /// The recording's writer: its failure is a fault.
    pub recording: Option<Arc<leg_recorder::recorder::WriterHealth>>,
}

/// What the control thread hands back when the experiment is over.
pub(super) struct ControlEnd {
    /// The control loop's outcome.
    pub outcome: Outcome,
    /// CAN frames the thread sent.
    pub frames_sent: u64,
    /// Its real-time set-up's warnings.
    pub rt_warnings: Vec<String>,
    /// The online filter's cost, if one ran.
    pub filter_cost: Option<DurationHistogram>,
}

/// Everything the control thread needs besides its [`Go`].
pub(super) struct ControlSetup {
    /// The experiment's controller.
    pub controller: KneeController,
    /// Limits and watchdogs.
    pub safety: SafetyConfig,
    /// Progress counters shared with the caller.
    pub counters: Arc<SinkCounters>,
    /// The stop request.
    pub stop: Arc<StopFlag>,
    /// Experiment duration [s].
    pub duration_s: f64,
    /// SCHED_FIFO priority asked for.
    pub priority: i32,
    /// Cycle period [ns].
    pub period_ns: u64,
    /// Lock-step devices (no stream-skew compensation).
    pub lockstep: bool,
    /// An injected stall: (experiment time [s], length [ms]).
    pub stall: Option<(f64, u64)>,
    /// Set to the host time [ns] at which the experiment starts (read by the fault injections).
    pub start_ns: Arc<AtomicU64>,
}

/// The spawned control thread, waiting for its go.
pub(super) struct ControlThread {
    go: mpsc::Sender<Option<Go>>,
    handle: JoinHandle<Option<ControlEnd>>,
    went: bool,
}

impl ControlThread {
    /// Spawn the thread and wait (up to 10 s) until its real-time set-up is done.
    pub fn spawn(setup: ControlSetup) -> std::io::Result<Self> {
        let (ready_tx, ready_rx) = mpsc::channel::<()>();
        let (go_tx, go_rx) = mpsc::channel::<Option<Go>>();
        let ControlSetup {
            controller,
            safety: safety_cfg,
            counters,
            stop,
            duration_s: duration,
            priority: prio,
            period_ns,
            lockstep,
            stall,
            start_ns: thread_start,
        } = setup;
        let handle = std::thread::Builder::new()
            .name("leg-control".into())
            .spawn(move || {
                let setup = try_realtime(prio);
                for w in &setup.warnings {
                    tracing::warn!("control thread: {w}");
                }
                let _ = ready_tx.send(());
                let Ok(Some(go)) = go_rx.recv() else {
                    return None;
                };
                let Go {
                    drive: mut drive_link,
                    sensor: mut sensor_link,
                    tx,
                    fault_tx,
                    logger,
                    filter,
                    recording,
                } = go;
                let with_filter = filter.is_some();
                let mut sink = RtSink::new(tx, fault_tx, logger, counters)
                    .with_filter(filter)
                    .with_recording(recording);
                let mut safety = SafetyLayer::new(safety_cfg);
                let mut hook = StallHook {
                    at_cycle: stall.map(|(t, _)| (t * 1e9 / period_ns as f64).round() as u64),
                    stall: Duration::from_millis(stall.map_or(0, |(_, ms)| ms)),
                };
                thread_start.store(now_ns(), Ordering::Release);
                let out = run_experiment(
                    LoopConfig {
                        period_ns,
                        compensate_stream_skew: !lockstep,
                    },
                    duration,
                    &controller,
                    &mut safety,
                    &mut drive_link,
                    &mut sensor_link,
                    &mut sink,
                    &stop,
                    &mut hook,
                );
                let cost = with_filter.then(|| sink.filter_cost().clone());
                Some(ControlEnd {
                    outcome: out,
                    frames_sent: drive_link.frames_sent(),
                    rt_warnings: setup.warnings,
                    filter_cost: cost,
                })
            })?;
        let _ = ready_rx.recv_timeout(Duration::from_secs(10));
        Ok(Self {
            go: go_tx,
            handle,
            went: false,
        })
    }

    /// Give the go: the experiment starts.
    pub fn go(&mut self, go: Go) {
        self.went = true;
        let _ = self.go.send(Some(go));
    }

    /// Wait for the thread to end: at once if it never got its go (it is told there is none), at
    /// the experiment's end otherwise. `Ok(None)`: it ended without running the experiment.
    pub fn join(self) -> std::thread::Result<Option<ControlEnd>> {
        if !self.went {
            let _ = self.go.send(None);
        }
        self.handle.join()
    }
}

/// Test hook: an injected stall of the control thread.
struct StallHook {
    at_cycle: Option<u64>,
    stall: Duration,
}

impl CycleHook for StallHook {
    fn after_cycle(&mut self, cycle: u64) {
        // `>=`, not `==`: a host preemption may skip the target grid point itself.
        if self.at_cycle.is_some_and(|at| cycle >= at) {
            self.at_cycle = None;
            std::thread::sleep(self.stall);
        }
    }
}
