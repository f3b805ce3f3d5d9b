//! Interop with a CANopen stack nobody here wrote: the master brings up a CiA 402 drive simulated by
//! Python's `canopen` (LocalNode, object dictionary built in `tests/python/can_cia402_peer.py`) on
//! python-can's `slcan` interface at the device end of a pty; the master's SLCAN transport runs on the
//! controller end. NMT start, PDO mapping by SDO, enable operation, 1000 SYNC cycles with torque and
//! position feedback, then heartbeat loss detected after the configured timeout. Fails (never skips)
//! if the Python peer cannot run.

use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use leg_drivers::can::fd_stream::FdStream;
use leg_drivers::can::slcan::SlcanTransport;
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::master::{Master, MasterEvent};
use leg_drivers::cia402::State;
use leg_drivers::cia402::drive::{Drive, DriveConfig, PdoSet};
use leg_drivers::pty::open_raw_pty;

const CYCLES: usize = 1000;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn python_canopen_drive_over_slcan_on_a_pty() {
    let pty = open_raw_pty().expect("pty pair");
    let script = leg_tests::workspace_root().join("tests/python/can_cia402_peer.py");
    let mut child = Command::new(leg_tests::python())
        .arg(&script)
        .args([
            "--port",
            pty.path.to_str().unwrap(),
            "--node",
            "5",
            "--timeout",
            "120",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the Python CiA 402 peer");
    let mut stderr = child.stderr.take().unwrap();
    let err_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let mut stdout = child.stdout.take().unwrap();
    let out_thread = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });

    let node = NodeId::new(5).unwrap();
    let stream = FdStream::new(pty.controller).unwrap();
    let link = SlcanTransport::open_stream(stream, "slcan:pty-controller".into(), 1_000_000)
        .await
        .unwrap();
    // python-can never acknowledges commands, but it writes its own set-up lines when it opens the port
    // (among them a bare CR, for its empty data-bitrate command). Depending on which side opens first,
    // that CR can land in our probe window and classify the peer as acknowledging. Either way the
    // transport does not wait for acknowledgements after set-up, so the rest of this test holds for both;
    // the classification itself is unit-tested against deterministic peers in `can::slcan`.
    eprintln!("peer classified as {:?}", link.peer());
    let stats = link.stats();
    let master = Master::new(Arc::new(link), Duration::from_millis(1000));
    let mut events = master.subscribe();

    // Wait until the peer answers SDO (Python start-up takes a moment). Its boot-up message is not
    // waited for: it may be routed by the receive task before monitoring starts, and then it is gone.
    let mut cfg = DriveConfig::new(node);
    cfg.heartbeat_period_ms = 50;
    cfg.heartbeat_timeout = Duration::from_millis(400);
    cfg.step_timeout = Duration::from_secs(3);
    let mut drive = Drive::new(master.clone(), cfg.clone());
    let t0 = Instant::now();
    let id = loop {
        if let Ok(Some(_)) = child.try_wait() {
            panic!("Python peer exited early:\n{}", err_thread.join().unwrap());
        }
        match drive.identity().await {
            Ok(id) => break id,
            Err(e) => assert!(
                t0.elapsed() < Duration::from_secs(60),
                "the Python peer never answered: {e}"
            ),
        }
    };
    assert_eq!(id.vendor_id, 0x0000_0CA1);
    assert_eq!(id.serial, 0x00C0_FFEE);
    let rep = drive.start_up().await.unwrap();
    assert_eq!(rep.rated_torque_mnm, 60);
    drive.enable_operation().await.unwrap();

    let mut cyc = drive.cyclic();
    let scale = cyc.scale();
    let mut sent = Vec::with_capacity(CYCLES);
    let mut first_pos = None;
    let mut last_pos = 0;
    for k in 0..CYCLES {
        let tau = 0.25 + 0.1 * ((k % 40) as f64 / 40.0);
        let t = Instant::now();
        sent.push(cyc.send_torque(tau).unwrap());
        let fb = cyc
            .wait_feedback(t, Duration::from_secs(3))
            .await
            .unwrap_or_else(|| panic!("no TPDO1 for cycle {k}"));
        assert_eq!(
            fb.state,
            State::OperationEnabled,
            "cycle {k}: statusword {:#06x}",
            fb.statusword
        );
        first_pos.get_or_insert(fb.position_counts);
        last_pos = fb.position_counts;
    }
    assert!(
        last_pos > first_pos.unwrap() + 1000,
        "positive torque must move the knee: {first_pos:?} → {last_pos}"
    );
    assert!((scale.permille_to_knee_nm(sent[0]) - 0.25).abs() < scale.rated_knee_nm() * 1e-3);

    // Heartbeat loss.
    while events.try_recv().is_ok() {}
    master
        .sdo_download(node, 0x2000, 0, &1u32.to_le_bytes())
        .await
        .unwrap();
    let asked = Instant::now();
    let lost = loop {
        match tokio::time::timeout(Duration::from_secs(10), events.recv())
            .await
            .expect("heartbeat loss reported")
        {
            Ok(MasterEvent::HeartbeatLost(l)) => break l,
            Ok(_) => continue,
            Err(e) => panic!("event stream: {e}"),
        }
    };
    let detected_after = asked.elapsed();
    assert_eq!(lost.node, node);
    assert!(
        lost.silent_for >= cfg.heartbeat_timeout,
        "declared lost too early: {:?}",
        lost.silent_for
    );
    // Generous bound for a preempted VM: the loss is declared once the timeout passes, not much later.
    assert!(
        lost.silent_for < cfg.heartbeat_timeout + Duration::from_secs(2),
        "late detection: {:?}",
        lost.silent_for
    );
    eprintln!(
        "heartbeat loss: silent for {:?} when declared, {:?} after the stop request",
        lost.silent_for, detected_after
    );

    let end = drive.safe_stop().await;
    assert_eq!(end, Some(State::SwitchOnDisabled));
    let _ = master
        .sdo_download(node, 0x2000, 0, &2u32.to_le_bytes())
        .await;

    let status = tokio::task::spawn_blocking(move || child.wait())
        .await
        .unwrap()
        .unwrap();
    let out = out_thread.join().unwrap();
    let err = err_thread.join().unwrap();
    assert!(status.success(), "Python peer failed ({status}):\n{err}");
    let report: serde_json::Value = serde_json::from_str(out.trim())
        .unwrap_or_else(|e| panic!("peer report {e}: {out}\n{err}"));

    // The peer saw every cycle's SYNC and the exact torque set-points.
    let torques: Vec<i64> = report["torques"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_i64().unwrap())
        .collect();
    assert!(torques.len() >= CYCLES, "peer saw {} SYNCs", torques.len());
    let sent64: Vec<i64> = sent.iter().map(|&p| i64::from(p)).collect();
    assert_eq!(
        &torques[..CYCLES],
        &sent64[..],
        "torque commands arrive unchanged"
    );
    assert_eq!(report["mode"], 10);
    assert_eq!(report["max_torque"], rep.max_torque_permille);

    // The state machine went the standard way and ended disabled.
    let tr: Vec<(String, String)> = report["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p[0].as_str().unwrap().to_string(),
                p[1].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let expect = [
        ("SWITCH_ON_DISABLED", "READY"),
        ("READY", "SWITCHED_ON"),
        ("SWITCHED_ON", "OPERATION_ENABLED"),
        ("OPERATION_ENABLED", "QUICK_STOP"),
        ("QUICK_STOP", "SWITCH_ON_DISABLED"),
    ];
    let tr_ref: Vec<(&str, &str)> = tr.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
    assert_eq!(tr_ref, expect);
    assert_eq!(report["state"], "SWITCH_ON_DISABLED");

    // PDO mapping was done the CiA 301 way and matches the standard set.
    let std_set = PdoSet::standard(node);
    let writes: Vec<(u64, u64, String)> = report["pdo_writes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| {
            (
                w[0].as_u64().unwrap(),
                w[1].as_u64().unwrap(),
                w[2].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let mut expected_writes = Vec::new();
    for pdo in [&std_set.rpdo1, &std_set.tpdo1, &std_set.tpdo2] {
        for w in pdo.configuration_writes() {
            let hex: String = w.data.iter().map(|b| format!("{b:02x}")).collect();
            expected_writes.push((u64::from(w.index), u64::from(w.subindex), hex));
        }
    }
    assert_eq!(writes, expected_writes);
    let map_of = |key: &str| -> Vec<(u64, u64, u64)> {
        report[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| {
                (
                    e[0].as_u64().unwrap(),
                    e[1].as_u64().unwrap(),
                    e[2].as_u64().unwrap(),
                )
            })
            .collect()
    };
    let std_map = |m: &leg_drivers::canopen::pdo::PdoMapping| -> Vec<(u64, u64, u64)> {
        m.objects
            .iter()
            .map(|o| (u64::from(o.index), u64::from(o.subindex), u64::from(o.bits)))
            .collect()
    };
    assert_eq!(map_of("tpdo1_map"), std_map(&std_set.tpdo1));
    assert_eq!(map_of("tpdo2_map"), std_map(&std_set.tpdo2));
    assert_eq!(map_of("rpdo1_map"), std_map(&std_set.rpdo1));
    assert_eq!(
        stats
            .invalid_lines
            .load(std::sync::atomic::Ordering::Relaxed),
        0
    );
    drop(pty.device);
}
