//! The control loop against in-process fake devices stepping a simulated bench in lock-step: normal
//! completion, clamping, and every fault path ending with torque zero in the faulting cycle and exactly one
//! quick stop. Timing assertions are behavioural (no drift, stalls fault), never absolute latencies.

use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;

use leg_daemon::control::cycle::{
    CycleHook, CycleRecord, CycleSink, LoopConfig, NoHook, Phase, StopFlag, run_experiment,
};
use leg_daemon::control::links::{DriveFeedback, DriveLink, LinkError, SensorLink, SensorReading};
use leg_daemon::experiment::ExperimentSpec;
use leg_daemon::experiment::control::KneeController;
use leg_daemon::rt::clock::now_ns;
use leg_daemon::safety::{FaultCause, SafetyConfig, SafetyLayer, StopReason};
use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;

const MS: u64 = 1_000_000;

struct Plant {
    bench: Bench,
    torques: Vec<f64>,
    quick_stops: u32,
    quick_stop_fails: bool,
    heartbeat_dies_at: Option<u64>,
    emcy_at: Option<u64>,
    syncs: u64,
}

type Shared = Rc<RefCell<Plant>>;

struct FakeDrive(Shared);
struct FakeSensor(Shared);

impl DriveLink for FakeDrive {
    fn sync(&mut self, now: u64) -> DriveFeedback {
        let mut p = self.0.borrow_mut();
        p.syncs += 1;
        let s = p.bench.state();
        let dead = p.heartbeat_dies_at.is_some_and(|k| p.syncs >= k);
        DriveFeedback {
            q2_rad: s.q[1],
            qd2_rad_s: s.qd[1],
            statusword: 0x0237,
            heartbeat_age_ns: if dead { 10_000 * MS } else { 5 * MS },
            emcy_code: p.emcy_at.filter(|&k| p.syncs == k).map(|_| 0x2310),
            rx_ns: now,
            ..DriveFeedback::default()
        }
    }
    fn send_torque(&mut self, nm: f64) -> Result<(), LinkError> {
        let mut p = self.0.borrow_mut();
        p.torques.push(nm);
        p.bench
            .step(nm)
            .map_err(|_| LinkError::Unavailable("bench"))?;
        Ok(())
    }
    fn quick_stop(&mut self) -> Result<(), LinkError> {
        let mut p = self.0.borrow_mut();
        p.quick_stops += 1;
        if p.quick_stop_fails {
            return Err(LinkError::Unavailable("fake transmit queue"));
        }
        Ok(())
    }
}

impl SensorLink for FakeSensor {
    fn latest(&mut self) -> Option<SensorReading> {
        let s = self.0.borrow().bench.state();
        Some(SensorReading {
            q1_hall_rad: s.q[0],
            q2_hall_rad: s.q[1],
            gyro_rad_s: [0.0, 0.0, s.qd[0]],
            rx_ns: now_ns(),
            ..Default::default()
        })
    }
}

#[derive(Default)]
struct Sink {
    records: Vec<CycleRecord>,
    faults: Vec<FaultCause>,
}

impl CycleSink for Sink {
    fn cycle(&mut self, rec: &CycleRecord) {
        self.records.push(*rec);
    }
    fn fault(&mut self, _rec: &CycleRecord, cause: &FaultCause) {
        self.faults.push(*cause);
    }
}

/// Sleeps `.1` ns once, after the first served cycle at or past `.0` (a host preemption may skip the
/// target grid point itself, so `==` would sometimes never fire).
struct StallAt(u64, u64, bool);
impl CycleHook for StallAt {
    fn after_cycle(&mut self, cycle: u64) {
        if cycle >= self.0 && !self.2 {
            self.2 = true;
            std::thread::sleep(std::time::Duration::from_nanos(self.1));
        }
    }
}

fn spec(amplitude: f64, seconds: f64) -> ExperimentSpec {
    ExperimentSpec::from_toml_str(
        &format!("name='t'\nduration_s={seconds}\nramp_s=0.05\nmode='torque'\n[excitation]\nkind='multisine'\ncomponents=[{{freq_hz=2.0, amplitude={amplitude}}}]\n"),
        "t.toml",
    )
    .expect("spec")
}

struct Run {
    plant: Shared,
    sink: Sink,
    outcome: leg_daemon::control::cycle::Outcome,
}

fn run(
    amplitude: f64,
    seconds: f64,
    stall_limit_ns: u64,
    torque_limit_nm: f64,
    setup: impl FnOnce(&mut Plant),
    hook: &mut impl CycleHook,
    stop: &StopFlag,
) -> Run {
    let rig = RigConfig::default();
    let mut plant = Plant {
        bench: Bench::with_noise(&rig, 1, false),
        torques: vec![],
        quick_stops: 0,
        quick_stop_fails: false,
        heartbeat_dies_at: None,
        emcy_at: None,
        syncs: 0,
    };
    setup(&mut plant);
    let plant = Rc::new(RefCell::new(plant));
    let s = spec(amplitude, seconds);
    let ctl = KneeController::new(&s, rig.leg.params().beta(), rig.leg.gravity_m_s2);
    let mut safety_cfg = SafetyConfig::from_rig(&rig, 100 * MS, 1000 * MS, stall_limit_ns);
    safety_cfg.torque_limit_nm = torque_limit_nm;
    let mut safety = SafetyLayer::new(safety_cfg);
    let mut sink = Sink::default();
    let outcome = run_experiment(
        LoopConfig {
            period_ns: MS,
            compensate_stream_skew: false,
        },
        seconds,
        &ctl,
        &mut safety,
        &mut FakeDrive(plant.clone()),
        &mut FakeSensor(plant.clone()),
        &mut sink,
        stop,
        hook,
    );
    Run {
        plant,
        sink,
        outcome,
    }
}

fn assert_fault_path(r: &Run, code: &str) {
    let cause = r
        .outcome
        .fault
        .unwrap_or_else(|| panic!("expected a {code} fault"));
    assert_eq!(cause.code(), code, "{cause}");
    assert_eq!(r.sink.faults.len(), 1, "the fault is recorded exactly once");
    let last = r.sink.records.last().expect("records");
    assert_eq!(last.phase, Phase::Aborted);
    assert_eq!(last.commanded_nm, 0.0, "torque zero in the faulting cycle");
    let p = r.plant.borrow();
    assert_eq!(
        p.torques.last().copied(),
        Some(0.0),
        "the last command sent was zero"
    );
    assert_eq!(p.quick_stops, 1, "exactly one quick stop");
    assert_eq!(
        r.outcome.quick_stop,
        Some(if p.quick_stop_fails {
            Err(LinkError::Unavailable("fake transmit queue"))
        } else {
            Ok(())
        }),
        "the outcome says whether the link took the quick stop"
    );
}

#[test]
fn experiment_runs_to_completion_and_follows_the_grid() {
    let r = run(
        0.3,
        0.5,
        1000 * MS,
        3.0,
        |_| {},
        &mut NoHook,
        &StopFlag::default(),
    );
    assert!(r.outcome.fault.is_none(), "{:?}", r.outcome.fault);
    let recs = &r.sink.records;
    assert_eq!(recs.last().map(|x| x.phase), Some(Phase::Finished));
    assert_eq!(
        recs.last().map(|x| x.commanded_nm),
        Some(0.0),
        "ends with zero torque"
    );
    // Every grid point is either served or counted as skipped: no drift, no duplicates.
    let final_rec = recs.last().expect("records");
    let last = final_rec.cycle;
    // The experiment ends at grid point 500 (0.5 s), or at the first point served after it when the VM
    // stalled across it.
    assert!(
        last >= 500 && last - final_rec.skipped <= 500,
        "last cycle {last}"
    );
    assert_eq!(r.outcome.cycles + r.outcome.stats.skipped_cycles, last + 1);
    for w in recs.windows(2) {
        assert_eq!(w[1].cycle, w[0].cycle + 1 + w[1].skipped);
        assert!(w[1].wake_ns >= w[0].wake_ns);
    }
    // Commands equal the controller's requests (within the limit).
    assert!(recs.iter().all(|x| x.commanded_nm == x.requested_nm));
    assert_eq!(r.plant.borrow().quick_stops, 0);
    assert_eq!(r.outcome.quick_stop, None);
}

#[test]
fn torque_beyond_the_limit_is_clamped_not_faulted() {
    // 0.3 N·m requested at the peak, against a 0.2 N·m limit.
    let r = run(
        0.3,
        0.5,
        1000 * MS,
        0.2,
        |_| {},
        &mut NoHook,
        &StopFlag::default(),
    );
    assert!(r.outcome.fault.is_none(), "{:?}", r.outcome.fault);
    assert!(r.outcome.clamped_cycles > 0);
    assert!(r.plant.borrow().torques.iter().all(|t| t.abs() <= 0.2));
    assert!(r.plant.borrow().torques.iter().any(|t| t.abs() == 0.2));
}

#[test]
fn injected_stall_ends_the_experiment_through_the_fault_path() {
    let r = run(
        0.3,
        2.0,
        30 * MS,
        3.0,
        |_| {},
        &mut StallAt(100, 60 * MS, false),
        &StopFlag::default(),
    );
    assert_fault_path(&r, "stall");
    let last = r.sink.records.last().expect("records");
    assert!(last.lateness_ns >= 30 * MS);
    // The stalled grid points were skipped, not replayed.
    assert!(last.skipped >= 29, "skipped {}", last.skipped);
}

#[test]
fn heartbeat_loss_faults() {
    let r = run(
        0.3,
        2.0,
        1000 * MS,
        3.0,
        |p| p.heartbeat_dies_at = Some(200),
        &mut NoHook,
        &StopFlag::default(),
    );
    assert_fault_path(&r, "heartbeat_lost");
}

#[test]
fn a_quick_stop_the_link_refuses_is_reported_in_the_outcome() {
    // The link's transmit queue refuses the quick stop (e.g. full behind a dead link): the cycle
    // still ends with torque zero, and the outcome carries the refusal for the session to record.
    let r = run(
        0.3,
        2.0,
        1000 * MS,
        3.0,
        |p| {
            p.emcy_at = Some(150);
            p.quick_stop_fails = true;
        },
        &mut NoHook,
        &StopFlag::default(),
    );
    assert_fault_path(&r, "emcy");
    assert!(matches!(r.outcome.quick_stop, Some(Err(_))));
}

#[test]
fn emcy_faults() {
    let r = run(
        0.3,
        2.0,
        1000 * MS,
        3.0,
        |p| p.emcy_at = Some(150),
        &mut NoHook,
        &StopFlag::default(),
    );
    assert_fault_path(&r, "emcy");
}

#[test]
fn stop_request_from_another_thread_ends_the_same_way() {
    let stop = Arc::new(StopFlag::default());
    let s2 = stop.clone();
    let t = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(200));
        s2.request(StopReason::Terminate);
    });
    let r = run(0.3, 3.0, 1000 * MS, 3.0, |_| {}, &mut NoHook, &stop);
    t.join().expect("thread");
    assert_fault_path(&r, "stop");
    assert!(matches!(
        r.outcome.fault,
        Some(FaultCause::Stop(StopReason::Terminate))
    ));
}
