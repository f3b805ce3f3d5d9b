//! The guard on the early exit paths: a session that stops between its phases — the board link
//! already taken (nothing enabled), the drive enabled but never primed, a panic after the drive was
//! enabled and primed — still joins its threads, stops the drive by the safe stop once it was
//! enabled, and ends with a finished, readable recording holding the fault and the stop.

use std::path::Path;

use leg_drivers::cia402::State;
use leg_recorder::reader::Session as Recording;

use super::Session;
use crate::devices::{BoardLine, DeviceOptions, SimBench, SimMode};
use crate::experiment::ExperimentSpec;
use crate::session::{SessionControl, SessionError, SessionOptions};

/// Sessions are heavy and the thread check below counts threads by name: one at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn options(dir: &Path) -> SessionOptions {
    let text = r#"name = "early"
duration_s = 1.0
ramp_s = 0.2
mode = "torque"
[excitation]
kind = "multisine"
components = [{ freq_hz = 1.0, amplitude = 0.2, phase_rad = 0.0 }]
"#;
    SessionOptions {
        rig: leg_estimator::RigConfig::default(),
        rig_text: None,
        spec: ExperimentSpec::from_toml_str(text, "early.toml").unwrap(),
        spec_text: text.to_string(),
        devices: DeviceOptions::all_sim(SimMode::LockStep),
        output: dir.join("early.mcap"),
        overwrite: false,
        live: None,
        viewer: None,
        injections: Vec::new(),
        stall_limit_ms: None,
        rt_priority: 20,
        cpu_latency_us: None,
        estimator: None,
    }
}

/// Threads of this process named `name`.
fn threads_named(name: &str) -> usize {
    std::fs::read_dir("/proc/self/task")
        .unwrap()
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok())
        .filter(|comm| comm.trim() == name)
        .count()
}

/// The session's threads are gone, the recording finished with `fault` (its text starting so) and
/// a `stop` event.
fn assert_ended(o: &SessionOptions, fault: &str) -> Recording {
    assert_eq!(threads_named("leg-control"), 0, "control thread not joined");
    assert_eq!(threads_named("leg-logger"), 0, "logger thread not joined");
    let rec = Recording::load(&o.output).expect("a finished, readable recording");
    let faults: Vec<String> = rec
        .faults
        .iter()
        .map(|f| f.message.clone())
        .chain(
            rec.events
                .iter()
                .filter(|e| e.kind == "fault")
                .map(|e| e.detail.clone()),
        )
        .collect();
    assert_eq!(faults.len(), 1, "one fault recorded: {faults:?}");
    assert!(faults[0].starts_with(fault), "fault {faults:?}");
    assert!(rec.event("stop").is_some(), "no stop event");
    rec
}

/// The simulated drive's state, and whether it went through Quick stop active.
fn drive_end(sim: &SimBench) -> (State, bool) {
    let r = sim.drive_report().unwrap();
    (r.state, r.quick_stop_seen)
}

#[test]
fn a_board_link_already_taken_ends_with_the_fault_recorded_and_nothing_enabled() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let o = options(dir.path());
    let rt = tokio::runtime::Runtime::new().unwrap();
    let ctl = SessionControl::default();
    let mut s = Session::open_devices(&o, rt.handle(), &ctl).unwrap();
    let sim = s.guard.sim.take().unwrap();
    s.start_recording().unwrap();
    s.start_threads().unwrap();
    // Someone else has the real-time reader.
    let taken = s.board.as_mut().unwrap().take_rt_latest();
    assert!(taken.is_some());
    let r = s.enable_and_prime();
    assert!(
        matches!(r, Err(SessionError::BoardLinkInUse)),
        "{:?}",
        r.err()
    );
    drop(s);
    assert_ended(&o, "sensor-board link already in use");
    let (state, _) = drive_end(&sim);
    assert!(!state.torque_possible(), "drive in {state}");
}

#[test]
fn a_drive_enabled_but_never_primed_gets_the_safe_stop() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let o = options(dir.path());
    let rt = tokio::runtime::Runtime::new().unwrap();
    let ctl = SessionControl::default();
    let mut s = Session::open_devices(&o, rt.handle(), &ctl).unwrap();
    let sim = s.guard.sim.take().unwrap();
    // The board's line closed before its first sample: the drive comes up, the board never does.
    sim.board.as_ref().unwrap().control.set(BoardLine::Closed);
    s.start_recording().unwrap();
    s.start_threads().unwrap();
    let r = s.enable_and_prime();
    let Err(SessionError::NotPrimed { what, state }) = r else {
        panic!("not primed expected: {:?}", r.err());
    };
    assert_eq!(what, "sensor-board sample");
    drop(s);
    assert_ended(
        &o,
        "no sensor-board sample within 2 s of enabling the drive",
    );
    let (end, quick_stop) = drive_end(&sim);
    assert!(!end.torque_possible() && quick_stop, "drive in {end}");
    assert_eq!(state, Some(end), "the state read after the safe stop");
}

#[test]
fn a_panic_after_the_drive_was_enabled_stops_it_and_finishes_the_recording() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let o = options(dir.path());
    let rt = tokio::runtime::Runtime::new().unwrap();
    let ctl = SessionControl::default();
    let mut sim = None;
    let panicked = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut s = Session::open_devices(&o, rt.handle(), &ctl).unwrap();
        sim = s.guard.sim.take();
        s.start_recording().unwrap();
        s.start_threads().unwrap();
        let _primed = s.enable_and_prime().unwrap();
        let (state, _) = drive_end(sim.as_ref().unwrap());
        assert_eq!(state, State::OperationEnabled);
        panic!("a bug between enable and hand-over");
    }));
    assert!(panicked.is_err());
    let rec = assert_ended(&o, "the session thread panicked; drive left in Some(");
    assert_eq!(
        rec.event("stop").unwrap().detail,
        rec.events
            .iter()
            .find(|e| e.kind == "fault")
            .unwrap()
            .detail
    );
    let (end, quick_stop) = drive_end(sim.as_ref().unwrap());
    assert!(!end.torque_possible() && quick_stop, "drive in {end}");
}
