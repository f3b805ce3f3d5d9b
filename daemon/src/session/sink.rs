//! Where the control cycle's records go. [`RtSink`] (on the control thread) runs the online
//! estimator, pushes each cycle by value into a bounded lock-free queue and wakes the logger; the
//! logger thread ([`spawn_logger`]) publishes the live state and events over iceoryx2 and turns the
//! records (and the drive's and the sensor board's streams) into recorder messages.
//!
//! Nothing on the control thread allocates or waits: a full queue drops the record and counts it,
//! and the wake-up is a futex call only when the logger sleeps. Publishing lives on the logger
//! because iceoryx2 (0.10) allocates a small shared-state object for every sample it loans.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TrySendError};
use leg_drivers::sensor_board::link::{LinkStats, ReceivedSample, SensorBoardLink};
use leg_recorder::Recorder;
use leg_recorder::record::Record;
use leg_recorder::recorder::WriterHealth;
use leg_recorder::schema::pb;

use crate::control::cycle::{CycleRecord, CycleSink, Phase};
use crate::control::links::DriveFeedback;
use crate::live::{EventKind, EventPublisher, LiveConfig, LiveEvent, LivePublisher, LiveState};
use crate::rt::timing::DurationHistogram;
use crate::safety::{FaultCause, Verdict};

/// A message from the control thread to the logger.
#[derive(Debug, Clone, Copy)]
pub enum RtMsg {
    /// One cycle, its online estimate and the fault bits latched so far.
    Cycle {
        /// The cycle.
        rec: CycleRecord,
        /// The online estimate of this cycle, if the estimator runs.
        est: Option<leg_estimator::online::Estimate>,
        /// Fault bits latched up to this cycle (see [`fault`](crate::live::fault)).
        fault_flags: u32,
    },
    /// The fault that ended the experiment (sent once, after the cycle's record).
    Fault {
        /// The faulting cycle.
        rec: CycleRecord,
        /// Why.
        cause: FaultCause,
        /// Fault bits including this one.
        fault_flags: u32,
    },
}

/// Counters shared between the control thread, the logger and the session.
#[derive(Debug, Default)]
pub struct SinkCounters {
    /// Cycles handed to the sink.
    pub cycles: AtomicU64,
    /// Records dropped because the logger queue was full.
    pub dropped: AtomicU64,
    /// Live-state publish failures.
    pub live_failures: AtomicU64,
    /// Experiment time of the latest cycle [µs] (progress).
    pub t_us: AtomicU64,
    /// Pre-flight progress [‰] while the experiment is checked on the model, before any device is
    /// opened (1000 once it is done).
    pub preflight_permille: AtomicU64,
}

/// The control thread's sink.
pub struct RtSink {
    tx: Sender<RtMsg>,
    /// The fault that ends the experiment goes here, so that a full cycle queue cannot lose it.
    fault_tx: Sender<RtMsg>,
    logger: Thread,
    counters: Arc<SinkCounters>,
    fault_flags: u32,
    filter: Option<OnlineFilter>,
    last_imu_seq: Option<u32>,
    filter_cost: DurationHistogram,
    /// The recording's writer, whose failure the cycle turns into a fault.
    recording: Option<Arc<WriterHealth>>,
}

/// The online estimator of q1 run on the control thread, and what it is fed.
///
/// Each cycle it gets the measured knee torque (shunt) as input and the optical q2 plus the IMU
/// (only when the board delivered a new sample) as measurements; its estimate goes to the live
/// state (next to the Hall benchmark) and to `/estimate/live` in the recording. It costs a few µs
/// per cycle (measured by `leg perf-daemon`).
pub use leg_estimator::online::OnlineFilter;

impl RtSink {
    /// A sink sending cycles to `tx` and the fault to `fault_tx`, waking `logger` (the thread of
    /// [`spawn_logger`]) after each push.
    pub fn new(
        tx: Sender<RtMsg>,
        fault_tx: Sender<RtMsg>,
        logger: Thread,
        counters: Arc<SinkCounters>,
    ) -> Self {
        Self {
            tx,
            fault_tx,
            logger,
            counters,
            fault_flags: 0,
            filter: None,
            last_imu_seq: None,
            filter_cost: DurationHistogram::default(),
            recording: None,
        }
    }

    /// Report the failure of the recording behind `health` to the cycle
    /// ([`CycleSink::recording_failed`]).
    pub fn with_recording(mut self, health: Option<Arc<WriterHealth>>) -> Self {
        self.recording = health;
        self
    }

    /// Run `filter` every cycle.
    pub fn with_filter(mut self, filter: Option<OnlineFilter>) -> Self {
        self.filter = filter;
        self
    }

    /// Cost of the online filter's steps.
    pub fn filter_cost(&self) -> &DurationHistogram {
        &self.filter_cost
    }

    fn estimate(&mut self, rec: &CycleRecord) -> Option<leg_estimator::online::Estimate> {
        let f = self.filter.as_mut()?;
        let s = rec.sensor?;
        let fresh = self.last_imu_seq != Some(s.seq);
        self.last_imu_seq = Some(s.seq);
        let meas = leg_estimator::online::Measurement {
            q2_opt: rec.drive.q2_rad.is_finite().then_some(rec.drive.q2_rad),
            accel: fresh.then_some([s.accel_m_s2[0], s.accel_m_s2[1]]),
            gyro_z: fresh.then_some(s.gyro_rad_s[2]),
        };
        let t0 = crate::rt::clock::now_ns();
        let e = f.step(s.tau2_nm, &meas);
        self.filter_cost
            .record(crate::rt::clock::now_ns().saturating_sub(t0));
        Some(e)
    }

    fn push(&self, m: RtMsg) {
        let queue = match m {
            RtMsg::Fault { .. } => &self.fault_tx,
            RtMsg::Cycle { .. } => &self.tx,
        };
        match queue.try_send(m) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
        // An atomic swap; a futex wake only if the logger is parked.
        self.logger.unpark();
    }
}

/// The live state of one cycle.
fn live_state(
    rec: &CycleRecord,
    fault_flags: u32,
    est: Option<&leg_estimator::online::Estimate>,
) -> LiveState {
    let mut s = LiveState {
        time_ns: rec.wake_ns,
        cycle: rec.cycle,
        q2_optical: rec.drive.q2_rad,
        knee_torque_commanded: rec.commanded_nm,
        phase: rec.phase as u32,
        fault_flags,
        ..LiveState::default()
    };
    if let Some(x) = rec.sensor {
        s.q1_hall = x.q1_hall_rad;
        s.q2_hall = x.q2_hall_rad;
        s.accel = x.accel_m_s2;
        s.gyro = x.gyro_rad_s;
        s.motor_current = x.current_a;
        s.knee_torque_measured = x.tau2_nm;
    }
    if let Verdict::Torque { clamped: true, .. } = rec.verdict {
        s.fault_flags |= crate::live::fault::TORQUE_LIMIT;
    }
    if let Some(e) = est {
        s.estimate_q1 = e.q[0];
        s.estimate_q2 = e.q[1];
        s.estimate_dq1 = e.qd[0];
        s.estimate_dq2 = e.qd[1];
        s.estimate_valid = 1;
    }
    s
}

impl CycleSink for RtSink {
    fn cycle(&mut self, rec: &CycleRecord) {
        let est = self.estimate(rec);
        self.push(RtMsg::Cycle {
            rec: *rec,
            est,
            fault_flags: self.fault_flags,
        });
        self.counters.cycles.fetch_add(1, Ordering::Relaxed);
        self.counters
            .t_us
            .store((rec.t_s * 1e6) as u64, Ordering::Relaxed);
    }

    fn fault(&mut self, rec: &CycleRecord, cause: &FaultCause) {
        self.fault_flags |= cause.flag();
        self.push(RtMsg::Fault {
            rec: *rec,
            cause: *cause,
            fault_flags: self.fault_flags,
        });
    }

    fn recording_failed(&self) -> bool {
        // The writer thread's flag: one atomic load, set the moment a write fails.
        self.recording.as_ref().is_some_and(|h| h.failed())
    }
}

/// What the logger needs to convert cycle records to messages.
#[derive(Debug, Clone, Copy)]
pub struct LoggerSettings {
    /// Nominal period [ns].
    pub period_ns: u64,
    /// Name of the online estimator (`ukf`, `ekf`) recorded with its estimates.
    pub estimator: &'static str,
    /// Knee torque of 1000 ‰ [N·m] (rated motor torque × gear ratio).
    pub rated_knee_nm: f64,
}

/// What the logger counted.
#[derive(Debug, Clone, Default)]
pub struct LoggerReport {
    /// Drive-feedback messages written (every TPDO set the bridge decoded).
    pub drive_messages: u64,
    /// Late cycles (lateness ≥ one period) seen.
    pub late_cycles: u64,
    /// Sensor-board samples written (every sample decoded, not only those the cycle used).
    pub sensor_samples: u64,
    /// The sensor-board link's counters at the end (`None` if the experiment never started).
    pub board_stats: Option<LinkStats>,
}

/// Sensor-board samples for the recording, drained by the logger at every wake-up.
pub struct BoardTap {
    /// The link, whose queue holds every decoded sample.
    pub link: SensorBoardLink,
    /// Turns a sample into its recorder message.
    pub convert: Box<dyn Fn(&ReceivedSample) -> Record + Send>,
}

impl BoardTap {
    /// Record every sample queued; returns how many.
    fn drain(&mut self, recorder: &Recorder) -> u64 {
        let mut n = 0;
        while let Some(x) = self.link.try_recv() {
            recorder.try_record((self.convert)(&x));
            n += 1;
        }
        n
    }
}

/// What the logger is handed when the experiment starts.
pub struct LoggerStart {
    /// The control thread's cycles.
    pub rx: Receiver<RtMsg>,
    /// The control thread's fault message (a queue of its own, so it is never dropped).
    pub fault_rx: Receiver<RtMsg>,
    /// Every TPDO set the drive bridge decoded, numbered by SYNC.
    pub drive_rx: Receiver<(u64, DriveFeedback)>,
    /// The sensor board's samples.
    pub board: BoardTap,
    /// Where the records go.
    pub recorder: Arc<Recorder>,
    /// Time [ns] and text (the experiment's name) of the "experiment started" event.
    pub started: (u64, String),
}

/// The running logger thread.
pub struct Logger {
    handle: JoinHandle<LoggerReport>,
    start: std::sync::mpsc::Sender<LoggerStart>,
}

impl Logger {
    /// The thread to wake ([`RtSink::new`]).
    pub fn thread(&self) -> Thread {
        self.handle.thread().clone()
    }

    /// Hand over the streams: the logger starts recording and publishing. Returns `false` if the
    /// logger has already ended.
    pub fn start(&self, s: LoggerStart) -> bool {
        self.start.send(s).is_ok()
    }

    /// Wait for the logger to end (once the control thread and the drive bridge have closed their
    /// queues; without [`start`](Self::start) as soon as this is called).
    pub fn join(self) -> std::thread::Result<LoggerReport> {
        let Self { handle, start } = self;
        drop(start);
        handle.thread().unpark();
        handle.join()
    }
}

/// The `drive_emcy` event recording an EMCY `code` from the drive, `when` saying where it was seen.
pub fn emcy_event(host_time_ns: u64, t_s: f64, code: u16, when: &str) -> leg_recorder::Record {
    leg_recorder::convert::event(
        host_time_ns,
        t_s,
        "drive_emcy",
        &format!("EMCY {code:#06x} from the drive ({when})"),
    )
}

/// Start the logger thread; returns once its live-state and event publishers exist (creating them
/// may take a while, so it is done before the drive is enabled).
///
/// The logger runs at SCHED_FIFO `priority` when given and permitted (below the I/O threads, so
/// live state is published promptly without delaying the data the cycle needs), otherwise as an
/// ordinary thread. It sleeps until the control thread wakes it after a cycle (or 50 ms), then
/// drains everything queued: drive feedback, the cycles (publishing each live state), the
/// sensor-board samples.
pub fn spawn_logger(
    live: Option<LiveConfig>,
    s: LoggerSettings,
    counters: Arc<SinkCounters>,
    priority: Option<i32>,
) -> std::io::Result<Logger> {
    let (start_tx, start_rx) = std::sync::mpsc::channel::<LoggerStart>();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
    let handle = std::thread::Builder::new()
        .name("leg-logger".into())
        .spawn(move || {
            let fifo = priority.is_some_and(crate::rt::sched::try_fifo);
            if !fifo {
                // An ordinary thread, whatever the priority of the session thread that spawned it.
                crate::rt::sched::set_normal_policy();
            }
            let mut out = Publishing::open(live.as_ref(), counters);
            let _ = ready_tx.send(());
            let mut rep = LoggerReport::default();
            let Ok(start) = start_rx.recv() else {
                return rep;
            };
            let LoggerStart {
                rx,
                fault_rx,
                drive_rx,
                mut board,
                recorder,
                started,
            } = start;
            out.started(started.0, &started.1);
            let mut conv = Converter::new(s);
            loop {
                let mut busy = false;
                let drive_open = drain(&drive_rx, |(n, d)| {
                    busy = true;
                    rep.drive_messages += 1;
                    recorder.try_record(conv.drive(n, &d));
                });
                // The cycles first, then the fault (which the control thread sends after the
                // faulting cycle's record).
                let mut handle = |m: RtMsg| {
                    busy = true;
                    out.message(&m);
                    for r in conv.records(&m) {
                        recorder.try_record(r);
                    }
                };
                let cycles_open = drain(&rx, &mut handle);
                let fault_open = drain(&fault_rx, &mut handle);
                let samples = board.drain(&recorder);
                rep.sensor_samples += samples;
                if !cycles_open && !fault_open && !drive_open {
                    break;
                }
                if !busy && samples == 0 {
                    std::thread::park_timeout(Duration::from_millis(50));
                }
            }
            rep.sensor_samples += board.drain(&recorder);
            rep.late_cycles = conv.late_cycles;
            rep.board_stats = Some(board.link.stats());
            rep
        })?;
    // The logger's set-up is creating two iceoryx2 ports; a missing answer is not fatal (the
    // session goes on, and the join reports a dead logger).
    let _ = ready_rx.recv_timeout(Duration::from_secs(10));
    Ok(Logger {
        handle,
        start: start_tx,
    })
}

/// Hand every message queued in `q` to `f`; returns whether the queue is still open.
fn drain<T>(q: &Receiver<T>, mut f: impl FnMut(T)) -> bool {
    loop {
        match q.try_recv() {
            Ok(m) => f(m),
            Err(crossbeam_channel::TryRecvError::Empty) => return true,
            Err(crossbeam_channel::TryRecvError::Disconnected) => return false,
        }
    }
}

/// The logger's iceoryx2 side: the live state of every cycle and the experiment's events.
struct Publishing {
    live: Option<LivePublisher>,
    events: Option<EventPublisher>,
    counters: Arc<SinkCounters>,
    phase: Phase,
}

impl Publishing {
    /// Create the publishers (a failure turns that service off, with a warning).
    fn open(config: Option<&LiveConfig>, counters: Arc<SinkCounters>) -> Self {
        let (live, events) = match config {
            Some(c) => (
                LivePublisher::new(c)
                    .map_err(|e| tracing::warn!("live state off: {e}"))
                    .ok(),
                EventPublisher::new(c)
                    .map_err(|e| tracing::warn!("live events off: {e}"))
                    .ok(),
            ),
            None => (None, None),
        };
        Self {
            live,
            events,
            counters,
            phase: Phase::Preparing,
        }
    }

    fn emit(&self, e: LiveEvent) {
        if let Some(ev) = &self.events {
            let _ = ev.emit(e);
        }
    }

    fn publish(&mut self, st: &LiveState) {
        if let Some(p) = &mut self.live
            && p.publish(st).is_err()
        {
            self.counters.live_failures.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The "experiment started" event.
    fn started(&self, time_ns: u64, name: &str) {
        self.emit(LiveEvent::new(
            EventKind::ExperimentStarted,
            time_ns,
            0,
            Phase::Preparing as u32,
            0,
            name,
        ));
    }

    /// A cycle: its live state, and an event when the phase changed. The fault: its event and the
    /// final live state with the fault bits.
    fn message(&mut self, m: &RtMsg) {
        match *m {
            RtMsg::Cycle {
                rec,
                est,
                fault_flags,
            } => {
                self.publish(&live_state(&rec, fault_flags, est.as_ref()));
                if rec.phase == self.phase {
                    return;
                }
                self.phase = rec.phase;
                let kind = match rec.phase {
                    // An aborted experiment is announced by its fault event.
                    Phase::Aborted => return,
                    Phase::Finished => EventKind::ExperimentFinished,
                    _ => EventKind::PhaseChanged,
                };
                let text = format!("{} at t = {:.3} s", rec.phase.name(), rec.t_s);
                self.emit(LiveEvent::new(
                    kind,
                    rec.wake_ns,
                    rec.cycle,
                    rec.phase as u32,
                    fault_flags,
                    &text,
                ));
            }
            RtMsg::Fault {
                rec,
                cause,
                fault_flags,
            } => {
                self.emit(LiveEvent::new(
                    EventKind::Fault,
                    rec.wake_ns,
                    rec.cycle,
                    rec.phase as u32,
                    fault_flags,
                    &cause.to_string(),
                ));
                self.publish(&live_state(&rec, fault_flags, None));
            }
        }
    }
}

/// Turns control-thread messages into recorder messages.
struct Converter {
    s: LoggerSettings,
    /// The phase of the latest cycle (a change is recorded as a `phase` event).
    phase: Phase,
    prev_wake: Option<u64>,
    t_s: f64,
    late_cycles: u64,
}

impl Converter {
    fn new(s: LoggerSettings) -> Self {
        Self {
            s,
            phase: Phase::Preparing,
            prev_wake: None,
            t_s: 0.0,
            late_cycles: 0,
        }
    }

    fn drive(&self, n: u64, d: &DriveFeedback) -> Record {
        Record::Drive(pb::DriveFeedback {
            seq: n,
            host_time_ns: d.rx_ns,
            device_time_s: self.t_s,
            raw_valid: true,
            position_counts: i64::from(d.position_counts),
            velocity_counts_s: d.velocity_raw,
            torque_actual_permille: i32::from(d.torque_permille),
            statusword: u32::from(d.statusword),
            q2_opt_rad: d.q2_rad,
            qd2_opt_rad_s: d.qd2_rad_s,
            torque_actual_nm: d.torque_actual_nm,
            negative_zero_mask: 0,
        })
    }

    /// The records of a message from the control thread.
    fn records(&mut self, m: &RtMsg) -> Vec<Record> {
        match m {
            RtMsg::Cycle { rec, est, .. } => self.cycle(rec, est.as_ref()).collect(),
            RtMsg::Fault { rec, cause, .. } => vec![self.fault(rec, cause)],
        }
    }

    /// The cycle's records: a `phase` event when the phase changed (not for an abort, which its
    /// fault records), an EMCY event if it took one, the torque command, the loop timing and the
    /// online estimate.
    fn cycle(
        &mut self,
        c: &CycleRecord,
        est: Option<&leg_estimator::online::Estimate>,
    ) -> impl Iterator<Item = Record> {
        let s = self.s;
        self.t_s = c.t_s;
        let phase = (c.phase != self.phase && c.phase != Phase::Aborted).then(|| {
            leg_recorder::convert::event(
                c.wake_ns,
                c.t_s,
                "phase",
                &format!("{} at t = {:.3} s", c.phase.name(), c.t_s),
            )
        });
        self.phase = c.phase;
        // Every EMCY the cycle took from the drive, whatever the fault it caused (a stall is
        // reported first when both come together).
        let emcy = c
            .drive
            .emcy_code
            .map(|code| emcy_event(c.wake_ns, c.t_s, code, &format!("cycle {}", c.cycle)));
        if c.lateness_ns >= s.period_ns {
            self.late_cycles += 1;
        }
        let permille = (c.commanded_nm / s.rated_knee_nm * 1000.0)
            .round()
            .clamp(-32767.0, 32767.0) as i32;
        let torque = Record::Torque(pb::TorqueCommand {
            seq: c.cycle,
            host_time_ns: c.wake_ns + c.work_ns,
            device_time_s: c.t_s,
            raw_valid: true,
            target_torque_permille: permille,
            tau2_cmd_nm: c.commanded_nm,
            limited: c.commanded_nm != c.requested_nm,
        });
        let period = self
            .prev_wake
            .map_or(s.period_ns, |p| c.wake_ns.saturating_sub(p));
        self.prev_wake = Some(c.wake_ns);
        let timing = Record::Timing(pb::LoopTiming {
            seq: c.cycle,
            host_time_ns: c.wake_ns,
            period_ns: period,
            nominal_period_ns: s.period_ns,
            compute_ns: c.work_ns,
            overruns: self.late_cycles,
        });
        let estimate = est.map(|e| {
            Record::Estimate(pb::LiveEstimate {
                seq: c.cycle,
                host_time_ns: c.wake_ns,
                estimator: s.estimator.to_string(),
                q1_rad: e.q[0],
                qd1_rad_s: e.qd[0],
                q2_rad: e.q[1],
                qd2_rad_s: e.qd[1],
                q1_std_rad: e.sigma_q1_rad,
            })
        });
        phase
            .into_iter()
            .chain(emcy)
            .chain([torque, timing])
            .chain(estimate)
    }

    fn fault(&self, c: &CycleRecord, cause: &FaultCause) -> Record {
        Record::Fault(pb::Fault {
            host_time_ns: c.wake_ns,
            source: "safety".into(),
            code: cause.flag(),
            severity: "fatal".into(),
            message: format!(
                "{}: {cause} (cycle {}, t = {:.3} s; torque {:.3} N·m sent, quick stop commanded)",
                cause.code(),
                c.cycle,
                c.t_s,
                c.commanded_nm
            ),
        })
    }
}
