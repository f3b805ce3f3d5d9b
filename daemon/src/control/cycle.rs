//! The control loop: SYNC → latest feedback and sample → state → safety → command → records, once per
//! period on absolute deadlines. Late wake-ups are counted; missed grid points are skipped, never sent in
//! a burst; a stall longer than the configured limit ends the experiment through the fault path.
//!
//! The loop allocates nothing per cycle: records go to a [`CycleSink`] by value (the implementations push
//! into bounded lock-free queues and never block).

use std::sync::atomic::{AtomicU8, Ordering};

use crate::experiment::control::{ControlState, KneeController};
use crate::rt::clock::{now_ns, sleep_until_ns};
use crate::rt::grid::DeadlineGrid;
use crate::rt::timing::CycleStats;
use crate::safety::{FaultCause, Observation, SafetyLayer, StopReason, Verdict};

use super::links::{DriveFeedback, DriveLink, LinkError, SensorLink, SensorReading};

pub use crate::live::ExperimentPhase as Phase;

/// Everything one cycle produced, handed to the recorder and the live-state publisher.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    /// Cycle index on the deadline grid.
    pub cycle: u64,
    /// Experiment time of the cycle's grid point [s].
    pub t_s: f64,
    /// Wake-up time [ns].
    pub wake_ns: u64,
    /// Lateness of the wake-up [ns].
    pub lateness_ns: u64,
    /// Grid points skipped before this cycle.
    pub skipped: u64,
    /// Work time from wake-up to command sent [ns].
    pub work_ns: u64,
    /// Drive feedback used.
    pub drive: DriveFeedback,
    /// Sensor sample used (if any arrived yet).
    pub sensor: Option<SensorReading>,
    /// Torque the controller asked for [N·m].
    pub requested_nm: f64,
    /// Torque sent [N·m].
    pub commanded_nm: f64,
    /// The safety verdict.
    pub verdict: Verdict,
    /// Phase after this cycle.
    pub phase: Phase,
}

/// Receiver of cycle records. Must not block or allocate.
pub trait CycleSink {
    /// Take one record.
    fn cycle(&mut self, rec: &CycleRecord);
    /// A fault latched (called once, in the cycle it happened).
    fn fault(&mut self, rec: &CycleRecord, cause: &FaultCause);
    /// Whether the records can no longer be kept (the recording's writer failed). Asked once per
    /// cycle, before the safety layer decides, which turns `true` into a fault: it must be as cheap
    /// as an atomic load. A sink that keeps nothing never fails.
    fn recording_failed(&self) -> bool {
        false
    }
}

/// Stop request shared with signal handlers and the command interface (0 = none).
#[derive(Debug, Default)]
pub struct StopFlag(AtomicU8);

impl StopFlag {
    /// Request a stop.
    pub fn request(&self, reason: StopReason) {
        let code = match reason {
            StopReason::Interrupt => 1,
            StopReason::Terminate => 2,
            StopReason::Client => 3,
        };
        self.0.store(code, Ordering::SeqCst);
    }

    /// The pending request, if any.
    pub fn get(&self) -> Option<StopReason> {
        match self.0.load(Ordering::SeqCst) {
            1 => Some(StopReason::Interrupt),
            2 => Some(StopReason::Terminate),
            3 => Some(StopReason::Client),
            _ => None,
        }
    }
}

/// Timing of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Cycle period [ns] (1 ms = 1 kHz).
    pub period_ns: u64,
    /// Carry the optical knee angle forward by the difference of the streams' receive times before
    /// the encoder cross-check (real time). Off in lock-step simulation, where the plant moves one
    /// step per SYNC whatever the wall clock says, so receive-time differences are not motion.
    pub compensate_stream_skew: bool,
}

/// How an experiment ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Cycles served.
    pub cycles: u64,
    /// The fault that ended it, if any.
    pub fault: Option<FaultCause>,
    /// Timing statistics.
    pub stats: CycleStats,
    /// Cycles whose torque was clamped by the safety layer.
    pub clamped_cycles: u64,
    /// Whether the drive link took the quick stop when the fault latched (`None` without a fault).
    /// An error means the cyclic quick stop did not go out, only the torque zero before it at most;
    /// the session's stop by SDO that follows every experiment is then the one that stops the drive.
    pub quick_stop: Option<Result<(), LinkError>>,
}

/// Hook for tests: called at the end of each cycle's work, before sleeping (e.g. to inject a stall).
pub trait CycleHook {
    /// Called with the cycle index.
    fn after_cycle(&mut self, cycle: u64);
}

/// No hook.
pub struct NoHook;

impl CycleHook for NoHook {
    fn after_cycle(&mut self, _cycle: u64) {}
}

/// Run an experiment of `duration_s` to completion or until a fault. On a fault the drive gets torque zero
/// in the same cycle and a quick stop, the sink is told, and the loop returns.
#[allow(clippy::too_many_arguments)]
pub fn run_experiment(
    cfg: LoopConfig,
    duration_s: f64,
    controller: &KneeController,
    safety: &mut SafetyLayer,
    drive: &mut impl DriveLink,
    sensor: &mut impl SensorLink,
    sink: &mut impl CycleSink,
    stop: &StopFlag,
    hook: &mut impl CycleHook,
) -> Outcome {
    let period_s = cfg.period_ns as f64 * 1e-9;
    let total_cycles = (duration_s / period_s).round() as u64;
    // Cycle 0 a period or a little more ahead, on a whole multiple of the period (phase 0).
    let mut grid = DeadlineGrid::aligned(now_ns(), cfg.period_ns, 0);
    let start = grid.next_deadline_ns();
    let mut stats = CycleStats::default();
    let mut served = 0u64;
    let mut fault = None;
    let mut quick_stop = None;
    // Everything from here to the end of the loop must not allocate (checked by a test).
    let _region = crate::rt::region::CycleRegion::enter();
    loop {
        sleep_until_ns(grid.next_deadline_ns());
        let wake_ns = now_ns();
        let wake = grid.on_wake(wake_ns);
        stats.lateness.record(wake.lateness_ns);
        if wake.lateness_ns >= cfg.period_ns {
            stats.late_cycles += 1;
        }
        stats.skipped_cycles += wake.skipped;
        let t_s = wake.cycle as f64 * period_s;
        let done = wake.cycle >= total_cycles;

        let fb = drive.sync(wake_ns);
        let sample = sensor.latest();
        let sensor_age_ns = sample.map_or(u64::MAX, |s| wake_ns.saturating_sub(s.rx_ns));
        let obs = Observation {
            q2_opt_rad: fb.q2_rad,
            qd2_rad_s: fb.qd2_rad_s,
            q1_hall_rad: sample.map(|s| s.q1_hall_rad),
            q2_hall_rad: sample.map(|s| s.q2_hall_rad),
            qd1_gyro_rad_s: sample.map(|s| s.gyro_rad_s[2]),
            heartbeat_age_ns: fb.heartbeat_age_ns,
            // Before the first sample arrives the watchdog counts from the start of the experiment.
            sensor_age_ns: if sample.is_some() {
                sensor_age_ns
            } else {
                wake_ns.saturating_sub(start)
            },
            feedback_age_ns: if fb.rx_ns != 0 {
                wake_ns.saturating_sub(fb.rx_ns)
            } else {
                wake_ns.saturating_sub(start)
            },
            stream_skew_s: match sample {
                Some(s) if fb.rx_ns != 0 && cfg.compensate_stream_skew => {
                    (s.rx_ns as f64 - fb.rx_ns as f64) * 1e-9
                }
                _ => 0.0,
            },
            emcy_code: fb.emcy_code,
            drive_fault_statusword: fb.fault.then_some(fb.statusword),
            cycle_lateness_ns: wake.lateness_ns,
            stop: stop.get(),
            recording_failed: sink.recording_failed(),
            qd2_from_position_rad_s: fb.qd2_from_position_rad_s,
            velocity_mismatch_sets: fb.velocity_mismatch_sets,
        };
        let state = ControlState {
            q: [sample.map_or(0.0, |s| s.q1_hall_rad), fb.q2_rad],
            qd: [sample.map_or(0.0, |s| s.gyro_rad_s[2]), fb.qd2_rad_s],
        };
        let requested = if done {
            0.0
        } else {
            controller.torque(t_s, &state)
        };
        let verdict = safety.evaluate(requested, &obs);
        let commanded = verdict.torque_nm();
        // At the end the final torque-zero command goes out now, not with a SYNC that will not come;
        // a failure to queue it is a fault like any other failed command.
        let send = drive
            .send_torque(commanded)
            .and_then(|()| if done { drive.flush() } else { Ok(()) });
        let verdict = match (verdict, send) {
            (Verdict::Torque { .. }, Err(_)) => safety.trip(FaultCause::NonFinite {
                what: "drive link (command not sent)",
            }),
            (v, _) => v,
        };
        let newly_faulted = matches!(verdict, Verdict::Fault { new: true, .. });
        if newly_faulted {
            // Torque zero was handed to the link above in this same cycle; the quick stop sends it
            // (a held command goes first) and then the quick-stop controlword.
            quick_stop = Some(drive.quick_stop());
        }
        let work_ns = now_ns().saturating_sub(wake_ns);
        stats.work.record(work_ns);
        let phase = match verdict {
            Verdict::Fault { .. } => Phase::Aborted,
            _ if done => Phase::Finished,
            _ => controller.phase(t_s),
        };
        let rec = CycleRecord {
            cycle: wake.cycle,
            t_s,
            wake_ns,
            lateness_ns: wake.lateness_ns,
            skipped: wake.skipped,
            work_ns,
            drive: fb,
            sensor: sample,
            requested_nm: requested,
            commanded_nm: commanded,
            verdict,
            phase,
        };
        sink.cycle(&rec);
        served += 1;
        if let Verdict::Fault { cause, new } = verdict {
            if new {
                sink.fault(&rec, &cause);
            }
            fault = Some(cause);
            break;
        }
        if done {
            break;
        }
        hook.after_cycle(wake.cycle);
    }
    Outcome {
        cycles: served,
        fault,
        stats,
        clamped_cycles: safety.clamped_cycles(),
        quick_stop,
    }
}
