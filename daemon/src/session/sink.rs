//! Where the control cycle's records go: [`RtSink`] (on the control thread) publishes live state and
//! events over iceoryx2 and pushes each [`CycleRecord`] by value into a bounded lock-free queue; the
//! logger thread ([`spawn_logger`]) turns them into recorder messages. Nothing on the control thread
//! allocates or waits: a full queue drops the record and counts it.

use std::fmt::Write as _;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, TrySendError};
use leg_recorder::Recorder;
use leg_recorder::record::Record;
use leg_recorder::schema::pb;

use crate::control::cycle::{CycleRecord, CycleSink, Phase};
use crate::control::links::DriveFeedback;
use crate::live::{EventKind, EventPublisher, LiveEvent, LivePublisher, LiveState};
use crate::rt::timing::DurationHistogram;
use crate::safety::{FaultCause, Verdict};

/// A message from the control thread to the logger.
#[derive(Debug, Clone, Copy)]
pub enum RtMsg {
    /// One cycle.
    Cycle(CycleRecord),
    /// The online estimate of a cycle (cycle index, host time [ns], estimate).
    Estimate(u64, u64, leg_estimator::online::Estimate),
    /// The fault that ended the experiment (sent once, after the cycle's record).
    Fault(CycleRecord, FaultCause),
}

/// Counters shared between the control thread and the session.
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
}

/// A fixed-capacity text buffer for event texts (no allocation).
struct FixedText {
    buf: [u8; crate::live::EVENT_TEXT_LEN],
    len: usize,
}

impl FixedText {
    fn new() -> Self {
        Self {
            buf: [0; crate::live::EVENT_TEXT_LEN],
            len: 0,
        }
    }

    fn as_str(&self) -> &str {
        std::str::from_utf8(&self.buf[..self.len]).unwrap_or("")
    }
}

impl std::fmt::Write for FixedText {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        for c in s.chars() {
            let mut b = [0u8; 4];
            let e = c.encode_utf8(&mut b);
            if self.len + e.len() > self.buf.len() {
                return Ok(()); // truncate silently
            }
            self.buf[self.len..self.len + e.len()].copy_from_slice(e.as_bytes());
            self.len += e.len();
        }
        Ok(())
    }
}

/// The control thread's sink.
pub struct RtSink {
    tx: Sender<RtMsg>,
    live: Option<LivePublisher>,
    events: Option<EventPublisher>,
    counters: Arc<SinkCounters>,
    phase: Phase,
    fault_flags: u32,
    filter: Option<OnlineFilter>,
    last_imu_seq: Option<u32>,
    filter_cost: DurationHistogram,
}

/// The online estimator of q1 run on the control thread, and what it is fed.
///
/// Each cycle it gets the measured knee torque (shunt) as input and the optical q2 plus the IMU
/// (only when the board delivered a new sample) as measurements; its estimate goes to the live
/// state (next to the Hall benchmark) and to `/estimate/live` in the recording. It costs a few µs
/// per cycle (measured by `leg bench-daemon`).
pub use leg_estimator::online::OnlineFilter;

impl RtSink {
    /// A sink sending to `tx`, publishing on `live`/`events` if given (create them on the control
    /// thread: they are not `Send`).
    pub fn new(
        tx: Sender<RtMsg>,
        live: Option<LivePublisher>,
        events: Option<EventPublisher>,
        counters: Arc<SinkCounters>,
    ) -> Self {
        Self {
            tx,
            live,
            events,
            counters,
            phase: Phase::Preparing,
            fault_flags: 0,
            filter: None,
            last_imu_seq: None,
            filter_cost: DurationHistogram::default(),
        }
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
        match self.tx.try_send(m) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn emit(&self, kind: EventKind, rec: &CycleRecord, text: &str) {
        if let Some(ev) = &self.events {
            let e = LiveEvent::new(
                kind,
                rec.wake_ns,
                rec.cycle,
                rec.phase as u32,
                self.fault_flags,
                text,
            );
            let _ = ev.emit(e);
        }
    }

    /// Publish an event outside a cycle (start of the experiment).
    pub fn started(&self, cycle_time_ns: u64, text: &str) {
        if let Some(ev) = &self.events {
            let e = LiveEvent::new(
                EventKind::ExperimentStarted,
                cycle_time_ns,
                0,
                Phase::Preparing as u32,
                0,
                text,
            );
            let _ = ev.emit(e);
        }
    }
}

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
        if let Some(p) = &mut self.live
            && p.publish(&live_state(rec, self.fault_flags, est.as_ref()))
                .is_err()
        {
            self.counters.live_failures.fetch_add(1, Ordering::Relaxed);
        }
        self.push(RtMsg::Cycle(*rec));
        if let Some(e) = est {
            self.push(RtMsg::Estimate(rec.cycle, rec.wake_ns, e));
        }
        if rec.phase != self.phase {
            let mut t = FixedText::new();
            let _ = write!(t, "{} at t = {:.3} s", rec.phase.name(), rec.t_s);
            let kind = if rec.phase == Phase::Finished {
                EventKind::ExperimentFinished
            } else {
                EventKind::PhaseChanged
            };
            self.phase = rec.phase;
            if rec.phase != Phase::Aborted {
                self.emit(kind, rec, t.as_str());
            }
        }
        self.counters.cycles.fetch_add(1, Ordering::Relaxed);
        self.counters
            .t_us
            .store((rec.t_s * 1e6) as u64, Ordering::Relaxed);
    }

    fn fault(&mut self, rec: &CycleRecord, cause: &FaultCause) {
        self.fault_flags |= cause.flag();
        self.push(RtMsg::Fault(*rec, *cause));
        let mut t = FixedText::new();
        let _ = write!(t, "{cause}");
        self.emit(EventKind::Fault, rec, t.as_str());
        // Republish so a live reader sees the fault flags of the final state.
        if let Some(p) = &mut self.live {
            let _ = p.publish(&live_state(rec, self.fault_flags, None));
        }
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoggerReport {
    /// Drive-feedback messages written (every TPDO set the bridge decoded).
    pub drive_messages: u64,
    /// Late cycles (lateness ≥ one period) seen.
    pub late_cycles: u64,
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

/// Start the logger thread: converts control-thread messages into recorder messages.
pub fn spawn_logger(
    rx: Receiver<RtMsg>,
    drive_rx: Receiver<(u64, DriveFeedback)>,
    recorder: Arc<Recorder>,
    s: LoggerSettings,
) -> std::io::Result<JoinHandle<LoggerReport>> {
    std::thread::Builder::new()
        .name("leg-logger".into())
        .spawn(move || {
            // An ordinary thread, whatever the priority of the session thread that spawned it.
            crate::rt::sched::set_normal_policy();
            let mut rep = LoggerReport::default();
            let mut prev_wake = None::<u64>;
            let mut t_s = 0.0;
            let (mut rt_open, mut drive_open) = (true, true);
            // Poll in batches (every 5 ms) instead of blocking per message: the control thread's
            // try_send then never has a sleeping receiver to wake (no futex call in the cycle), and
            // this thread wakes 200 times a second instead of 2000.
            let mut batch: Vec<RtMsg> = Vec::with_capacity(256);
            while rt_open || drive_open {
                loop {
                    match drive_rx.try_recv() {
                        Ok((n, d)) => {
                            rep.drive_messages += 1;
                            recorder.try_record(Record::Drive(pb::DriveFeedback {
                                seq: n,
                                host_time_ns: d.rx_ns,
                                device_time_s: t_s,
                                raw_valid: true,
                                position_counts: i64::from(d.position_counts),
                                velocity_counts_s: d.velocity_raw,
                                torque_actual_permille: i32::from(d.torque_permille),
                                statusword: u32::from(d.statusword),
                                q2_opt_rad: d.q2_rad,
                                qd2_opt_rad_s: d.qd2_rad_s,
                                torque_actual_nm: d.torque_actual_nm,
                                negative_zero_mask: 0,
                            }));
                        }
                        Err(crossbeam_channel::TryRecvError::Empty) => break,
                        Err(crossbeam_channel::TryRecvError::Disconnected) => {
                            drive_open = false;
                            break;
                        }
                    }
                }
                batch.clear();
                loop {
                    match rx.try_recv() {
                        Ok(m) => batch.push(m),
                        Err(crossbeam_channel::TryRecvError::Empty) => break,
                        Err(crossbeam_channel::TryRecvError::Disconnected) => {
                            rt_open = false;
                            break;
                        }
                    }
                }
                if batch.is_empty() && (rt_open || drive_open) {
                    std::thread::sleep(std::time::Duration::from_millis(5));
                    continue;
                }
                for &m in &batch {
                match m {
                    RtMsg::Cycle(c) => {
                        t_s = c.t_s;
                        // Every EMCY the cycle took from the drive, whatever the fault it caused
                        // (a stall is reported first when both come together).
                        if let Some(code) = c.drive.emcy_code {
                            recorder.try_record(emcy_event(
                                c.wake_ns,
                                c.t_s,
                                code,
                                &format!("cycle {}", c.cycle),
                            ));
                        }
                        if c.lateness_ns >= s.period_ns {
                            rep.late_cycles += 1;
                        }
                        let permille = (c.commanded_nm / s.rated_knee_nm * 1000.0)
                            .round()
                            .clamp(-32767.0, 32767.0) as i32;
                        recorder.try_record(Record::Torque(pb::TorqueCommand {
                            seq: c.cycle,
                            host_time_ns: c.wake_ns + c.work_ns,
                            device_time_s: c.t_s,
                            raw_valid: true,
                            target_torque_permille: permille,
                            tau2_cmd_nm: c.commanded_nm,
                            limited: c.commanded_nm != c.requested_nm,
                        }));
                        let period = prev_wake.map_or(s.period_ns, |p| c.wake_ns.saturating_sub(p));
                        prev_wake = Some(c.wake_ns);
                        recorder.try_record(Record::Timing(pb::LoopTiming {
                            seq: c.cycle,
                            host_time_ns: c.wake_ns,
                            period_ns: period,
                            nominal_period_ns: s.period_ns,
                            compute_ns: c.work_ns,
                            overruns: rep.late_cycles,
                        }));
                    }
                    RtMsg::Estimate(cycle, host, e) => {
                        recorder.try_record(Record::Estimate(pb::LiveEstimate {
                            seq: cycle,
                            host_time_ns: host,
                            estimator: s.estimator.to_string(),
                            q1_rad: e.q[0],
                            qd1_rad_s: e.qd[0],
                            q2_rad: e.q[1],
                            qd2_rad_s: e.qd[1],
                            q1_std_rad: e.sigma_q1_rad,
                        }));
                    }
                    RtMsg::Fault(c, cause) => {
                        recorder.try_record(Record::Fault(pb::Fault {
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
                        }));
                    }
                }
                }
            }
            rep
        })
}
