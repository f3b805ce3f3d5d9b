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
//! finished and renamed into place.

pub mod inject;
pub mod sink;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use leg_drivers::cia402::State;
use leg_estimator::RigConfig;
use leg_estimator::bench::{RawReadings, SiReadings};
use leg_estimator::sensors::calibration::Calibration;
use leg_recorder::convert::{event, sensor_sample};
use leg_recorder::info::AttachmentFile;
use leg_recorder::record::Record;
use leg_recorder::recorder::DEFAULT_QUEUE_CAPACITY;
use leg_recorder::schema::pb;
use leg_recorder::{Recorder, SessionInfo, WriterOptions};

use crate::control::cycle::{CycleHook, LoopConfig, Outcome, StopFlag, run_experiment};
use crate::devices::rt_links::{
    BridgeConfig, DriveCells, MonoClock, RtDrive, RtSensor, reading, spawn_drive_bridge,
};
use crate::devices::{self, DeviceOptions, SimBench};
use crate::experiment::ExperimentSpec;
use crate::experiment::control::KneeController;
use crate::experiment::preflight;
use crate::live::LiveConfig;
use crate::rt::clock::now_ns;
use crate::rt::sched::try_realtime;
use crate::safety::{SafetyConfig, SafetyLayer};
use inject::{Injection, InjectionKind};
use sink::{LoggerSettings, RtSink, SinkCounters, spawn_logger};

/// Errors of a session that prevent it from running (faults during the run are not errors: they
/// end the experiment and are reported in [`SessionReport`]).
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
    /// A thread could not be started or panicked.
    #[error("{0}")]
    Thread(String),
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

/// What the control thread gets once the drive is enabled and primed.
struct Go {
    drive: RtDrive,
    sensor: RtSensor,
    tx: crossbeam_channel::Sender<sink::RtMsg>,
    fault_tx: crossbeam_channel::Sender<sink::RtMsg>,
    logger: std::thread::Thread,
    filter: Option<sink::OnlineFilter>,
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

fn session_info(o: &SessionOptions) -> SessionInfo {
    let mut info = SessionInfo::new("daemon");
    info.rig = Some(o.rig.clone());
    let mut exp = BTreeMap::new();
    exp.insert("name".to_string(), o.spec.name.clone());
    exp.insert("duration_s".to_string(), o.spec.duration_s.to_string());
    exp.insert(
        "mode".to_string(),
        format!("{:?}", o.spec.mode).to_lowercase(),
    );
    if let Some([a, b]) = o.spec.segments.identification_s {
        exp.insert("identification_s".to_string(), format!("{a},{b}"));
    }
    if let Some([a, b]) = o.spec.segments.validation_s {
        exp.insert("validation_s".to_string(), format!("{a},{b}"));
    }
    info.experiment = exp;
    info.session
        .insert("devices".to_string(), o.devices.describe());
    info.session
        .insert("seed".to_string(), o.devices.seed.to_string());
    // Drive records are numbered by TPDO set (one per SYNC), gaps meaning sets lost.
    info.session
        .insert("drive_seq".to_string(), "tpdo_set".to_string());
    if o.devices.lockstep() && o.devices.all_simulated() {
        // One board sample and one TPDO set per SYNC: the aligner pairs them by SYNC.
        info.session
            .insert("pairing".to_string(), "one_to_one".to_string());
    }
    info.attachments.push(AttachmentFile {
        name: "experiment.toml".into(),
        media_type: "application/toml".into(),
        data: o.spec_text.clone().into_bytes(),
    });
    info.attachments.push(AttachmentFile {
        name: "rig.toml".into(),
        media_type: "application/toml".into(),
        data: o
            .rig_text
            .clone()
            .unwrap_or_else(|| leg_estimator::config::DEFAULT_RIG_TOML.to_string())
            .into_bytes(),
    });
    info
}

fn sensor_record(
    s: &leg_drivers::sensor_board::link::ReceivedSample,
    cal: &Calibration,
    clock: &MonoClock,
) -> Record {
    let r = reading(s, cal, clock);
    let p = &s.frame.payload;
    let raw = RawReadings {
        optical_counts: 0,
        hall_counts: p.hall_counts.map(u32::from),
        shunt_code: p.shunt_code,
        accel_counts: p.accel_counts,
        gyro_counts: p.gyro_counts,
        imu_fresh: p
            .status
            .contains(leg_drivers::sensor_board::StatusFlags::IMU_FRESH),
    };
    let si = SiReadings {
        q2_opt_rad: f64::NAN,
        q1_hall_rad: r.q1_hall_rad,
        q2_hall_rad: r.q2_hall_rad,
        current_a: r.current_a,
        tau2_meas_nm: r.tau2_nm,
        accel_m_s2: r.accel_m_s2,
        gyro_rad_s: r.gyro_rad_s,
    };
    Record::Sensor(sensor_sample(
        u64::from(s.frame.seq),
        r.rx_ns,
        s.frame.board_time_us as f64 * 1e-6,
        &raw,
        &si,
    ))
}

/// Run one session on the runtime `rt` (call from a thread that is not a runtime worker).
pub fn run_session(
    o: &SessionOptions,
    rt: &tokio::runtime::Handle,
    ctl: &SessionControl,
) -> Result<SessionReport, SessionError> {
    let rig = &o.rig;
    // This thread orchestrates the motor (enable, hand-over, safe stop): it must not wait behind
    // ordinary processes either, so it runs at SCHED_FIFO below the I/O threads when permitted.
    // Back to the caller's policy when the session ends; helper threads are spawned at the default
    // policy (they would inherit this one).
    let _restore = crate::rt::sched::SchedGuard::save();
    let _ = crate::rt::sched::try_fifo((o.rt_priority - 30).max(1));
    // 1. Pre-flight: the experiment on the model of the rig; refused before anything moves.
    let prediction = preflight::check(&o.spec, rig)?;
    tracing::info!(
        "pre-flight: peak torque {:.3} N·m, knee {:.3}…{:.3} rad, knee speed {:.2} rad/s",
        prediction.max_torque_nm,
        prediction.knee_range_rad[0],
        prediction.knee_range_rad[1],
        prediction.max_knee_speed_rad_s
    );

    // The CPU wake-up latency limit, held from here until this function returns (on the session's
    // CPUs when it is pinned, restored by the next session if this process dies; else on every CPU,
    // dropped by the kernel if the process dies).
    let cpus = crate::rt::sched::current_cpus();
    let cpu_latency = crate::rt::cpu_latency::SessionLatency::hold(o.cpu_latency_us, &cpus);
    // 2. Devices, through the real driver stack.
    let clock = MonoClock::new();
    let cells = Arc::new(DriveCells::default());
    let devs = rt.block_on(devices::open(rig, &o.devices, cells.clone()))?;
    let cal = Calibration::from_config(rig);
    let lockstep = o.devices.lockstep();
    let w = &devices::effective_watchdogs(rig, &o.devices);
    let period_ns = u64::from(w.period_us) * 1000;
    let stall_ms = o.stall_limit_ms.unwrap_or(w.stall_limit_ms);
    let mut safety_cfg = SafetyConfig::from_rig(
        rig,
        u64::from(w.heartbeat_timeout_ms) * 1_000_000,
        u64::from(w.sensor_timeout_ms) * 1_000_000,
        u64::from(stall_ms) * 1_000_000,
    );
    if o.devices.any_sim() && !o.devices.all_simulated() {
        tracing::warn!(
            "one device is simulated and one real: the optical-vs-Hall encoder cross-check is off"
        );
        safety_cfg.encoder_disagreement_rad = f64::INFINITY;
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
                gear_ratio: rig.motor.gear_ratio,
            },
            cells.clone(),
            fb_in,
            Some(drive_rec_tx),
            clock,
        )
    };

    // 3. The recording, before the drive is enabled, so everything from here on is in it.
    let info = session_info(o);
    let recorder = Arc::new(crate::rt::sched::with_normal_policy(|| {
        Recorder::start(
            &o.output,
            &info,
            &WriterOptions::default(),
            DEFAULT_QUEUE_CAPACITY,
        )
    })?);
    recorder.try_record(event(
        now_ns(),
        0.0,
        "start",
        &format!("{} on {}", o.spec.name, o.devices.describe()),
    ));

    recorder.try_record(event(now_ns(), 0.0, "cpu_latency", &cpu_latency.note()));
    recorder.try_record(event(
        now_ns(),
        0.0,
        "cpus",
        &format!("session threads on CPU(s) {cpus:?}"),
    ));
    recorder.try_record(event(
        now_ns(),
        0.0,
        "drive_startup",
        &format!(
            "drive on {}, board on {}: rated torque {} mN·m, max torque {} ‰, own set-point deadline {}",
            devs.drive_link,
            devs.board_link,
            devs.startup.rated_torque_mnm,
            devs.startup.max_torque_permille,
            devs.startup
                .rpdo_deadline_ms
                .map_or("not supported by the drive".to_string(), |ms| format!("{ms} ms"))
        ),
    ));
    let ended = |recorder: Arc<Recorder>, what: &str| -> Result<u64, SessionError> {
        recorder.try_record(event(now_ns(), 0.0, "stop", what));
        match Arc::try_unwrap(recorder) {
            Ok(r) => Ok(r.finish()?.messages),
            Err(_) => Err(SessionError::Thread("recorder still shared".into())),
        }
    };

    // 4. The online estimator and the logger thread, whose live publishers may take a while to
    //    create.
    let filter = o.estimator.as_ref().and_then(|e| {
        use leg_estimator::online::{FilterParams, FilterSettings, OnlineFilter};
        let (params, warning) = FilterParams::load_or_nominal(e.params.as_deref(), rig, None);
        if let Some(w) = &warning {
            tracing::warn!("online estimator: {w}");
        }
        let settings = FilterSettings::new(e.kind, e.sensors, rig);
        recorder.try_record(event(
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
                None
            }
        }
    });
    let estimator_name = match (&filter, &o.estimator) {
        (Some(_), Some(e)) => e.kind.id(),
        _ => "none",
    };
    let logger = spawn_logger(
        o.live.clone(),
        LoggerSettings {
            estimator: estimator_name,
            period_ns,
            rated_knee_nm: rig.motor.rated_knee_torque_nm(),
        },
        ctl.counters.clone(),
        Some((o.rt_priority - 35).max(1)),
    )
    .map_err(|e| SessionError::Thread(format!("starting the logger thread: {e}")))?;

    // 5. The control thread: real-time set-up first, then it waits for the go, given once the
    //    drive is enabled and primed, so nothing delays the first set-point beyond the drive's own
    //    deadline.
    let controller = KneeController::new(&o.spec, rig.leg.params().beta(), rig.leg.gravity_m_s2);
    let counters = ctl.counters.clone();
    let stop = ctl.stop.clone();
    let duration = o.spec.duration_s;
    let prio = o.rt_priority;
    let start_ns = Arc::new(AtomicU64::new(0));
    let stall = o.injections.iter().find_map(|i| match i.kind {
        InjectionKind::Stall { ms } => Some((i.at_s, ms)),
        _ => None,
    });
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
    let (go_tx, go_rx) = std::sync::mpsc::channel::<Option<Go>>();
    let thread_start = start_ns.clone();
    let control = std::thread::Builder::new()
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
            } = go;
            let with_filter = filter.is_some();
            let mut sink = RtSink::new(tx, fault_tx, logger, counters).with_filter(filter);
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
            Some((out, drive_link.frames_sent(), setup.warnings, cost))
        })
        .map_err(|e| SessionError::Thread(format!("starting the control thread: {e}")))?;
    let _ = ready_rx.recv_timeout(Duration::from_secs(10));
    // A session that cannot reach the go: the control thread and the logger are told and joined,
    // the drive (once enabled) gets its safe stop, the bridge ends. Returns the drive's state.
    let abandon = |control: std::thread::JoinHandle<_>, logger: sink::Logger, enabled: bool| {
        let _ = go_tx.send(None);
        let _ = control.join();
        let _ = logger.join();
        let state = if enabled {
            rt.block_on(devs.drive.safe_stop())
        } else {
            None
        };
        bridge.abort();
        state
    };

    // The board link's real-time reader, before anything is enabled.
    let mut board = devs.board;
    let Some(latest) = board.take_rt_latest() else {
        abandon(control, logger, false);
        let what = "sensor-board link already in use";
        recorder.try_record(event(now_ns(), 0.0, "fault", what));
        ended(recorder, what)?;
        return Err(SessionError::Thread(what.into()));
    };

    // 6. Enable the drive.
    if let Err(e) = rt.block_on(devs.drive.enable_operation()) {
        let state = abandon(control, logger, true);
        recorder.try_record(Record::Fault(pb::Fault {
            host_time_ns: now_ns(),
            source: "drive".into(),
            code: crate::live::fault::DRIVE_FAULT,
            severity: "fatal".into(),
            message: format!("enabling the drive failed: {e}; drive left in {state:?}"),
        }));
        ended(recorder, "drive could not be enabled")?;
        return Err(devices::DeviceError::Drive(e).into());
    }

    // 7. First feedback: a few SYNCs until the drive's TPDOs and a board sample are in (in lock-step
    //    each steps the plant once at zero torque), so the first cycle does not see "no data".
    let board_latest = |b: &leg_drivers::sensor_board::link::SensorBoardLink| b.latest().is_some();
    let primed = rt.block_on(async {
        let until = tokio::time::Instant::now() + Duration::from_secs(2);
        while tokio::time::Instant::now() < until {
            if cells.feedback_count.load(Ordering::Acquire) > 0 && board_latest(&board) {
                return true;
            }
            let _ = devs
                .master
                .try_send(leg_drivers::canopen::sync::SyncProducer::frame());
            let _ = devs.drive.cyclic().send_rpdo(
                leg_drivers::cia402::Command::EnableOperation.controlword(),
                0,
            );
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        false
    });
    // Let the answers to the priming SYNCs arrive, so lock-step counting starts from a quiet bus;
    // set-points keep coming so the drive's own deadline (0x1400:05) stays satisfied.
    for _ in 0..4 {
        let _ = devs.drive.cyclic().send_rpdo(
            leg_drivers::cia402::Command::EnableOperation.controlword(),
            0,
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    // 8. Logger: the recording of every stream from here on.
    let (tx, rx) = crossbeam_channel::bounded(16_384);
    let (fault_tx, fault_rx) = crossbeam_channel::bounded(4);
    let not_ready = if !primed {
        Some(format!(
            "no {} within 2 s of enabling the drive",
            if cells.feedback_count.load(Ordering::Acquire) == 0 {
                "drive feedback (TPDO)"
            } else {
                "sensor-board sample"
            }
        ))
    } else if !logger.start(sink::LoggerStart {
        rx,
        fault_rx,
        drive_rx: drive_rec_rx,
        board: sink::BoardTap {
            link: board,
            convert: Box::new(move |x| sensor_record(x, &cal, &clock)),
        },
        recorder: recorder.clone(),
        started: (now_ns(), o.spec.name.clone()),
    }) {
        Some("the logger thread ended before the experiment".to_string())
    } else {
        None
    };
    // The drive is enabled: a session that cannot go on stops it like any other fault.
    if let Some(why) = not_ready {
        let state = abandon(control, logger, true);
        let what = format!("{why}; drive left in {state:?}");
        recorder.try_record(Record::Fault(pb::Fault {
            host_time_ns: now_ns(),
            source: "session".into(),
            code: crate::live::fault::OTHER,
            severity: "fatal".into(),
            message: what.clone(),
        }));
        ended(recorder, &what)?;
        return Err(SessionError::Thread(what));
    }
    let inject_task = inject::spawn(rt, &o.injections, devs.sim.as_ref(), start_ns.clone());

    // 9. Hand over to the control thread.
    let last_sync = Arc::new(AtomicU64::new(0));
    // Lock-step: wait for the data of this cycle's own SYNC (the plant does not move meanwhile; a
    // long wait makes the cycle late, which is counted, instead of feeding it stale data).
    let wait_ns = if lockstep {
        (u64::from(stall_ms) * 1_000_000 / 2).clamp(period_ns, 50_000_000)
    } else {
        0
    };
    let drive_link = RtDrive::new(
        devs.master.clone(),
        devs.drive.cyclic(),
        cells.clone(),
        fb_out,
        last_sync.clone(),
        wait_ns,
    );
    let sensor_link = RtSensor::new(latest, cal, clock, last_sync, wait_ns);
    let t0 = Instant::now();
    let _ = go_tx.send(Some(Go {
        drive: drive_link,
        sensor: sensor_link,
        tx,
        fault_tx,
        logger: logger.thread(),
        filter,
    }));
    let joined = control.join();
    // 10. Whatever happened: the drive's safe stop by SDO right away.
    let drive_state = rt.block_on(devs.drive.safe_stop());
    // An EMCY that arrived after the last cycle (e.g. behind the Fault statusword that ended it).
    if let Some(code) = cells.take_emcy() {
        recorder.try_record(sink::emcy_event(
            now_ns(),
            0.0,
            code,
            "after the last cycle",
        ));
    }
    let wall_s = t0.elapsed().as_secs_f64();
    if let Some(t) = inject_task {
        t.abort();
    }
    // The bridge's end closes the drive-record queue; the logger then drains what is left of
    // every stream and ends, releasing its handle on the recorder — also when the control thread
    // panicked, so that the recording can be finished either way.
    bridge.abort();
    // Wait for the cancelled task to be dropped: with it go the master's hooks and the sender of
    // the drive-record queue.
    let _ = rt.block_on(bridge);
    let log = logger.join();
    let (outcome, frames_sent, mut rt_warnings, filter_cost) = match joined {
        Ok(Some(x)) => x,
        Ok(None) | Err(_) => {
            recorder.try_record(event(now_ns(), 0.0, "fault", "control thread panicked"));
            let _ = ended(recorder, "control thread panicked");
            return Err(SessionError::Thread("the control thread panicked".into()));
        }
    };
    let Ok(log) = log else {
        recorder.try_record(event(now_ns(), 0.0, "fault", "logger thread panicked"));
        let _ = ended(recorder, "logger thread panicked");
        return Err(SessionError::Thread("the logger thread panicked".into()));
    };
    let sensor_samples = log.sensor_samples;
    let board_stats = log.board_stats.clone().unwrap_or_default();
    let sim_drive = devs.sim.as_ref().and_then(SimBench::drive_report);
    let state_text = drive_state.map_or("unknown".to_string(), |s| s.to_string());
    // Experiment time at the end, for the events about the stop.
    let end_s = outcome.cycles as f64 * period_ns as f64 * 1e-9;
    recorder.try_record(event(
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
    // A fault whose cyclic quick stop could not be queued (a send queue the link no longer drains):
    // the stop by SDO above is what stopped the drive, and the recording says so.
    if let Some(Err(e)) = &outcome.quick_stop {
        let what = format!(
            "the quick stop by PDO was not sent ({e}); the stop by SDO followed, drive after it: {state_text}"
        );
        recorder.try_record(event(now_ns(), end_s, "quick_stop_not_sent", &what));
        rt_warnings.push(what);
    }
    let sensor_errors = board_stats.decoder.crc_errors + board_stats.decoder.framing_errors;
    recorder.try_record(event(
        now_ns(),
        0.0,
        "sensor_link",
        &format!(
            "{sensor_samples} samples; decoder {:?}; line {:?}",
            board_stats.decoder, board_stats.line
        ),
    ));
    let recorder_dropped = recorder.dropped();
    let what = match &outcome.fault {
        None => "completed".to_string(),
        Some(f) => format!("{}: {f}", f.code()),
    };
    let messages = ended(recorder, &what)?;
    drop(devs.sim);
    rt_warnings.extend(cpu_latency.warning().map(str::to_string));
    Ok(SessionReport {
        output: o.output.clone(),
        experiment: o.spec.name.clone(),
        devices: o.devices.describe(),
        dropped_cycle_records: ctl.counters.dropped.load(Ordering::Relaxed),
        recorder_dropped,
        messages,
        sensor_samples,
        sensor_errors,
        frames_sent,
        drive_feedback_messages: log.drive_messages,
        drive_state,
        sim_drive,
        rt_warnings,
        cpu_latency_us: cpu_latency.limit_us(),
        cpu_latency_cpus: cpu_latency.cpus(),
        cpus,
        wall_s,
        filter_cost,
        outcome,
    })
}
