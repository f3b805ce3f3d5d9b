//! Nothing in the control cycle allocates: a counting global allocator watches the control
//! thread while it is inside `run_experiment`'s loop (`rt::region`), during whole sessions on the
//! simulated bench through the real drivers — live state on, the online UKF or EKF on — and
//! through the fault paths that can be injected: an EMCY and a closed sensor-board line in
//! lock-step, and a recording whose writes fail; a stall and a lost drive heartbeat in real time
//! (each checked to end by its own fault,
//! with the drive stopped and the fault recorded once; daemon_sessions.rs checks the torque). Every
//! session also serves the Foxglove live view to a viewer that reads and one that hangs. Not
//! covered: a CAN link that fails under the master (no injection for it).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use leg_daemon::cli::perf_viewer::Viewers;
use leg_daemon::cli::run::{CpuLatency, DeviceArgs, io_runtime};
use leg_daemon::experiment::ExperimentSpec;
use leg_daemon::session::{SessionControl, run_session};

struct Counting;

static IN_CYCLE_ALLOCS: AtomicUsize = AtomicUsize::new(0);
static FIRST_SIZES: [AtomicUsize; 8] = [const { AtomicUsize::new(0) }; 8];

fn note(size: usize) {
    if leg_daemon::rt::region::in_cycle() {
        let n = IN_CYCLE_ALLOCS.fetch_add(1, Ordering::SeqCst);
        if let Some(slot) = FIRST_SIZES.get(n) {
            slot.store(size, Ordering::SeqCst);
        }
    }
}

// SAFETY: every method forwards to the system allocator with the caller's arguments unchanged, so
// the allocator contract is `System`'s; the counting touches only atomics and never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: forwarded as received; the caller upholds `GlobalAlloc`\'s contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn session(
    name: &str,
    mode: &str,
    estimator: &str,
    inject: &[&str],
) -> leg_daemon::session::SessionReport {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        r#"name = "{name}"
duration_s = 2.0
ramp_s = 0.4
mode = "torque"
[excitation]
kind = "multisine"
components = [{{ freq_hz = 1.0, amplitude = 0.2, phase_rad = 0.0 }}]
"#
    );
    let spec = ExperimentSpec::from_toml_str(&text, "alloc.toml").unwrap();
    let devices = DeviceArgs {
        rig: None,
        sim: true,
        drive: None,
        board: None,
        sim_mode: Some(mode.parse().unwrap()),
        seed: 5,
        no_noise: false,
        stall_limit_ms: None,
        no_live: false,
        live_prefix: Some(format!("leg-test-{}-alloc-{name}", std::process::id())),
        foxglove: Some("127.0.0.1:0".parse().unwrap()),
        rt_priority: 80,
        estimator: estimator.into(),
        params: None,
        cpu: None,
        // Not what this test is about: the machine is left to sleep when idle.
        cpu_latency_us: Some(CpuLatency::Off),
        sim_drive_velocity_unit: None,
        sim_drive_no_si_unit: false,
    };
    let mut opts = devices.template(spec, text).unwrap();
    opts.viewer = devices.start_viewer().unwrap();
    opts.output = dir.path().join(format!("{name}.mcap"));
    opts.injections = inject.iter().map(|s| s.parse().unwrap()).collect();
    // A viewer reading everything and one that stops reading after subscribing.
    let endpoint = opts.viewer.clone().unwrap();
    let viewers = Viewers::spawn(&format!("ws://{}", endpoint.local_addr()), 1, 1, &[]).unwrap();
    assert!(
        endpoint.wait_for_clients(2, std::time::Duration::from_secs(10)),
        "the viewers did not connect"
    );
    let rt = io_runtime(80).unwrap();
    let report = run_session(&opts, rt.handle(), &SessionControl::default()).unwrap();
    let seen = viewers.finish().unwrap();
    assert!(seen.iter().any(|v| !v.hung && v.messages > 100), "{seen:?}");
    // The recording is complete and readable, with every stream the logger writes — or, when
    // writing it failed, recoverable up to the failure.
    let file = match &report.recording_error {
        None => opts.output.clone(),
        Some(_) => {
            let fixed = dir.path().join(format!("{name}-recovered.mcap"));
            let tmp = leg_recorder::writer::temp_path(&opts.output);
            leg_recorder::recover::recover(&tmp, &fixed, false).unwrap();
            fixed
        }
    };
    let rec = leg_recorder::reader::Session::load(&file).unwrap();
    assert!(!rec.drive.is_empty() && !rec.sensors.is_empty() && !rec.torque.is_empty());
    assert!(!rec.estimates.is_empty());
    if report.outcome.fault.is_some() && report.recording_error.is_none() {
        assert_eq!(rec.faults.len(), 1, "the fault is recorded once");
    }
    report
}

fn in_cycle_allocations() -> (usize, Vec<usize>) {
    let n = IN_CYCLE_ALLOCS.load(Ordering::SeqCst);
    let sizes = FIRST_SIZES
        .iter()
        .take(n)
        .map(|s| s.load(Ordering::SeqCst))
        .collect();
    (n, sizes)
}

#[test]
fn the_control_cycle_allocates_nothing_in_a_session_nor_on_its_fault_path() {
    // The counter works: one allocation inside a region is seen, none outside.
    {
        let _region = leg_daemon::rt::region::CycleRegion::enter();
        std::hint::black_box(Vec::<u8>::with_capacity(16));
    }
    std::hint::black_box(Vec::<u8>::with_capacity(16));
    assert_eq!(IN_CYCLE_ALLOCS.swap(0, Ordering::SeqCst), 1);

    for estimator in ["ukf", "ekf"] {
        let ok = session(&format!("clean-{estimator}"), "lockstep", estimator, &[]);
        assert!(ok.outcome.fault.is_none(), "{:?}", ok.outcome.fault);
        assert!(ok.outcome.cycles > 1500, "{} cycles", ok.outcome.cycles);
        let (n, sizes) = in_cycle_allocations();
        assert_eq!(
            n, 0,
            "{n} allocations in the cycle with the {estimator} (first sizes {sizes:?})"
        );
    }

    // The fault paths, in lock-step and in real time (stream-skew compensation on).
    for (name, mode, inject, codes) in [
        ("emcy", "lockstep", "emcy@1.0", &["emcy", "drive_fault"][..]),
        (
            "board",
            "lockstep",
            "board-close@1.0",
            &["sensor_stale"][..],
        ),
        ("stall", "realtime", "stall@1.0:60", &["stall"][..]),
        (
            "heartbeat",
            "realtime",
            "heartbeat-stop@1.0",
            &["heartbeat_lost"][..],
        ),
        (
            "recording",
            "lockstep",
            "record-error@1.0",
            &["recording"][..],
        ),
    ] {
        let r = session(name, mode, "ukf", &[inject]);
        let code = r.outcome.fault.map(|f| f.code());
        assert!(
            code.is_some_and(|c| codes.contains(&c)),
            "{inject} must end the session with {codes:?}, got {code:?}"
        );
        // Through the fault path: the simulated drive was stopped (or faulted by itself).
        let sim = r.sim_drive.as_ref().expect("simulated drive");
        assert!(
            sim.quick_stop_seen || sim.state == leg_drivers::cia402::State::Fault,
            "{inject}: {sim:?}"
        );
        let (n, sizes) = in_cycle_allocations();
        assert_eq!(
            n, 0,
            "{n} allocations in the {mode} cycle ending by {inject} (first sizes {sizes:?})"
        );
    }
}
