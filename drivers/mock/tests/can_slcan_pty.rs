//! The SLCAN transport through a real tty (tokio-serial on the device side of a pty): with an
//! acknowledging adapter (CR after commands, `z` after frames, BEL on errors) and with the mocked
//! drive as a silent peer.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use leg_drivers::can::fd_stream::FdStream;
use leg_drivers::can::slcan::{PeerKind, SlcanTransport};
use leg_drivers::can::{CanFrame, CanSpec, CanTransport};
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::master::Master;
use leg_drivers::cia402::State;
use leg_drivers::cia402::drive::{Drive, DriveConfig};
use leg_drivers::pty::open_raw_pty;
use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_mock_devices::drive::{MockDrive, MockDriveConfig, spawn_mock_drive};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

#[tokio::test]
async fn acknowledging_adapter_on_a_tty() {
    let pty = open_raw_pty().unwrap();
    let mut adapter = FdStream::new(pty.controller).unwrap();
    // Emulated CANable: CR for commands, `z\r` for transmitted frames, echo a reply frame, BEL for `X`.
    let emu = tokio::spawn(async move {
        let mut line = Vec::new();
        let mut buf = [0u8; 128];
        let mut lines = Vec::new();
        loop {
            let n = adapter.read(&mut buf).await.unwrap();
            if n == 0 {
                break;
            }
            for &b in &buf[..n] {
                if b != b'\r' {
                    line.push(b);
                    continue;
                }
                let l = String::from_utf8(std::mem::take(&mut line)).unwrap();
                let reply: &[u8] = match l.as_bytes().first() {
                    Some(b't') => b"z\rt5811AA0001\r",
                    Some(b'X') => b"\x07",
                    _ => b"\r",
                };
                adapter.write_all(reply).await.unwrap();
                lines.push(l);
                if lines.len() == 4 {
                    return (lines, adapter);
                }
            }
        }
        (lines, adapter)
    });
    let spec: CanSpec = format!("slcan:{}@115200", pty.path.display())
        .parse()
        .unwrap();
    let CanSpec::Slcan { port, baud } = &spec else {
        panic!()
    };
    let t = SlcanTransport::open_serial(port, *baud, 500_000)
        .await
        .unwrap();
    assert_eq!(t.peer(), PeerKind::Acknowledging);
    t.send(CanFrame::new(0x601, &[0x40]).unwrap())
        .await
        .unwrap();
    let got = tokio::time::timeout(Duration::from_secs(5), t.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(got.frame, CanFrame::new(0x581, &[0xAA]).unwrap());
    assert_eq!(got.device_time_ms, Some(1), "adapter timestamp kept");
    let (lines, _adapter) = emu.await.unwrap();
    assert_eq!(
        lines,
        vec![
            "C".to_string(),
            "S6".into(),
            "O".into(),
            "t601140".to_string()
        ]
    );
    let st = t.stats();
    assert!(st.acks.load(Ordering::Relaxed) >= 3);
    assert_eq!(st.transmit_acks.load(Ordering::Relaxed), 1);
    drop(pty.device);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn master_brings_up_the_mock_drive_through_the_serial_port_path() {
    let pty = open_raw_pty().unwrap();
    let rig = RigConfig::default();
    let node = NodeId::new(4).unwrap();
    let mock_link =
        SlcanTransport::without_setup(FdStream::new(pty.controller).unwrap(), "mock".into());
    let mock = spawn_mock_drive(
        Arc::new(mock_link),
        MockDrive::new(
            MockDriveConfig::for_rig(node, &rig),
            Bench::with_noise(&rig, 3, true),
        ),
    );
    let spec: CanSpec = format!("slcan:{}", pty.path.display()).parse().unwrap();
    let link = leg_drivers::can::open(&spec).await.unwrap();
    let master = Master::new(link, Duration::from_millis(500));
    let mut drive = Drive::new(master, DriveConfig::new(node));
    drive.start_up().await.unwrap();
    drive.enable_operation().await.unwrap();
    let mut cyc = drive.cyclic();
    for _ in 0..100 {
        let t = Instant::now();
        cyc.send_torque(0.2).unwrap();
        let fb = cyc
            .wait_feedback(t, Duration::from_secs(3))
            .await
            .expect("feedback");
        assert_eq!(fb.state, State::OperationEnabled);
    }
    let fb = cyc.feedback().unwrap();
    let sample = *mock.with(|d| d.last_sample().copied()).as_ref().unwrap();
    assert_eq!(i64::from(fb.position_counts), sample.raw.optical_counts);
    assert_eq!(drive.safe_stop().await, Some(State::SwitchOnDisabled));
    drop(pty.device);
}
