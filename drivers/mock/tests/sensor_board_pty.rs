//! End to end over a real pseudo-terminal and tokio-serial: the mocked sensor board streams ~2 s
//! of a running simulated bench at 1 kHz, with damage injected in the middle; the link must
//! deliver exactly the frames sent intact and count the rest.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use leg_drivers::sensor_board::link::DEFAULT_BAUD;
use leg_drivers::sensor_board::{LineState, LinkError, ReceivedSample, SensorBoardLink};
use leg_estimator::bench::Bench;
use leg_estimator::config::RigConfig;
use leg_mock_devices::sensor_board::{BoardClock, MockSensorBoard};

fn garbage(n: usize, seed: u64) -> Vec<u8> {
    let mut x = seed;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bench_stream_over_pty_arrives_intact_after_injected_damage() {
    let cfg = RigConfig::default();
    let mut bench = Bench::new(&cfg, 11);
    let clock = BoardClock {
        offset_us: 5_000_000,
        drift_ppm: 60.0,
    };
    let mut mock =
        MockSensorBoard::on_pty(bench.calibration(), clock).expect("mock board on a pty");
    let mut link =
        SensorBoardLink::open(mock.path(), DEFAULT_BAUD).expect("open the pty with tokio-serial");
    let received = Arc::new(AtomicUsize::new(0));
    let counter = Arc::clone(&received);
    let collector = tokio::spawn(async move {
        let mut got: Vec<ReceivedSample> = Vec::new();
        while let Some(s) = link.recv().await {
            got.push(s);
            counter.store(got.len(), Ordering::Release);
        }
        (got, link)
    });

    let mut torque = |t: f64| 0.4 * (std::f64::consts::TAU * 1.3 * t).sin();
    let mut sent = mock
        .stream_bench(&mut bench, 1000, &mut torque)
        .await
        .expect("first second");
    // Damage: line noise (with zeros), a frame cut short, noise without zeros, a flipped bit.
    mock.send_garbage(&garbage(300, 0x1234_5678))
        .await
        .expect("garbage");
    let s = bench.step(0.0).expect("step");
    let lost_a = mock.send_truncated(&s, 20).await.expect("truncated");
    mock.send_garbage(&[0x55; 40]).await.expect("garbage");
    let s = bench.step(0.0).expect("step");
    let lost_b = mock.send_bit_flipped(&s, 77).await.expect("bit flip");
    sent.extend(
        mock.stream_bench(&mut bench, 1000, &mut torque)
            .await
            .expect("second second"),
    );
    // Let the reader drain (a pty drops unread input on hang-up), then close the line.
    let drained = tokio::time::timeout(Duration::from_secs(20), async {
        while received.load(Ordering::Acquire) < sent.len() {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    })
    .await;
    assert!(
        drained.is_ok(),
        "only {} of {} frames arrived",
        received.load(Ordering::Acquire),
        sent.len()
    );
    mock.close();

    let (got, link) = tokio::time::timeout(Duration::from_secs(30), collector)
        .await
        .expect("link reports the closed line")
        .expect("collector task");
    let frames: Vec<_> = got.iter().map(|s| s.frame).collect();
    assert_eq!(frames.len(), sent.len(), "every intact frame received");
    assert_eq!(frames, sent, "received frames equal the frames sent");
    assert!(
        !frames
            .iter()
            .any(|f| f.seq == lost_a.seq || f.seq == lost_b.seq)
    );

    // The payload carries the bench's raw readings; check one against the calibration too.
    let cal = *bench.calibration();
    let last = got.last().expect("samples");
    let a = last.frame.payload.accel_m_s2();
    let want = last.frame.payload.accel_counts.map(|c| cal.accel_m_s2(c));
    for i in 0..3 {
        assert!((a[i] - want[i]).abs() <= 1e-6 * want[i].abs() + 1e-9);
    }

    let st = link.stats();
    assert_eq!(st.line, LineState::Closed);
    assert_eq!(st.decoder.frames, sent.len() as u64);
    assert_eq!(
        st.decoder.frames_missed, 2,
        "the truncated and the flipped frame"
    );
    assert_eq!(st.decoder.seq_gaps, 1);
    assert!(
        st.decoder.rejected() >= 2,
        "rejected segments: {:?}",
        st.decoder
    );
    assert!(st.decoder.resyncs >= 1);
    assert_eq!(st.stream_overflows, 0);
    assert!(st.last_rx.is_some() && st.last_frame_rx.is_some());
    assert_eq!(
        link.latest().map(|s| s.frame),
        sent.last().copied(),
        "latest() is the last sample"
    );

    // Host timing: receive times are monotonic; mapped sample times are reported for the docs.
    assert!(got.windows(2).all(|w| w[0].rx_time <= w[1].rx_time));
    let lead: Vec<f64> = got
        .iter()
        .map(|s| {
            if s.rx_time >= s.sample_time {
                s.rx_time.duration_since(s.sample_time).as_secs_f64()
            } else {
                -s.sample_time.duration_since(s.rx_time).as_secs_f64()
            }
        })
        .collect();
    let mut sorted = lead.clone();
    sorted.sort_by(f64::total_cmp);
    let pct = |q: f64| sorted[((sorted.len() - 1) as f64 * q) as usize] * 1e6;
    eprintln!(
        "pty run: {} frames, stats {:?}, drift estimate {:?} ppm (board +{} ppm), rx − mapped p1/p50/p99 {:.0}/{:.0}/{:.0} µs",
        frames.len(),
        st.decoder,
        st.board_drift_ppm,
        clock.drift_ppm,
        pct(0.01),
        pct(0.5),
        pct(0.99)
    );
}

#[tokio::test]
async fn opening_a_missing_port_names_the_path() {
    let err =
        SensorBoardLink::open("/dev/does-not-exist-leg", DEFAULT_BAUD).expect_err("must fail");
    assert!(matches!(err, LinkError::Open { .. }));
    assert!(err.to_string().contains("/dev/does-not-exist-leg"), "{err}");
}

#[tokio::test]
async fn watchdog_stats_update_on_garbage_alone_and_latest_never_blocks() {
    use leg_drivers::sensor_board::{SensorFrame, encode_frame_vec};
    use tokio::io::AsyncWriteExt;

    let (mut board, host) = tokio::io::duplex(4096);
    let link = SensorBoardLink::from_reader(host);
    assert_eq!(link.latest(), None, "nothing received yet, and no blocking");
    let f = SensorFrame {
        seq: 7,
        board_time_us: 1234,
        ..Default::default()
    };
    board
        .write_all(&encode_frame_vec(&f))
        .await
        .expect("write frame");
    // Two damaged segments and no valid frame after them.
    board
        .write_all(&[0x03, 0x11, 0x22, 0x00, 0x7F, 0x00])
        .await
        .expect("write garbage");
    let seen = tokio::time::timeout(Duration::from_secs(20), async {
        loop {
            let st = link.stats();
            if st.decoder.rejected() >= 2 {
                return st;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await
    .expect("stats reflect the garbage without waiting for another frame");
    assert_eq!(seen.decoder.frames, 1);
    assert_eq!(seen.line, LineState::Open);
    assert_eq!(link.latest().map(|s| s.frame), Some(f));
    drop(board);
    let closed = tokio::time::timeout(Duration::from_secs(20), async {
        while link.stats().line == LineState::Open {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await;
    assert!(closed.is_ok());
    assert_eq!(link.stats().line, LineState::Closed);
}
