//! `leg drive check` against the mocked CiA 402 drive over SLCAN on a pty: a clean run, and faulted
//! runs (EMCY + fault state, heartbeat loss, a refused transition) that exit non-zero naming the
//! cause with the drive left without torque.

use std::sync::Arc;
use std::time::Duration;

use leg_drivers::can::fd_stream::FdStream;
use leg_drivers::can::slcan::SlcanTransport;
use leg_drivers::canopen::NodeId;
use leg_drivers::cia402::State;
use leg_drivers::pty::{PtyPair, open_raw_pty};
use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_mock_devices::drive::{MockDrive, MockDriveConfig, MockDriveHandle, spawn_mock_drive};

struct Setup {
    mock: Arc<MockDriveHandle>,
    spec: String,
    _pty_device: std::os::fd::OwnedFd,
}

fn setup() -> Setup {
    setup_with(|_| {})
}

/// A mock drive whose configuration `adjust` changes (its units, its object dictionary).
fn setup_with(adjust: impl FnOnce(&mut MockDriveConfig)) -> Setup {
    let PtyPair {
        controller,
        device,
        path,
    } = open_raw_pty().expect("pty");
    let rig = RigConfig::default();
    let node = NodeId::new(3).unwrap();
    let link =
        SlcanTransport::without_setup(FdStream::new(controller).unwrap(), "mock-drive-pty".into());
    let mut cfg = MockDriveConfig::for_rig(node, &rig);
    adjust(&mut cfg);
    let mock = spawn_mock_drive(
        Arc::new(link),
        MockDrive::new(cfg, Bench::with_noise(&rig, 7, false)),
    );
    Setup {
        mock: Arc::new(mock),
        spec: format!("slcan:{}", path.display()),
        _pty_device: device,
    }
}

async fn run_check(spec: &str, cycles: u32) -> std::process::Output {
    let fut = tokio::process::Command::new(env!("CARGO_BIN_EXE_leg"))
        .args([
            "drive",
            "check",
            "--can",
            spec,
            "--node",
            "3",
            "--cycles",
            &cycles.to_string(),
        ])
        // Heartbeat every 250 ms, lost after 1 s: a stall of this VM must not look like a loss.
        .args([
            "--period-ms",
            "5",
            "--torque-permille",
            "30",
            "--heartbeat-ms",
            "250",
        ])
        .kill_on_drop(true)
        .output();
    tokio::time::timeout(Duration::from_secs(60), fut)
        .await
        .expect("leg drive check finished")
        .expect("run leg")
}

/// Run `f` on the mock once it has processed `syncs` SYNCs.
fn after_syncs(
    mock: &Arc<MockDriveHandle>,
    syncs: u64,
    f: impl FnOnce(&MockDriveHandle) + Send + 'static,
) -> tokio::task::JoinHandle<()> {
    let mock = mock.clone();
    tokio::spawn(async move {
        while mock.with(|d| d.syncs()) < syncs {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        f(&mock);
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clean_run_exits_zero_after_the_cycles_and_leaves_the_drive_disabled() {
    let s = setup();
    let out = run_check(&s.spec, 60).await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(
        stdout.contains("identity 0x1018: vendor 0x000000fb"),
        "{stdout}"
    );
    assert!(stdout.contains("done: 60 cycles"), "{stdout}");
    // The units: what the rig expects, what the drive says, and the two velocities agreeing.
    assert!(
        stdout.contains(
            "drive units: 0x60A9 = 0x00b44700 (rpm); 0x608F: 4096 increments per motor revolution; 0x6091: gear ratio 51000:1000; agree with the rig"
        ),
        "{stdout}"
    );
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("velocity check:") && l.contains("agree within")),
        "{stdout}"
    );
    let (syncs, log, state, tr) = s.mock.with(|d| {
        (
            d.syncs(),
            d.torque_log().to_vec(),
            d.state(),
            d.transitions().to_vec(),
        )
    });
    assert!(syncs >= 60, "{syncs} SYNCs");
    let rig = RigConfig::default();
    let expected = 30.0 * 1e-3 * rig.motor.rated_knee_torque_nm();
    let torqued = log.iter().filter(|&&t| (t - expected).abs() < 1e-9).count();
    assert_eq!(torqued, 60, "60 cycles at 30 ‰: {log:?}");
    assert_eq!(*log.last().unwrap(), 0.0, "torque zeroed before disabling");
    assert_eq!(state, State::SwitchOnDisabled);
    assert_eq!(
        tr.last(),
        Some(&(State::SwitchedOn, State::SwitchOnDisabled))
    );
    let mode = s.mock.with(|d| d.object(0x6061, 0).unwrap()[0]);
    assert_eq!(mode, 10);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn emcy_and_fault_end_the_run_non_zero_naming_the_cause() {
    let s = setup();
    let mock = s.mock.clone();
    let inject = tokio::spawn(async move {
        while mock.with(|d| d.syncs()) < 20 {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        mock.inject_fault(0x2310).await.unwrap();
    });
    let out = run_check(&s.spec, 400).await;
    inject.await.unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a fault must fail the check");
    assert!(
        stderr.contains("EMCY 0x2310") && stderr.contains("over-current"),
        "{stderr}"
    );
    let (state, log) = s.mock.with(|d| (d.state(), d.torque_log().to_vec()));
    assert!(!state.torque_possible(), "drive left in {state}");
    assert_eq!(*log.last().unwrap(), 0.0);
    assert!(log.len() < 400, "the run stopped early");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn heartbeat_loss_ends_the_run_with_quick_stop_and_disable() {
    let s = setup();
    let h = after_syncs(&s.mock, 20, |m| m.with(|d| d.stop_heartbeat()));
    let out = run_check(&s.spec, 1000).await;
    h.await.unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("heartbeat of drive 3 lost"), "{stderr}");
    let (state, tr, log) = s
        .mock
        .with(|d| (d.state(), d.transitions().to_vec(), d.torque_log().to_vec()));
    assert_eq!(
        state,
        State::SwitchOnDisabled,
        "quick stop then disable voltage"
    );
    assert!(
        tr.contains(&(State::OperationEnabled, State::QuickStopActive)),
        "{tr:?}"
    );
    assert_eq!(*log.last().unwrap(), 0.0);
    assert!(stderr.contains("Switch on disabled"), "{stderr}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_refused_transition_names_the_state_reached() {
    let s = setup();
    s.mock
        .with(|d| d.refuse_leaving(Some(State::ReadyToSwitchOn)));
    let out = run_check(&s.spec, 10).await;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("\"Ready to switch on\"") && stderr.contains("switch on"),
        "{stderr}"
    );
    let log = s.mock.with(|d| d.torque_log().to_vec());
    assert!(
        log.iter().all(|&t| t == 0.0),
        "no torque was ever applied: {log:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_link_fails_with_an_sdo_timeout() {
    let s = setup();
    s.mock.with(|d| d.go_silent());
    let out = run_check(&s.spec, 10).await;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("SDO protocol timed out") && stderr.contains("0x1018"),
        "{stderr}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_drive_whose_0x60a9_contradicts_the_rig_is_never_enabled() {
    let s = setup_with(|c| {
        c.velocity.velocity_unit = leg_estimator::config::VelocityUnit::IncrementsPerS
    });
    let out = run_check(&s.spec, 60).await;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("a unit that is not rpm") && stderr.contains("the rig says motor rpm"),
        "{stderr}"
    );
    assert!(stderr.contains("the drive was not enabled"), "{stderr}");
    let (syncs, state) = s.mock.with(|d| (d.syncs(), d.state()));
    assert_eq!(syncs, 0, "cycles were run");
    assert_ne!(state, State::OperationEnabled);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_velocity_unit_without_0x60a9_fails_the_velocity_check() {
    let s = setup_with(|c| {
        c.velocity.velocity_unit = leg_estimator::config::VelocityUnit::IncrementsPerS;
        c.has_si_unit_velocity = false;
    });
    let out = run_check(&s.spec, 60).await;
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stdout}");
    assert!(stdout.contains("no 0x60A9"), "{stdout}");
    assert!(
        stderr.contains("velocity check:") && stderr.contains("disagree"),
        "{stderr}"
    );
    // Stopped like any other fault: without torque.
    assert_ne!(s.mock.with(|d| d.state()), State::OperationEnabled);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_factor_group_that_contradicts_the_rig_is_refused() {
    let s = setup_with(|c| c.factor_group = Some((4096, (100, 1))));
    let out = run_check(&s.spec, 20).await;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("0x6091 = 100:1") && stderr.contains("motor.gear_ratio"),
        "{stderr}"
    );
    assert_eq!(s.mock.with(|d| d.syncs()), 0, "cycles were run");
}
