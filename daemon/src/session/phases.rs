//! [`run_session`](super::run_session)'s phases, in order: [`pre_flight`], then on a [`Session`]
//! [`open_devices`](Session::open_devices), [`start_recording`](Session::start_recording),
//! [`start_threads`](Session::start_threads), [`enable_and_prime`](Session::enable_and_prime),
//! [`hand_over`](Session::hand_over) and [`finish`](Session::finish). What a phase sets up that must
//! be taken down again goes to the session's [`SessionGuard`] at once, so an error in any later
//! phase (or a panic) ends the session through the same clean-up.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use leg_drivers::cia402::drive::StartupReport;
use leg_drivers::sensor_board::link::{RtLatest, SensorBoardLink};
use leg_estimator::sensors::calibration::Calibration;
use leg_recorder::convert::event;
use leg_recorder::output::check_new_recording;
use leg_recorder::recorder::DEFAULT_QUEUE_CAPACITY;
use leg_recorder::{Recorder, WriterOptions};

use crate::control::links::DriveFeedback;
use crate::devices::rt_links::{
    BridgeConfig, DriveCells, FeedbackOutput, MonoClock, RtDrive, RtSensor, spawn_drive_bridge,
};
use crate::devices::{self, SimBench};
use crate::experiment::control::KneeController;
use crate::experiment::preflight;
use crate::rt::clock::now_ns;
use crate::rt::cpu_latency::SessionLatency;
use crate::safety::SafetyConfig;

use super::control_thread::{ControlSetup, ControlThread, Go};
use super::error::SessionError;
use super::guard::{Failure, SessionGuard, Stopped};
use super::inject::{self, InjectionKind};
use super::options::{SessionControl, SessionOptions};
use super::records::{sensor_record, session_info};
use super::report::SessionReport;
use super::sink::{self, LoggerSettings, OnlineFilter, spawn_logger};

#[cfg(test)]
mod tests;

/// Phase 1, pre-flight: the output (an existing file is refused unless `overwrite`, its `.tmp`
/// always), then the experiment on the model of the rig; refused before anything moves.
pub(super) fn pre_flight(o: &SessionOptions, ctl: &SessionControl) -> Result<(), SessionError> {
    check_new_recording(&o.output, o.overwrite).map_err(SessionError::Output)?;
    let done = &ctl.counters.preflight_permille;
    let prediction = preflight::check_with_progress(&o.spec, &o.rig, &mut |f| {
        done.store((f * 1000.0) as u64, Ordering::Relaxed);
    })?;
    done.store(1000, Ordering::Relaxed);
    tracing::info!(
        "pre-flight: peak torque {:.3} N·m, knee {:.3}…{:.3} rad, knee speed {:.2} rad/s",
        prediction.max_torque_nm,
        prediction.knee_range_rad[0],
        prediction.knee_range_rad[1],
        prediction.max_knee_speed_rad_s
    );
    Ok(())
}

/// The cycle's timing on these devices.
#[derive(Debug, Clone, Copy)]
struct Timing {
    /// Cycle period [ns].
    period_ns: u64,
    /// Stall limit [ms].
    stall_ms: u32,
    /// Lock-step devices.
    lockstep: bool,
}

/// What priming hands to the go: the board's real-time reader and the control thread's ends of
/// the logger queues.
pub(super) struct Primed {
    latest: RtLatest,
    tx: crossbeam_channel::Sender<sink::RtMsg>,
    fault_tx: crossbeam_channel::Sender<sink::RtMsg>,
}

/// A session from its devices on. Fields are dropped in order: the guard (which takes everything
/// down) first, the CPU wake-up latency limit last.
pub(super) struct Session<'a> {
    o: &'a SessionOptions,
    ctl: &'a SessionControl,
    guard: SessionGuard<'a>,
    /// The sensor board's link, until the logger takes it.
    board: Option<SensorBoardLink>,
    drive_link: String,
    board_link: String,
    startup: StartupReport,
    cal: Calibration,
    clock: MonoClock,
    timing: Timing,
    safety: SafetyConfig,
    /// The control thread's end of the drive feedback, until the go.
    feedback: Option<FeedbackOutput>,
    /// Every TPDO set the bridge decoded, until the logger takes them.
    drive_records: Option<crossbeam_channel::Receiver<(u64, DriveFeedback)>>,
    /// Host time [ns] of the experiment's start (0 until it starts), for the fault injections.
    start_ns: Arc<AtomicU64>,
    /// The online estimator, until the go.
    filter: Option<OnlineFilter>,
    cpus: Vec<usize>,
    cpu_latency: SessionLatency,
    /// Conditions the user must know of (also logged as warnings), for the report's summary.
    warnings: Vec<String>,
    /// What the drive said about its units and what was checked (recorded at the start).
    drive_profile: String,
}

impl<'a> Session<'a> {
    /// Phase 2, devices: the CPU wake-up latency limit held, the devices opened through the real
    /// driver stack (started up, not enabled), the drive bridge running.
    pub fn open_devices(
        o: &'a SessionOptions,
        rt: &'a tokio::runtime::Handle,
        ctl: &'a SessionControl,
    ) -> Result<Self, SessionError> {
        let rig = &o.rig;
        // The CPU wake-up latency limit, held from here until the session ends (on the session's
        // CPUs when it is pinned, restored by the next session if this process dies; else on every
        // CPU, dropped by the kernel if the process dies).
        let cpus = crate::rt::sched::current_cpus();
        let cpu_latency = SessionLatency::hold(o.cpu_latency_us, &cpus);
        let clock = MonoClock::new();
        let cells = Arc::new(DriveCells::default());
        let devs = rt.block_on(devices::open(rig, &o.devices, cells.clone()))?;
        // The drive's own word on its units, before anything is enabled.
        let drive_profile = rt
            .block_on(devices::drive_units::check_drive_units(
                &devs.master,
                o.devices.node,
                rig,
            ))
            .map_err(SessionError::DriveProfile)?;
        let cal = Calibration::from_config(rig);
        let w = &devices::effective_watchdogs(rig, &o.devices);
        let timing = Timing {
            period_ns: u64::from(w.period_us) * 1000,
            stall_ms: o.stall_limit_ms.unwrap_or(w.stall_limit_ms),
            lockstep: o.devices.lockstep(),
        };
        let mut safety = SafetyConfig::from_rig(
            rig,
            u64::from(w.heartbeat_timeout_ms) * 1_000_000,
            u64::from(w.sensor_timeout_ms) * 1_000_000,
            u64::from(timing.stall_ms) * 1_000_000,
        );
        let mut warnings = Vec::new();
        let drive_profile = format!(
            "velocity {} (rig), drive: {drive_profile}; position increments, torque ‰ of rated",
            rig.drive.describe_velocity()
        );
        if o.devices.any_sim() && !o.devices.all_simulated() {
            let w = "one device is simulated and one real: the optical-vs-Hall encoder cross-check is off";
            tracing::warn!("{w}");
            warnings.push(w.to_string());
            safety.encoder_disagreement_rad = f64::INFINITY;
        }
        let (fb_in, fb_out) = crate::devices::rt_links::feedback_channel();
        let (drive_rec_tx, drive_rec_rx) = crossbeam_channel::bounded(16_384);
        let bridge = {
            let pdos = devs.drive.pdos().clone();
            let _g = rt.enter();
            spawn_drive_bridge(
                devs.master.clone(),
                devs.drive.cyclic(),
                BridgeConfig {
                    node: o.devices.node,
                    tpdo_last_cob: pdos.tpdo2.cob_id,
                    optical_counts_per_rad: cal.optical_counts_per_rad,
                    knee_rad_s_per_velocity_unit: rig
                        .drive
                        .knee_rad_s_per_unit(rig.motor.gear_ratio, cal.optical_counts_per_rad),
                    sync_period_s: f64::from(w.period_us) * 1e-6,
                    velocity_tolerance: (
                        rig.drive.velocity_check_tolerance,
                        rig.drive.velocity_check_floor_rad_s,
                    ),
                },
                cells.clone(),
                fb_in,
                Some(drive_rec_tx),
                clock,
            )
        };
        let devices::Devices {
            drive,
            master,
            board,
            sim,
            drive_link,
            board_link,
            startup,
        } = devs;
        Ok(Self {
            o,
            ctl,
            guard: SessionGuard::new(rt, drive, master, cells, sim, bridge),
            board: Some(board),
            drive_link,
            board_link,
            startup,
            cal,
            clock,
            timing,
            safety,
            feedback: Some(fb_out),
            drive_records: Some(drive_rec_rx),
            start_ns: Arc::new(AtomicU64::new(0)),
            filter: None,
            cpus,
            cpu_latency,
            warnings,
            drive_profile,
        })
    }

    /// Phase 3, the recording: started before the drive is enabled, so everything from here on is
    /// in it, beginning with the session's set-up.
    pub fn start_recording(&mut self) -> Result<(), SessionError> {
        let o = self.o;
        let mut info = session_info(o);
        // Log times are Unix times (what viewers show), taken once so that they never jump within
        // the session; the messages keep their monotonic host times.
        let log_time_offset_ns = crate::rt::clock::unix_minus_monotonic_ns();
        info.session.insert("log_time".into(), "unix".into());
        info.session
            .insert("log_time_offset_ns".into(), log_time_offset_ns.to_string());
        let geometry = leg_recorder::viewer::LegGeometry::of(&o.rig);
        let mut recorder = crate::rt::sched::with_normal_policy(|| {
            Recorder::start(
                &o.output,
                &info,
                &WriterOptions {
                    overwrite: o.overwrite,
                    log_time_offset_ns,
                    viewer: Some(geometry),
                    ..WriterOptions::default()
                },
                DEFAULT_QUEUE_CAPACITY,
            )
        })?;
        if let Some(tap) = o
            .viewer
            .as_ref()
            .and_then(|v| v.session_tap(geometry, log_time_offset_ns))
        {
            recorder = recorder.with_tap(tap);
        }
        self.guard.set_recorder(recorder);
        let g = &self.guard;
        g.record(event(
            now_ns(),
            0.0,
            "start",
            &format!("{} on {}", o.spec.name, o.devices.describe()),
        ));
        g.record(event(
            now_ns(),
            0.0,
            "cpu_latency",
            &self.cpu_latency.note(),
        ));
        g.record(event(now_ns(), 0.0, "drive_profile", &self.drive_profile));
        g.record(event(
            now_ns(),
            0.0,
            "cpus",
            &format!("session threads on CPU(s) {:?}", self.cpus),
        ));
        let s = &self.startup;
        g.record(event(
            now_ns(),
            0.0,
            "drive_startup",
            &format!(
                "drive on {}, board on {}: rated torque {} mN·m, max torque {} ‰, own set-point deadline {}",
                self.drive_link,
                self.board_link,
                s.rated_torque_mnm,
                s.max_torque_permille,
                s.rpdo_deadline_ms
                    .map_or("not supported by the drive".to_string(), |ms| format!("{ms} ms"))
            ),
        ));
        Ok(())
    }

    /// Phases 4 and 5, the threads: the online estimator and the logger thread (whose live
    /// publishers may take a while to create), then the control thread, whose real-time set-up is
    /// done first; it then waits for the go, given once the drive is enabled and primed, so nothing
    /// delays the first set-point beyond the drive's own deadline.
    pub fn start_threads(&mut self) -> Result<(), SessionError> {
        let o = self.o;
        self.filter = self.online_filter();
        let estimator = match (&self.filter, &o.estimator) {
            (Some(_), Some(e)) => e.kind.id(),
            _ => "none",
        };
        let logger = spawn_logger(
            o.live.clone(),
            LoggerSettings {
                estimator,
                period_ns: self.timing.period_ns,
                rated_knee_nm: o.rig.motor.rated_knee_torque_nm(),
            },
            self.ctl.counters.clone(),
            Some((o.rt_priority - 35).max(1)),
        );
        match logger {
            Ok(l) => self.guard.set_logger(l),
            Err(cause) => {
                return Err(self.guard.fail(Failure::Spawn {
                    thread: "logger",
                    cause,
                }));
            }
        }
        let control = ControlThread::spawn(ControlSetup {
            controller: KneeController::new(
                &o.spec,
                o.rig.leg.params().beta(),
                o.rig.leg.gravity_m_s2,
            ),
            safety: self.safety,
            counters: self.ctl.counters.clone(),
            stop: self.ctl.stop.clone(),
            duration_s: o.spec.duration_s,
            priority: o.rt_priority,
            period_ns: self.timing.period_ns,
            lockstep: self.timing.lockstep,
            stall: o.injections.iter().find_map(|i| match i.kind {
                InjectionKind::Stall { ms } => Some((i.at_s, ms)),
                _ => None,
            }),
            start_ns: self.start_ns.clone(),
        });
        match control {
            Ok(c) => self.guard.set_control(c),
            Err(cause) => {
                return Err(self.guard.fail(Failure::Spawn {
                    thread: "control",
                    cause,
                }));
            }
        }
        Ok(())
    }

    /// The online estimator asked for (recorded with its parameters), `None` when off or unusable.
    fn online_filter(&mut self) -> Option<OnlineFilter> {
        use leg_estimator::online::{FilterParams, FilterSettings};
        let e = self.o.estimator.as_ref()?;
        let rig = &self.o.rig;
        let (params, warning) = FilterParams::load_or_nominal(e.params.as_deref(), rig, None);
        if let Some(w) = &warning {
            tracing::warn!("online estimator: {w}");
            self.warnings.push(format!("online estimator: {w}"));
        }
        let settings = FilterSettings::new(e.kind, e.sensors, rig);
        self.guard.record(event(
            now_ns(),
            0.0,
            "estimator",
            &format!(
                "{} with {} on {}{}",
                e.kind.id(),
                e.sensors.id(),
                e.params
                    .as_ref()
                    .map_or("the rig's nominal β".to_string(), |p| p
                        .display()
                        .to_string()),
                warning.map_or(String::new(), |w| format!(" (warning: {w})"))
            ),
        ));
        match OnlineFilter::new(&params, &settings) {
            Ok(f) => Some(f),
            Err(err) => {
                tracing::warn!("online estimator off: {err}");
                self.warnings.push(format!("online estimator off: {err}"));
                None
            }
        }
    }

    /// Phases 6 to 8, enable and prime: the board link's real-time reader taken before anything is
    /// enabled, the drive enabled, the first feedback of drive and board awaited, the logger given
    /// every stream. Once enabling was attempted, a failure stops the drive like any fault.
    pub fn enable_and_prime(&mut self) -> Result<Primed, SessionError> {
        let Some(latest) = self
            .board
            .as_mut()
            .and_then(SensorBoardLink::take_rt_latest)
        else {
            return Err(self.guard.fail(Failure::BoardLinkInUse));
        };
        self.guard.enabling();
        if let Err(e) = self
            .guard_rt()
            .block_on(self.guard.drive.enable_operation())
        {
            return Err(self.guard.fail(Failure::EnableFailed(e)));
        }
        if let Some(what) = self.prime() {
            return Err(self.guard.fail(Failure::NotPrimed { what }));
        }
        let (tx, rx) = crossbeam_channel::bounded(16_384);
        let (fault_tx, fault_rx) = crossbeam_channel::bounded(4);
        if !self.start_logger(rx, fault_rx) {
            return Err(self.guard.fail(Failure::LoggerEnded));
        }
        Ok(Primed {
            latest,
            tx,
            fault_tx,
        })
    }

    fn guard_rt(&self) -> &'a tokio::runtime::Handle {
        self.guard.rt()
    }

    /// First feedback: a few SYNCs until the drive's TPDOs and a board sample are in (in lock-step
    /// each steps the plant once at zero torque), so the first cycle does not see "no data"; then
    /// the answers to the priming SYNCs let arrive. Returns what did not come within 2 s.
    fn prime(&self) -> Option<&'static str> {
        let master = &self.guard.master;
        let drive = &self.guard.drive;
        let cells = &self.guard.cells;
        let board = self.board.as_ref();
        let fed = || cells.feedback_count.load(Ordering::Acquire) > 0;
        let board_latest = || board.is_some_and(|b| b.latest().is_some());
        let primed = self.guard_rt().block_on(async {
            let until = tokio::time::Instant::now() + Duration::from_secs(2);
            while tokio::time::Instant::now() < until {
                if fed() && board_latest() {
                    return true;
                }
                let _ = master.try_send(leg_drivers::canopen::sync::SyncProducer::frame());
                let _ = drive.cyclic().send_rpdo(
                    leg_drivers::cia402::Command::EnableOperation.controlword(),
                    0,
                );
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            false
        });
        // Let the answers to the priming SYNCs arrive, so lock-step counting starts from a quiet
        // bus; set-points keep coming so the drive's own deadline (0x1400:05) stays satisfied.
        for _ in 0..4 {
            let _ = drive.cyclic().send_rpdo(
                leg_drivers::cia402::Command::EnableOperation.controlword(),
                0,
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        match (primed, fed()) {
            (true, _) => None,
            (false, false) => Some("drive feedback (TPDO)"),
            (false, true) => Some("sensor-board sample"),
        }
    }

    /// The logger: the recording of every stream from here on. Returns `false` if it has ended.
    fn start_logger(
        &mut self,
        rx: crossbeam_channel::Receiver<sink::RtMsg>,
        fault_rx: crossbeam_channel::Receiver<sink::RtMsg>,
    ) -> bool {
        let (Some(logger), Some(recorder), Some(board), Some(drive_rx)) = (
            self.guard.logger(),
            self.guard.recorder(),
            self.board.take(),
            self.drive_records.take(),
        ) else {
            return false;
        };
        let (cal, clock) = (self.cal, self.clock);
        logger.start(sink::LoggerStart {
            rx,
            fault_rx,
            drive_rx,
            board: sink::BoardTap {
                link: board,
                convert: Box::new(move |x| sensor_record(x, &cal, &clock)),
            },
            recorder,
            started: (now_ns(), self.o.spec.name.clone()),
        })
    }

    /// Phase 9, hand over: the fault injections armed, the control thread given its links and the
    /// go, and everything stopped in order once it ends (see [`SessionGuard::stop`]).
    pub fn hand_over(&mut self, primed: Primed) -> Stopped {
        let rt = self.guard_rt();
        let recorder = self.guard.recorder();
        let inject_task = inject::spawn(
            rt,
            &self.o.injections,
            self.guard.sim.as_ref(),
            recorder.as_ref().map(|r| r.write_error_switch()),
            self.start_ns.clone(),
        );
        self.guard.set_inject(inject_task);
        let Timing {
            period_ns,
            stall_ms,
            lockstep,
        } = self.timing;
        let last_sync = Arc::new(AtomicU64::new(0));
        // Lock-step: wait for the data of this cycle's own SYNC (the plant does not move meanwhile;
        // a long wait makes the cycle late, which is counted, instead of feeding it stale data).
        let wait_ns = if lockstep {
            (u64::from(stall_ms) * 1_000_000 / 2).clamp(period_ns, 50_000_000)
        } else {
            0
        };
        let logger = self.guard.logger().map(sink::Logger::thread);
        let went = match (self.feedback.take(), logger) {
            (Some(feedback), Some(logger)) => {
                let drive = RtDrive::new(
                    self.guard.master.clone(),
                    self.guard.drive.cyclic(),
                    self.guard.cells.clone(),
                    feedback,
                    last_sync.clone(),
                    wait_ns,
                );
                let sensor = RtSensor::new(primed.latest, self.cal, self.clock, last_sync, wait_ns);
                self.guard.go(Go {
                    drive,
                    sensor,
                    tx: primed.tx,
                    fault_tx: primed.fault_tx,
                    logger,
                    filter: self.filter.take(),
                    recording: recorder.as_ref().map(|r| r.health()),
                })
            }
            _ => false,
        };
        if !went {
            // Not reachable after `enable_and_prime`: the control thread then ends without a go
            // and the session reports it.
            tracing::error!("no go: the control thread, its links or the logger are missing");
        }
        self.guard.stop()
    }

    /// Phase 10, finish: the drive's final state, the sensor link's account and the end recorded,
    /// the recording finished; the report.
    pub fn finish(mut self, stopped: Stopped) -> Result<SessionReport, SessionError> {
        let Stopped {
            control,
            safe_stop,
            wall_s,
            logger,
        } = stopped;
        let Some(Ok(Some(end))) = control else {
            return Err(self.guard.fail(Failure::ControlThreadPanicked));
        };
        let Some(Ok(log)) = logger else {
            return Err(self.guard.fail(Failure::LoggerThreadPanicked));
        };
        let drive_state = safe_stop.and_then(|s| s.state);
        let outcome = end.outcome;
        let mut rt_warnings = std::mem::take(&mut self.warnings);
        rt_warnings.extend(end.rt_warnings);
        let g = &self.guard;
        let sensor_samples = log.sensor_samples;
        let board_stats = log.board_stats.clone().unwrap_or_default();
        let sim_drive = g.sim.as_ref().and_then(SimBench::drive_report);
        let state_text = drive_state.map_or("unknown".to_string(), |s| s.to_string());
        // Experiment time at the end, for the events about the stop.
        let end_s = outcome.cycles as f64 * self.timing.period_ns as f64 * 1e-9;
        g.record(event(
            now_ns(),
            end_s,
            "drive_state",
            &format!(
                "drive after stop: {state_text}{}",
                sim_drive.as_ref().map_or(String::new(), |r| format!(
                    "; simulated drive: state {}, quick stop seen {}, last torques {:?} N·m",
                    r.state, r.quick_stop_seen, r.last_torques
                ))
            ),
        ));
        // A fault whose cyclic quick stop could not be queued (a send queue the link no longer
        // drains): the stop by SDO above is what stopped the drive, and the recording says so.
        if let Some(Err(e)) = &outcome.quick_stop {
            let what = format!(
                "the quick stop by PDO was not sent ({e}); the stop by SDO followed, drive after it: {state_text}"
            );
            g.record(event(now_ns(), end_s, "quick_stop_not_sent", &what));
            rt_warnings.push(what);
        }
        let sensor_errors = board_stats.decoder.crc_errors + board_stats.decoder.framing_errors;
        g.record(event(
            now_ns(),
            0.0,
            "sensor_link",
            &format!(
                "{sensor_samples} samples; decoder {:?}; line {:?}",
                board_stats.decoder, board_stats.line
            ),
        ));
        let recorder_dropped = g.recorder_dropped();
        let health = g.recorder().map(|r| r.health());
        let what = match &outcome.fault {
            None => "completed".to_string(),
            Some(f) => format!("{}: {f}", f.code()),
        };
        // A recording that could not be written (during the experiment, which the cycle then ended
        // through the fault path, or at its finish) is part of the report, not an error that would
        // hide it: the experiment ran, the drive was stopped, and what was written is kept —
        // salvaged under its final name with the fault and stop events, or in the temporary file
        // for `leg recover`.
        let (messages, recording_error) = match self.guard.end_recording(&what) {
            Ok(n) => (n, None),
            Err(SessionError::Recorder(e)) => {
                tracing::error!("the recording failed: {e}");
                let salvaged = health
                    .as_ref()
                    .and_then(|h| h.salvage())
                    .and_then(|s| s.as_ref().ok())
                    .map(|s| s.messages);
                (
                    salvaged
                        .or(health.as_ref().map(|h| h.flushed_messages()))
                        .unwrap_or(0),
                    Some(e.to_string()),
                )
            }
            Err(e) => return Err(e),
        };
        let recording_salvage = health.as_ref().and_then(|h| h.salvage()).cloned();
        self.guard.sim = None;
        rt_warnings.extend(self.cpu_latency.warning().map(str::to_string));
        let o = self.o;
        Ok(SessionReport {
            output: o.output.clone(),
            experiment: o.spec.name.clone(),
            devices: o.devices.describe(),
            dropped_cycle_records: self.ctl.counters.dropped.load(Ordering::Relaxed),
            recorder_dropped,
            messages,
            sensor_samples,
            sensor_errors,
            frames_sent: end.frames_sent,
            drive_feedback_messages: log.drive_messages,
            drive_state,
            sim_drive,
            rt_warnings,
            cpu_latency_us: self.cpu_latency.limit_us(),
            cpu_latency_cpus: self.cpu_latency.cpus(),
            cpus: std::mem::take(&mut self.cpus),
            wall_s,
            filter_cost: end.filter_cost,
            recording_error,
            recording_salvage,
            outcome,
        })
    }
}
