//! Live state from a real session: a subscriber attached while `leg_daemon::session` runs an
//! experiment on the simulated bench sees every phase, the sensor values and the end event.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use leg_daemon::cli::run::{CpuLatency, DeviceArgs, io_runtime};
use leg_daemon::experiment::ExperimentSpec;
use leg_daemon::live::{EventKind, EventSubscriber, ExperimentPhase, LiveConfig, LiveSubscriber};
use leg_daemon::session::{SessionControl, run_session};

#[test]
fn a_session_publishes_live_state_and_events() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("leg-test-{}-session", std::process::id());
    let text = r#"name = "live"
duration_s = 2.0
ramp_s = 0.4
mode = "torque"
[excitation]
kind = "multisine"
components = [{ freq_hz = 1.0, amplitude = 0.2, phase_rad = 0.0 }]
[segments]
identification_s = [0.0, 1.2]
validation_s = [1.2, 2.0]
"#;
    let spec = ExperimentSpec::from_toml_str(text, "live.toml").unwrap();
    let devices = DeviceArgs {
        rig: None,
        sim: true,
        drive: None,
        board: None,
        sim_mode: None,
        seed: 3,
        no_noise: false,
        stall_limit_ms: None,
        no_live: false,
        live_prefix: Some(prefix.clone()),
        foxglove: None,
        rt_priority: 80,
        estimator: "ukf".into(),
        params: None,
        cpu: None,
        // Not what this test is about: the machine is left to sleep when idle.
        cpu_latency_us: Some(CpuLatency::Off),
        sim_drive_velocity_unit: None,
        sim_drive_no_si_unit: false,
    };
    let mut opts = devices.template(spec, text.into()).unwrap();
    opts.output = dir.path().join("live.mcap");
    let rt = io_runtime(80).unwrap();
    let ctl = SessionControl::default();
    let handle = rt.handle().clone();
    let c2 = ctl.clone();
    let session = std::thread::spawn(move || run_session(&opts, &handle, &c2));
    // Attach once the session publishes.
    let cfg = LiveConfig::with_prefix(prefix);
    let t0 = Instant::now();
    let (sub, events) = loop {
        if let (Ok(s), Ok(e)) = (LiveSubscriber::new(&cfg), EventSubscriber::new(&cfg)) {
            break (s, e);
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no live service");
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut phases = std::collections::BTreeSet::new();
    let mut last_cycle = None;
    let mut n = 0;
    let mut kinds = Vec::new();
    let (mut se2, mut ne) = (0.0, 0usize);
    while !session.is_finished() || n == 0 {
        while let Some(s) = sub.receive().unwrap() {
            assert!(s.is_compatible());
            if let Some(c) = last_cycle {
                assert!(s.cycle >= c, "cycles go forward");
            }
            last_cycle = Some(s.cycle);
            if let Some(p) = s.experiment_phase() {
                phases.insert(p.name());
            }
            if s.phase != ExperimentPhase::Finished as u32 {
                assert!(s.q2_optical.is_finite() && s.q1_hall.is_finite() && s.gyro[2].is_finite());
                // The online UKF runs in the cycle; after 0.5 s it tracks the Hall benchmark.
                assert_eq!(s.estimate_valid, 1, "no estimate in cycle {}", s.cycle);
                if s.cycle > 500 {
                    se2 += (s.estimate_q1 - s.q1_hall).powi(2);
                    ne += 1;
                }
            }
            n += 1;
        }
        while let Some(e) = events.try_next().unwrap() {
            kinds.push(e.event_kind());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    while let Some(e) = events.try_next().unwrap() {
        kinds.push(e.event_kind());
    }
    let report = session.join().unwrap().unwrap();
    assert!(report.outcome.fault.is_none());
    assert!(n > 200, "{n} live samples received");
    let rmse_deg = (se2 / ne.max(1) as f64).sqrt().to_degrees();
    assert!(
        ne > 100 && rmse_deg < 0.5,
        "UKF q1 RMSE vs Hall {rmse_deg:.3}° over {ne} samples"
    );
    let cost = report.filter_cost.expect("the filter ran");
    assert!(cost.count() > 1000);
    for p in ["ramp_in", "identification", "validation", "ramp_out"] {
        assert!(phases.contains(p), "phase {p} not seen: {phases:?}");
    }
    assert!(
        kinds.contains(&Some(EventKind::ExperimentFinished)),
        "{kinds:?}"
    );
    assert_eq!(ctl.counters.live_failures.load(Ordering::Relaxed), 0);
}
