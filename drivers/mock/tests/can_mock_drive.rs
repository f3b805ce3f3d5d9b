//! The CANopen master and CiA 402 layer against the mocked drive on the virtual bus: bring-up, every
//! CiA 402 transition, every SDO abort path, heartbeat loss, EMCY, cyclic torque with feedback.

use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use leg_drivers::can::virtual_bus::VirtualBus;
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::abort::AbortCode;
use leg_drivers::canopen::master::{Master, MasterError, MasterEvent};
use leg_drivers::canopen::nmt::NmtCommand;
use leg_drivers::canopen::pdo::COB_INVALID;
use leg_drivers::canopen::sdo::{AbortSide, SdoError};
use leg_drivers::cia402::drive::{Drive, DriveConfig, DriveError, PdoSet};
use leg_drivers::cia402::objects as od;
use leg_drivers::cia402::{Command, State};
use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_mock_devices::drive::{
    MockDrive, MockDriveConfig, MockDriveHandle, SdoFault, as_i32, spawn_mock_drive,
};

const NODE: u8 = 7;

fn node() -> NodeId {
    NodeId::new(NODE).unwrap()
}

struct Rig {
    master: Master,
    drive: Drive,
    mock: MockDriveHandle,
}

fn bus_name() -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "mock-drive-test-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

async fn rig() -> Rig {
    let name = bus_name();
    let cfg = RigConfig::default();
    let mock_port = Arc::new(VirtualBus::join(&name));
    let master_port = Arc::new(VirtualBus::join(&name));
    let mock = spawn_mock_drive(
        mock_port,
        MockDrive::new(
            MockDriveConfig::for_rig(node(), &cfg),
            Bench::with_noise(&cfg, 1, false),
        ),
    );
    // Master and mock share this test's thread, so a stall of the host delays the answer and the
    // deadline alike; 1 s leaves room for the longest stalls seen on the CI machines.
    let master = Master::new(master_port, Duration::from_secs(1));
    let mut dc = DriveConfig::new(node());
    dc.step_timeout = Duration::from_secs(1);
    dc.gear_ratio = cfg.motor.gear_ratio;
    dc.max_knee_torque_nm = cfg.limits.knee_torque_nm;
    let drive = Drive::new(master.clone(), dc);
    // Wait for the mock's boot (it leaves Not ready to switch on at once).
    for _ in 0..100 {
        if mock.with(|d| d.state()) == State::SwitchOnDisabled {
            break;
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    Rig {
        master,
        drive,
        mock,
    }
}

fn abort_of(e: &MasterError) -> Option<(AbortCode, AbortSide)> {
    match e {
        MasterError::Sdo(SdoError::Aborted { code, side, .. }) => Some((*code, *side)),
        MasterError::PdoConfig { source, .. } => abort_of(source),
        _ => None,
    }
}

#[tokio::test]
async fn bring_up_runs_cycles_with_torque_and_feedback_then_stops_disabled() {
    let mut r = rig().await;
    let id = r.drive.identity().await.unwrap();
    assert_eq!(
        id.vendor_id,
        r.mock.with(|d| as_i32(d.object(0x1018, 1).unwrap()) as u32)
    );
    let rep = r.drive.start_up().await.unwrap();
    let rated = RigConfig::default().motor.rated_torque_mnm as u32;
    assert_eq!(rep.rated_torque_mnm, rated);
    r.drive.enable_operation().await.unwrap();

    // Start-up wrote 0x6072, 0x6060 = CST and mapped the PDOs the standard way.
    let (max, mode, map) = r.mock.with(|d| {
        let map: Vec<u32> = (1..=2)
            .map(|s| as_i32(d.object(0x1A00, s).unwrap()) as u32)
            .collect();
        (
            d.object(od::MAX_TORQUE, 0).unwrap().to_vec(),
            d.object(od::MODES_OF_OPERATION, 0).unwrap()[0],
            map,
        )
    });
    assert_eq!(
        u16::from_le_bytes([max[0], max[1]]),
        rep.max_torque_permille
    );
    assert_eq!(mode as i8, od::MODE_CST);
    let std_map: Vec<u32> = PdoSet::standard(node())
        .tpdo1
        .objects
        .iter()
        .map(|o| o.entry())
        .collect();
    assert_eq!(map, std_map);
    assert_eq!(
        r.mock.with(|d| d.transitions().to_vec()),
        vec![
            (State::NotReadyToSwitchOn, State::SwitchOnDisabled),
            (State::SwitchOnDisabled, State::ReadyToSwitchOn),
            (State::ReadyToSwitchOn, State::SwitchedOn),
            (State::SwitchedOn, State::OperationEnabled),
        ]
    );

    let mut cyc = r.drive.cyclic();
    let tau = 0.3;
    let mut last_fb = None;
    for _ in 0..200 {
        let t = Instant::now();
        let sent = cyc.send_torque(tau).unwrap();
        let fb = cyc
            .wait_feedback(t, Duration::from_secs(2))
            .await
            .expect("TPDO1 after SYNC");
        assert_eq!(fb.state, State::OperationEnabled);
        last_fb = Some((fb, sent));
    }
    let (fb, sent) = last_fb.unwrap();
    let scale = cyc.scale();
    let (log, sample) = r
        .mock
        .with(|d| (d.torque_log().to_vec(), *d.last_sample().unwrap()));
    assert_eq!(log.len(), 200);
    let expected_tau = scale.permille_to_knee_nm(sent);
    assert!(
        (expected_tau - tau).abs() <= scale.rated_knee_nm() * 1e-3,
        "per-mille rounding only"
    );
    assert!(
        log.iter().all(|&x| (x - expected_tau).abs() < 1e-12),
        "drive applied the commanded torque"
    );
    assert_eq!(
        i64::from(fb.position_counts),
        sample.raw.optical_counts,
        "0x6064 is the optical encoder"
    );
    assert!(
        sample.truth.q[1] > 0.0,
        "positive knee torque moves the knee positively"
    );
    assert!(fb.position_counts > 0);
    assert!(fb.velocity > 0, "0x606C follows the knee rate");
    assert!(
        (fb.torque_nm - expected_tau).abs() < 0.01,
        "0x6077 reports the shunt torque: {}",
        fb.torque_nm
    );

    let end = r.drive.safe_stop().await;
    assert_eq!(end, Some(State::SwitchOnDisabled));
    assert!(r.mock.with(|d| {
        d.transitions()
            .contains(&(State::OperationEnabled, State::QuickStopActive))
    }));
}

async fn reach(r: &Rig, target: State) {
    use Command::*;
    let path: &[Command] = match target {
        State::SwitchOnDisabled => &[],
        State::ReadyToSwitchOn => &[Shutdown],
        State::SwitchedOn => &[Shutdown, SwitchOn],
        State::OperationEnabled | State::QuickStopActive => &[Shutdown, SwitchOn, EnableOperation],
        State::Fault => {
            r.mock.inject_fault(0x2310).await.unwrap();
            return;
        }
        other => panic!("cannot reach {other}"),
    };
    for &c in path {
        r.drive.command(c).await.unwrap();
    }
    if target == State::QuickStopActive {
        r.drive.command(QuickStop).await.unwrap();
    }
    assert_eq!(r.mock.with(|d| d.state()), target);
}

#[tokio::test]
async fn every_cia402_transition_is_commanded_and_checked() {
    let states = [
        State::SwitchOnDisabled,
        State::ReadyToSwitchOn,
        State::SwitchedOn,
        State::OperationEnabled,
        State::QuickStopActive,
        State::Fault,
    ];
    let cmds = [
        Command::Shutdown,
        Command::SwitchOn,
        Command::EnableOperation,
        Command::DisableOperation,
        Command::DisableVoltage,
        Command::QuickStop,
        Command::FaultReset,
    ];
    let mut covered = std::collections::HashSet::new();
    for from in states {
        for cmd in cmds {
            let Some(to) = cmd.target(from) else { continue };
            let r = rig().await;
            reach(&r, from).await;
            let got = r
                .drive
                .command(cmd)
                .await
                .unwrap_or_else(|e| panic!("{cmd} from {from}: {e}"));
            assert_eq!(got, to, "{cmd} from {from}");
            assert_eq!(r.mock.with(|d| d.state()), to);
            covered.insert((from, to));
        }
    }
    // CiA 402 transitions 2–12, 15, 16 (13/14, the fault reaction, by injection in `reach`).
    for t in [
        (State::SwitchOnDisabled, State::ReadyToSwitchOn),
        (State::ReadyToSwitchOn, State::SwitchedOn),
        (State::SwitchedOn, State::OperationEnabled),
        (State::OperationEnabled, State::SwitchedOn),
        (State::SwitchedOn, State::ReadyToSwitchOn),
        (State::ReadyToSwitchOn, State::SwitchOnDisabled),
        (State::OperationEnabled, State::ReadyToSwitchOn),
        (State::OperationEnabled, State::SwitchOnDisabled),
        (State::SwitchedOn, State::SwitchOnDisabled),
        (State::OperationEnabled, State::QuickStopActive),
        (State::QuickStopActive, State::SwitchOnDisabled),
        (State::Fault, State::SwitchOnDisabled),
        (State::QuickStopActive, State::OperationEnabled),
    ] {
        assert!(covered.contains(&t), "transition {:?} not exercised", t);
    }
}

#[tokio::test]
async fn enable_from_fault_resets_first() {
    let r = rig().await;
    reach(&r, State::OperationEnabled).await;
    r.mock.inject_fault(0x7121).await.unwrap();
    r.drive.enable_operation().await.unwrap();
    let tr = r.mock.with(|d| d.transitions().to_vec());
    assert!(tr.contains(&(State::FaultReactionActive, State::Fault)));
    assert!(tr.contains(&(State::Fault, State::SwitchOnDisabled)));
    assert_eq!(
        tr.last(),
        Some(&(State::SwitchedOn, State::OperationEnabled))
    );
}

#[tokio::test]
async fn a_drive_that_never_enables_names_the_state_it_reached() {
    for (stuck, name) in [
        (State::SwitchedOn, "Switched on"),
        (State::SwitchOnDisabled, "Switch on disabled"),
        (State::ReadyToSwitchOn, "Ready to switch on"),
    ] {
        let r = rig().await;
        r.mock.with(|d| d.refuse_leaving(Some(stuck)));
        let e = r.drive.enable_operation().await.unwrap_err();
        match &e {
            DriveError::TransitionTimeout { reached, .. } => assert_eq!(*reached, stuck),
            other => panic!("unexpected {other}"),
        }
        let msg = e.to_string();
        assert!(msg.contains(&format!("\"{name}\"")), "{msg}");
    }
}

#[tokio::test]
async fn a_fault_during_a_step_reports_the_error_code() {
    let r = rig().await;
    reach(&r, State::SwitchedOn).await;
    r.mock.with(|d| d.refuse_leaving(Some(State::SwitchedOn)));
    let drive = r.drive.clone();
    let step = tokio::spawn(async move { drive.command(Command::EnableOperation).await });
    tokio::time::sleep(Duration::from_millis(50)).await;
    r.mock.inject_fault(0x4310).await.unwrap();
    let e = step.await.unwrap().unwrap_err();
    assert!(matches!(e, DriveError::Faulted { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("0x4310") && msg.contains("excess drive temperature"),
        "{msg}"
    );
    // From Fault, commands other than fault reset are refused with the cause.
    let e = r.drive.command(Command::SwitchOn).await.unwrap_err();
    assert!(matches!(e, DriveError::Faulted { .. }), "{e}");
    r.drive.command(Command::FaultReset).await.unwrap();
    let e = r.drive.command(Command::SwitchOn).await.unwrap_err();
    assert!(
        matches!(
            e,
            DriveError::NotApplicable {
                state: State::SwitchOnDisabled,
                ..
            }
        ),
        "{e}"
    );
}

#[tokio::test]
async fn server_abort_paths_are_decoded() {
    let r = rig().await;
    let (m, n) = (&r.master, node());
    let cases: Vec<(MasterError, AbortCode)> = vec![
        (
            m.sdo_upload(n, 0x5555, 0).await.unwrap_err(),
            AbortCode::NO_OBJECT,
        ),
        (
            m.sdo_upload(n, 0x1018, 9).await.unwrap_err(),
            AbortCode::NO_SUBINDEX,
        ),
        (
            m.sdo_download(n, od::STATUSWORD, 0, &[0, 0])
                .await
                .unwrap_err(),
            AbortCode::READ_ONLY,
        ),
        (
            m.sdo_upload(n, 0x2000, 0).await.unwrap_err(),
            AbortCode::WRITE_ONLY,
        ),
        (
            m.sdo_download(n, od::CONTROLWORD, 0, &[0, 0, 0, 0])
                .await
                .unwrap_err(),
            AbortCode::LENGTH_TOO_HIGH,
        ),
        (
            m.sdo_download(n, od::CONTROLWORD, 0, &[0])
                .await
                .unwrap_err(),
            AbortCode::LENGTH_TOO_LOW,
        ),
        (
            m.sdo_download(n, od::MODES_OF_OPERATION, 0, &[3])
                .await
                .unwrap_err(),
            AbortCode::INVALID_VALUE,
        ),
        (
            m.sdo_download(n, od::MAX_TORQUE, 0, &5000u16.to_le_bytes())
                .await
                .unwrap_err(),
            AbortCode::VALUE_TOO_HIGH,
        ),
    ];
    for (e, code) in cases {
        assert_eq!(abort_of(&e), Some((code, AbortSide::Server)), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains(code.description().unwrap()) && msg.contains("by the drive"),
            "{msg}"
        );
    }

    // PDO mapping rules of CiA 301.
    let tpdo = 0x1800u16;
    let map = 0x1A00u16;
    let cob = u32::from(n.tpdo(1));
    m.sdo_download(n, tpdo, 1, &cob.to_le_bytes())
        .await
        .unwrap(); // valid
    let e = m.sdo_download(n, map, 0, &[0]).await.unwrap_err();
    assert_eq!(
        abort_of(&e).map(|x| x.0),
        Some(AbortCode::UNSUPPORTED_ACCESS),
        "mapping a valid PDO: {e}"
    );
    m.sdo_download(n, tpdo, 1, &(cob | COB_INVALID).to_le_bytes())
        .await
        .unwrap();
    m.sdo_download(n, map, 0, &[0]).await.unwrap();
    let e = m
        .sdo_download(n, map, 1, &0x1008_0020u32.to_le_bytes())
        .await
        .unwrap_err();
    assert_eq!(
        abort_of(&e).map(|x| x.0),
        Some(AbortCode::NOT_MAPPABLE),
        "{e}"
    );
    for s in 1..=3u8 {
        m.sdo_download(n, map, s, &0x6064_0020u32.to_le_bytes())
            .await
            .unwrap();
    }
    let e = m.sdo_download(n, map, 0, &[3]).await.unwrap_err();
    assert_eq!(
        abort_of(&e).map(|x| x.0),
        Some(AbortCode::PDO_TOO_LONG),
        "{e}"
    );
    m.nmt(NmtCommand::Start, Some(n)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    let e = m.sdo_download(n, map, 0, &[1]).await.unwrap_err();
    assert_eq!(
        abort_of(&e).map(|x| x.0),
        Some(AbortCode::DEVICE_STATE),
        "PDO config while operational: {e}"
    );

    // A manufacturer code is still reported with its number.
    r.mock
        .with(|d| d.set_sdo_fault(SdoFault::AbortAll(AbortCode(0x0800_0020))));
    let e = m.sdo_upload(n, od::STATUSWORD, 0).await.unwrap_err();
    assert_eq!(
        abort_of(&e),
        Some((AbortCode::CANNOT_TRANSFER, AbortSide::Server))
    );
    assert!(e.to_string().contains("0x08000020"));
}

#[tokio::test]
async fn pdo_configuration_errors_name_the_failing_step() {
    let r = rig().await;
    r.master.nmt(NmtCommand::Start, Some(node())).await.unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    let e = r
        .master
        .configure_pdo(node(), &PdoSet::standard(node()).tpdo1)
        .await
        .unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("invalidate the PDO COB-ID") && msg.contains("present device state"),
        "{msg}"
    );
}

#[tokio::test]
async fn client_abort_paths_timeout_command_toggle_and_length() {
    let r = rig().await;
    let (m, n) = (&r.master, node());
    let cases = [
        (SdoFault::Silent, AbortCode::TIMEOUT),
        (SdoFault::BadCommand, AbortCode::BAD_COMMAND),
        (SdoFault::WrongToggle, AbortCode::TOGGLE_BIT),
        (SdoFault::ShortSize, AbortCode::LENGTH_TOO_HIGH),
    ];
    for (fault, code) in cases {
        r.mock.with(|d| d.set_sdo_fault(fault));
        let e = m.sdo_upload(n, od::DEVICE_NAME, 0).await.unwrap_err();
        assert_eq!(
            abort_of(&e),
            Some((code, AbortSide::Client)),
            "{fault:?}: {e}"
        );
        assert!(e.to_string().contains("by the master"));
    }
    // After the faults the same client works again.
    r.mock.with(|d| d.set_sdo_fault(SdoFault::None));
    let name = m.sdo_upload(n, od::DEVICE_NAME, 0).await.unwrap();
    assert_eq!(name, b"leg mock CiA 402 drive");
}

#[tokio::test]
async fn segmented_transfers_both_ways() {
    let r = rig().await;
    let (m, n) = (&r.master, node());
    let blob: Vec<u8> = (0..40u8).map(|i| i.wrapping_mul(37)).collect();
    m.sdo_download(n, 0x2001, 0, &blob).await.unwrap();
    assert_eq!(m.sdo_upload(n, 0x2001, 0).await.unwrap(), blob);
    assert_eq!(r.mock.with(|d| d.object(0x2001, 0).unwrap().to_vec()), blob);
}

#[tokio::test]
async fn heartbeat_loss_is_detected_after_the_timeout() {
    let mut r = rig().await;
    let mut events = r.master.subscribe();
    r.drive.start_up().await.unwrap();
    let timeout = r.drive.config().heartbeat_timeout;
    // Wait for a heartbeat in operational state.
    let t0 = Instant::now();
    while r.master.heartbeat_state(node()) != Some(leg_drivers::canopen::nmt::NmtState::Operational)
    {
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "no operational heartbeat"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    r.mock.with(|d| d.stop_heartbeat());
    let stopped = Instant::now();
    let lost = loop {
        match tokio::time::timeout(Duration::from_secs(5), events.recv())
            .await
            .expect("loss reported")
            .unwrap()
        {
            MasterEvent::HeartbeatLost(l) => break l,
            _ => continue,
        }
    };
    assert_eq!(lost.node, node());
    assert!(lost.silent_for >= timeout, "{:?}", lost.silent_for);
    assert!(
        stopped.elapsed() + r.drive.config().heartbeat_period_ms as u32 * Duration::from_millis(1)
            >= timeout
    );
}

#[tokio::test]
async fn emcy_is_decoded_and_the_drive_reports_fault_in_its_tpdo() {
    let mut r = rig().await;
    let mut events = r.master.subscribe();
    r.drive.start_up().await.unwrap();
    r.drive.enable_operation().await.unwrap();
    let cyc = r.drive.cyclic();
    r.mock.inject_fault(0x2310).await.unwrap();
    let (n, emcy) = loop {
        match tokio::time::timeout(Duration::from_secs(5), events.recv())
            .await
            .expect("EMCY")
            .unwrap()
        {
            MasterEvent::Emergency { node, emcy, .. } => break (node, emcy),
            _ => continue,
        }
    };
    assert_eq!(n, node());
    assert_eq!(emcy.code, 0x2310);
    assert!(emcy.to_string().contains("over-current"));
    let mut cyc = cyc;
    let t = Instant::now();
    cyc.send_torque(0.5).unwrap();
    let fb = cyc.wait_feedback(t, Duration::from_secs(2)).await.unwrap();
    assert_eq!(fb.state, State::Fault);
    assert_eq!(
        r.mock.with(|d| *d.torque_log().last().unwrap()),
        0.0,
        "no torque in Fault"
    );
}

/// The drive's own watchdog: with RPDO1 deadline monitoring (0x1400:05) configured by start-up, a
/// drive whose set-points stop (host crashed, frozen or unplugged) faults by itself, sends EMCY
/// 0x8250 and removes torque — whatever the host does next.
#[tokio::test]
async fn rpdo_deadline_stops_the_motor_when_set_points_stop() {
    let name = bus_name();
    let cfg = RigConfig::default();
    let mock = spawn_mock_drive(
        Arc::new(VirtualBus::join(&name)),
        MockDrive::new(
            MockDriveConfig::for_rig(node(), &cfg),
            Bench::with_noise(&cfg, 1, false),
        ),
    );
    let master = Master::new(
        Arc::new(VirtualBus::join(&name)),
        Duration::from_millis(300),
    );
    let mut events = master.subscribe();
    let mut dc = DriveConfig::new(node());
    dc.gear_ratio = cfg.motor.gear_ratio;
    dc.max_knee_torque_nm = cfg.limits.knee_torque_nm;
    // Long enough that a stall of this VM between two 5 ms set-points cannot trip it.
    dc.rpdo_timeout_ms = 250;
    let mut drive = Drive::new(master.clone(), dc);
    tokio::time::sleep(Duration::from_millis(20)).await;
    drive.start_up().await.unwrap();
    assert_eq!(
        mock.with(|d| d.object(0x1400, 5).map(as_i32)),
        Some(250),
        "start-up writes the RPDO1 deadline"
    );
    drive.enable_operation().await.unwrap();
    let cyc = drive.cyclic();
    let mut stopped = Instant::now();
    for _ in 0..20 {
        cyc.send_torque(0.3).unwrap();
        stopped = Instant::now();
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert_eq!(mock.with(|d| d.state()), State::OperationEnabled);
    // Set-points stop. Within the deadline (plus a margin for the scheduler) the drive faults.
    let emcy = tokio::time::timeout(Duration::from_secs(2), async {
        loop {
            if let Ok(MasterEvent::Emergency { emcy, .. }) = events.recv().await
                && !emcy.is_reset()
            {
                return emcy.code;
            }
        }
    })
    .await
    .expect("an EMCY");
    let after = stopped.elapsed();
    assert_eq!(emcy, leg_mock_devices::drive::EMCY_RPDO_TIMEOUT);
    // Counted from the drive's receipt of the last set-point, which is after its sending.
    assert!(
        after >= Duration::from_millis(249),
        "fired early: {after:?}"
    );
    assert_eq!(mock.with(|d| d.state()), State::Fault);
    // A SYNC now steps the plant with zero torque.
    master
        .try_send(leg_drivers::canopen::sync::SyncProducer::frame())
        .unwrap();
    tokio::time::sleep(Duration::from_millis(20)).await;
    assert_eq!(mock.with(|d| d.torque_log().last().copied()), Some(0.0));
}
