//! The control cycle's view of the real driver stack: [`RtDrive`] (a [`DriveLink`] over the CiA 402
//! [`CyclicHandle`]) and [`RtSensor`] (a [`SensorLink`] over the sensor-board link's lock-free latest
//! sample).
//!
//! Nothing here blocks or allocates per cycle. The I/O side ([`spawn_drive_bridge`], a tokio task)
//! decodes TPDOs, takes heartbeat times and listens for EMCY, and publishes the results into
//! triple buffers and atomics that the control thread only reads. Frames go out through the
//! master's lock-free send queue ([`Master::try_send_all`]: a full queue is an error, never a
//! wait).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::time::Instant;

use leg_drivers::can::CanFrame;
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::master::{Master, MasterEvent};
use leg_drivers::canopen::sync::SyncProducer;
use leg_drivers::cia402::drive::CyclicHandle;
use leg_drivers::cia402::{Command, State};
use leg_drivers::sensor_board::link::RtLatest;
use leg_estimator::sensors::calibration::Calibration;
use tokio::task::JoinHandle;

use crate::control::links::{DriveFeedback, DriveLink, LinkError, SensorLink, SensorReading};
use crate::rt::clock::now_ns;

/// Converts `Instant`s (what the drivers stamp) to CLOCK_MONOTONIC nanoseconds (what the cycle uses).
/// On Linux both are CLOCK_MONOTONIC, so one reference pair makes the mapping exact arithmetic.
#[derive(Debug, Clone, Copy)]
pub struct MonoClock {
    instant: Instant,
    ns: u64,
}

impl MonoClock {
    /// Take the reference pair now.
    pub fn new() -> Self {
        Self {
            instant: Instant::now(),
            ns: now_ns(),
        }
    }

    /// `t` in CLOCK_MONOTONIC nanoseconds.
    pub fn ns(&self, t: Instant) -> u64 {
        match t.checked_duration_since(self.instant) {
            Some(d) => self.ns + d.as_nanos() as u64,
            None => self
                .ns
                .saturating_sub(self.instant.duration_since(t).as_nanos() as u64),
        }
    }
}

impl Default for MonoClock {
    fn default() -> Self {
        Self::new()
    }
}

/// Wait-free hand-over of the latest drive feedback from the bridge task to the control thread.
pub type FeedbackInput = triple_buffer::Input<Option<DriveFeedback>>;
/// The control thread's side of [`FeedbackInput`].
pub type FeedbackOutput = triple_buffer::Output<Option<DriveFeedback>>;

/// A feedback hand-over pair.
pub fn feedback_channel() -> (FeedbackInput, FeedbackOutput) {
    triple_buffer::triple_buffer(&None)
}

/// What the drive bridge publishes for the control thread besides the feedback itself.
#[derive(Debug, Default)]
pub struct DriveCells {
    /// Feedback messages decoded so far.
    pub feedback_count: AtomicU64,
    /// Host time of the drive's last heartbeat [ns]; 0 before the first.
    pub last_heartbeat_ns: AtomicU64,
    /// Pending EMCY: `0x1_0000 | code`, or 0. Taken (swapped to 0) by the cycle.
    pub emcy: AtomicU32,
    /// The CAN link failed.
    pub link_down: AtomicBool,
    /// The last commanded knee torque, as f64 bits (read by a simulated plant that has no drive).
    pub commanded_bits: AtomicU64,
}

impl DriveCells {
    /// Take the pending EMCY code, if any (the cell is cleared).
    pub fn take_emcy(&self) -> Option<u16> {
        let e = self.emcy.swap(0, Ordering::AcqRel);
        (e != 0).then_some((e & 0xFFFF) as u16)
    }

    /// The last commanded torque [N·m].
    pub fn commanded_nm(&self) -> f64 {
        f64::from_bits(self.commanded_bits.load(Ordering::Relaxed))
    }
}

/// What the drive bridge needs to decode the feedback.
#[derive(Debug, Clone, Copy)]
pub struct BridgeConfig {
    /// The drive's node id.
    pub node: NodeId,
    /// COB-ID of the last TPDO sent per SYNC (the feedback is decoded when it arrives).
    pub tpdo_last_cob: u16,
    /// Optical encoder counts per knee radian.
    pub optical_counts_per_rad: f64,
    /// Knee rad/s per unit of velocity actual 0x606C (the rig's `[drive]` profile).
    pub knee_rad_s_per_velocity_unit: f64,
    /// The SYNC period [s]: TPDOs are sampled once per SYNC, so consecutive feedback sets are this
    /// far apart in the drive's time, whenever they arrive.
    pub sync_period_s: f64,
    /// The velocity check's tolerance: a fraction of the larger speed, and a floor [rad/s].
    pub velocity_tolerance: (f64, f64),
}

/// Feedback sets over which the knee speed is derived from the change of position (20 SYNC
/// periods: 20 ms at 1 kHz, long enough that one increment of the optical encoder is a small
/// fraction of any speed the check is meant for).
pub const VELOCITY_WINDOW: usize = 20;

/// Velocity actual (0x606C) against the change of position actual (0x6064) over the last
/// [`VELOCITY_WINDOW`] feedback sets: a fixed ring, no allocation.
#[derive(Debug, Clone)]
struct VelocityCheck {
    positions: [i32; VELOCITY_WINDOW + 1],
    speeds: [f64; VELOCITY_WINDOW + 1],
    sets: [u64; VELOCITY_WINDOW + 1],
    filled: usize,
    next: usize,
    mismatches: u32,
}

impl VelocityCheck {
    fn new() -> Self {
        Self {
            positions: [0; VELOCITY_WINDOW + 1],
            speeds: [0.0; VELOCITY_WINDOW + 1],
            sets: [0; VELOCITY_WINDOW + 1],
            filled: 0,
            next: 0,
            mismatches: 0,
        }
    }

    /// Add feedback set `n` (position counts, reported knee speed); returns the speed derived from
    /// the positions and the consecutive mismatches so far.
    fn push(
        &mut self,
        n: u64,
        position: i32,
        reported_rad_s: f64,
        cfg: &BridgeConfig,
    ) -> (f64, u32) {
        let len = VELOCITY_WINDOW + 1;
        self.positions[self.next] = position;
        self.speeds[self.next] = reported_rad_s;
        self.sets[self.next] = n;
        let newest = self.next;
        self.next = (self.next + 1) % len;
        self.filled = (self.filled + 1).min(len);
        if self.filled < len {
            return (f64::NAN, 0);
        }
        let oldest = self.next;
        let periods = self.sets[newest].saturating_sub(self.sets[oldest]) as f64;
        if periods <= 0.0 {
            return (f64::NAN, self.mismatches);
        }
        let counts = f64::from(self.positions[newest]) - f64::from(self.positions[oldest]);
        let derived = counts / cfg.optical_counts_per_rad / (periods * cfg.sync_period_s);
        // The drive's speeds over the same interval, averaged like the secant averages.
        let mut sum = 0.0;
        for (i, v) in self.speeds.iter().enumerate() {
            if i != oldest {
                sum += v;
            }
        }
        let reported = sum / VELOCITY_WINDOW as f64;
        let (fraction, floor) = cfg.velocity_tolerance;
        let allowed = (fraction * reported.abs().max(derived.abs())).max(floor);
        if (reported - derived).abs() > allowed {
            self.mismatches = self.mismatches.saturating_add(1);
        } else {
            self.mismatches = 0;
        }
        (derived, self.mismatches)
    }
}

/// Keep `cells` and `feedback` up to date from the master: TPDO feedback (decoded by a hook on the
/// master's receive task when the last TPDO of a SYNC arrives; with its index to `record`), the
/// heartbeat time (a second hook, at every heartbeat), and a task for EMCY / link events. Aborting
/// the returned task removes both hooks.
pub fn spawn_drive_bridge(
    master: Master,
    cyclic: CyclicHandle,
    cfg: BridgeConfig,
    cells: Arc<DriveCells>,
    mut feedback: FeedbackInput,
    record: Option<crossbeam_channel::Sender<(u64, DriveFeedback)>>,
    clock: MonoClock,
) -> JoinHandle<()> {
    let BridgeConfig {
        node,
        tpdo_last_cob,
        optical_counts_per_rad,
        knee_rad_s_per_velocity_unit,
        ..
    } = cfg;
    let mut velocity_check = VelocityCheck::new();
    // Feedback: decoded on the master's receive task when the last TPDO of a SYNC arrives (no task
    // of our own to wake per frame).
    {
        let cells = cells.clone();
        let cyclic = cyclic.clone();
        master.set_pdo_hook(Box::new(move |f| {
            if f.frame.id() != u32::from(tpdo_last_cob) {
                return;
            }
            let Some(fb) = cyclic.feedback() else {
                return;
            };
            let fault = matches!(fb.state, State::Fault | State::FaultReactionActive);
            let qd2_rad_s = f64::from(fb.velocity) * knee_rad_s_per_velocity_unit;
            let set = cells.feedback_count.load(Ordering::Acquire);
            let (qd2_from_position_rad_s, velocity_mismatch_sets) =
                velocity_check.push(set, fb.position_counts, qd2_rad_s, &cfg);
            let d = DriveFeedback {
                q2_rad: f64::from(fb.position_counts) / optical_counts_per_rad,
                qd2_rad_s,
                torque_actual_nm: fb.torque_nm,
                statusword: fb.statusword,
                fault,
                heartbeat_age_ns: 0,
                emcy_code: None,
                rx_ns: clock.ns(fb.tpdo1_at.max(fb.tpdo2_at)),
                position_counts: fb.position_counts,
                velocity_raw: fb.velocity,
                torque_permille: fb.torque_permille,
                qd2_from_position_rad_s,
                velocity_mismatch_sets,
            };
            feedback.write(Some(d));
            // The index of this TPDO set (one per SYNC): recorded with it, so a set lost on the
            // way to the recorder shows as a gap and lock-step pairing stays exact.
            let n = cells.feedback_count.fetch_add(1, Ordering::Release);
            if let Some(r) = &record {
                let _ = r.try_send((n, d));
            }
        }));
    }
    {
        // Each heartbeat's time goes to the cells as it arrives (no polling timer).
        let cells = cells.clone();
        master.set_heartbeat_hook(Box::new(move |n, at| {
            if n == node {
                cells
                    .last_heartbeat_ns
                    .store(clock.ns(at), Ordering::Release);
            }
        }));
    }
    // Made before the task, so the hooks (and the record channel) go even if the task is aborted
    // before it first runs.
    let clear = ClearHook(master.clone());
    tokio::spawn(async move {
        let mut events = master.subscribe();
        let _clear = clear;
        loop {
            tokio::select! {
                ev = events.recv() => match ev {
                    Ok(MasterEvent::Emergency { node: n, emcy, .. }) if n == node && !emcy.is_reset() => {
                        cells.emcy.store(0x1_0000 | u32::from(emcy.code), Ordering::Release);
                    }
                    Ok(MasterEvent::LinkDown(why)) => {
                        tracing::error!("CAN link down: {why}");
                        cells.link_down.store(true, Ordering::Release);
                    }
                    Ok(_) => {}
                    Err(tokio::sync::broadcast::error::RecvError::Lagged(n)) => {
                        tracing::warn!("drive bridge lagged {n} bus events");
                    }
                    Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
                },
            }
        }
    })
}

/// Removes the feedback and heartbeat hooks when the bridge task ends (aborted at the end of a
/// session), so the hook's record channel closes too.
struct ClearHook(Master);

impl Drop for ClearHook {
    fn drop(&mut self) {
        self.0.clear_pdo_hook();
        self.0.clear_heartbeat_hook();
    }
}

/// Wait for lock-step data until `ready()` or `until_ns`, in 50 µs sleeps that leave the core to the I/O
/// threads delivering the data (spinning at SCHED_FIFO priority would starve them on a 2-core
/// machine). Returns whether the data came.
fn wait_until(until_ns: u64, mut ready: impl FnMut() -> bool) -> bool {
    loop {
        if ready() {
            return true;
        }
        if now_ns() >= until_ns {
            return false;
        }
        crate::rt::clock::sleep_until_ns(now_ns() + 50_000);
    }
}

/// The knee drive for the control cycle.
pub struct RtDrive {
    master: Master,
    cyclic: CyclicHandle,
    cells: Arc<DriveCells>,
    feedback: FeedbackOutput,
    last_sync_ns: Arc<AtomicU64>,
    lockstep_wait_ns: u64,
    frames_sent: u64,
    expect_count: Option<u64>,
    lockstep_misses: u64,
    /// The last cycle's RPDO, sent just before the next SYNC.
    held_rpdo: Option<CanFrame>,
    /// A held RPDO could not be queued; reported by the next [`DriveLink::send_torque`].
    rpdo_lost: bool,
}

impl RtDrive {
    /// A drive link on `cyclic`. With `lockstep_wait_ns > 0` (the lock-step simulated bench), each
    /// SYNC waits up to that long for the feedback it triggers, so every cycle sees the plant state
    /// of its own SYNC. `last_sync_ns` is shared with [`RtSensor`] for the same purpose.
    pub fn new(
        master: Master,
        cyclic: CyclicHandle,
        cells: Arc<DriveCells>,
        feedback: FeedbackOutput,
        last_sync_ns: Arc<AtomicU64>,
        lockstep_wait_ns: u64,
    ) -> Self {
        Self {
            master,
            cyclic,
            cells,
            feedback,
            last_sync_ns,
            lockstep_wait_ns,
            frames_sent: 0,
            expect_count: None,
            lockstep_misses: 0,
            held_rpdo: None,
            rpdo_lost: false,
        }
    }

    /// CAN frames this link queued (SYNC, RPDO).
    pub fn frames_sent(&self) -> u64 {
        self.frames_sent
    }

    /// Lock-step cycles whose feedback did not arrive within the wait.
    pub fn lockstep_misses(&self) -> u64 {
        self.lockstep_misses
    }

    /// Queue the held RPDO, if any, then `next`, with one wake-up of the send task. Returns
    /// whether the held RPDO (if there was one) and `next` were queued.
    fn send_held_then(&mut self, next: CanFrame) -> (bool, bool) {
        let held = self.held_rpdo.take();
        let pair = [held.unwrap_or(next), next];
        let frames = if held.is_some() {
            &pair[..]
        } else {
            &pair[..1]
        };
        let queued = self.master.try_send_all(frames).unwrap_or(0);
        self.frames_sent += queued as u64;
        match held {
            Some(_) => (queued >= 1, queued >= 2),
            None => (true, queued >= 1),
        }
    }
}

impl DriveLink for RtDrive {
    fn sync(&mut self, now_ns_: u64) -> DriveFeedback {
        let before = self.cells.feedback_count.load(Ordering::Acquire);
        // The previous cycle's RPDO and this SYNC are queued back to back: the I/O task wakes once
        // and writes both at once, and the drive applies the RPDO at this SYNC as it would have
        // had it come a period earlier (synchronous RPDO, transmission type 1).
        let (held_queued, _) = self.send_held_then(SyncProducer::frame());
        if !held_queued {
            self.rpdo_lost = true;
        }
        let sent = now_ns();
        self.last_sync_ns.store(sent, Ordering::Release);
        if self.lockstep_wait_ns > 0 {
            // Exactly one TPDO set answers each SYNC: wait for the one of this SYNC.
            let want = self.expect_count.unwrap_or(before) + 1;
            let mut have = before;
            let cells = &self.cells;
            if !wait_until(sent + self.lockstep_wait_ns, || {
                have = cells.feedback_count.load(Ordering::Acquire);
                have >= want
            }) {
                self.lockstep_misses += 1;
            }
            self.expect_count = Some(have.max(want - 1));
        }
        let fb = *self.feedback.read();
        let mut fb = fb.unwrap_or(DriveFeedback {
            q2_rad: f64::NAN,
            qd2_rad_s: f64::NAN,
            ..DriveFeedback::default()
        });
        let hb = self.cells.last_heartbeat_ns.load(Ordering::Acquire);
        fb.heartbeat_age_ns = if hb == 0 {
            u64::MAX
        } else {
            now_ns_.saturating_sub(hb)
        };
        fb.emcy_code = self.cells.take_emcy();
        fb
    }

    fn send_torque(&mut self, nm: f64) -> Result<(), LinkError> {
        if self.cells.link_down.load(Ordering::Acquire) {
            return Err(LinkError::Unavailable("CAN link"));
        }
        if std::mem::take(&mut self.rpdo_lost) {
            return Err(LinkError::Unavailable("CAN transmit queue"));
        }
        self.cells
            .commanded_bits
            .store(nm.to_bits(), Ordering::Relaxed);
        let p = self
            .cyclic
            .scale()
            .knee_nm_to_permille(nm, self.cyclic.max_permille());
        let f = self
            .cyclic
            .rpdo_frame(Command::EnableOperation.controlword(), p)
            .map_err(|_| LinkError::Unavailable("RPDO mapping"))?;
        self.held_rpdo = Some(f);
        Ok(())
    }

    fn quick_stop(&mut self) -> Result<(), LinkError> {
        self.cells
            .commanded_bits
            .store(0f64.to_bits(), Ordering::Relaxed);
        // The held torque-zero command first, then the quick stop, both at once.
        let stop = self
            .cyclic
            .rpdo_frame(Command::QuickStop.controlword(), 0)
            .map_err(|_| LinkError::Unavailable("RPDO mapping"))?;
        match self.send_held_then(stop) {
            (true, true) => Ok(()),
            _ => Err(LinkError::Unavailable("CAN transmit queue")),
        }
    }

    fn flush(&mut self) -> Result<(), LinkError> {
        let Some(f) = self.held_rpdo.take() else {
            return Ok(());
        };
        self.master
            .try_send(f)
            .map_err(|_| LinkError::Unavailable("CAN transmit queue"))?;
        self.frames_sent += 1;
        Ok(())
    }
}

/// The sensor board for the control cycle: the link's latest sample in SI units.
pub struct RtSensor {
    latest: RtLatest,
    cal: Calibration,
    clock: MonoClock,
    last_sync_ns: Arc<AtomicU64>,
    lockstep_wait_ns: u64,
    expect_seq: Option<u32>,
}

impl RtSensor {
    /// A sensor link on the board link's latest-sample cell, calibrated with `cal`. See
    /// [`RtDrive::new`] for `lockstep_wait_ns` and `last_sync_ns`.
    pub fn new(
        latest: RtLatest,
        cal: Calibration,
        clock: MonoClock,
        last_sync_ns: Arc<AtomicU64>,
        lockstep_wait_ns: u64,
    ) -> Self {
        Self {
            latest,
            cal,
            clock,
            last_sync_ns,
            lockstep_wait_ns,
            expect_seq: None,
        }
    }
}

/// SI values of a received board frame (Hall faults and out-of-range codes become NaN).
pub fn reading(
    s: &leg_drivers::sensor_board::link::ReceivedSample,
    cal: &Calibration,
    clock: &MonoClock,
) -> SensorReading {
    let p = &s.frame.payload;
    let hall = |c: u16, f: fn(&Calibration, u32) -> f64| {
        if c == u16::MAX {
            f64::NAN
        } else {
            f(cal, u32::from(c))
        }
    };
    SensorReading {
        q1_hall_rad: hall(p.hall_counts[0], Calibration::hall_pivot_rad),
        q2_hall_rad: hall(p.hall_counts[1], Calibration::hall_knee_rad),
        accel_m_s2: p.accel_m_s2(),
        gyro_rad_s: p.gyro_rad_s(),
        current_a: cal.current_a(p.shunt_code),
        tau2_nm: cal.knee_torque_nm(p.shunt_code),
        seq: s.frame.seq,
        rx_ns: clock.ns(s.rx_time),
    }
}

impl SensorLink for RtSensor {
    fn latest(&mut self) -> Option<SensorReading> {
        let mut s = *self.latest.read();
        if self.lockstep_wait_ns > 0 {
            // One board sample per plant step, one plant step per SYNC: wait for the next sequence
            // number (wrapping comparison).
            let want = match self.expect_seq {
                Some(w) => w,
                None => s.map_or(0, |x| x.frame.seq.wrapping_add(1)),
            };
            let fresh = |x: &Option<leg_drivers::sensor_board::link::ReceivedSample>| {
                x.is_some_and(|x| (x.frame.seq.wrapping_sub(want) as i32) >= 0)
            };
            let sync = self.last_sync_ns.load(Ordering::Acquire);
            let latest = &mut self.latest;
            wait_until(sync + self.lockstep_wait_ns, || {
                s = *latest.read();
                fresh(&s)
            });
            self.expect_seq = Some(match s {
                Some(x) if fresh(&s) => x.frame.seq.wrapping_add(1),
                _ => want,
            });
        }
        s.map(|s| reading(&s, &self.cal, &self.clock))
    }
}
