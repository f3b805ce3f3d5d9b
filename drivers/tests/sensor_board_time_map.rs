//! Accuracy of the board-time → host-time mapper under simulated drift and receive jitter.
//! The figures printed here (`cargo test -p leg-drivers --test sensor_board_time_map -- --nocapture`)
//! are the ones quoted in docs/protocol-sensor-board.md.

use leg_drivers::sensor_board::TimeMapper;

/// SplitMix64: a tiny deterministic generator, enough for test noise.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn exp(&mut self, mean: f64) -> f64 {
        -mean * (1.0 - self.uniform()).ln()
    }
}

struct Scenario {
    name: &'static str,
    drift_ppm: f64,
    jitter_mean_s: f64,
    /// Probability per frame that the host stalls, and the stall length range [s].
    stall_prob: f64,
    stall_s: (f64, f64),
    /// Host sees data only at polling instants of this period (USB full speed: 1 ms); 0 = off.
    poll_s: f64,
}

struct Outcome {
    warmup_max_us: f64,
    rms_us: f64,
    p99_us: f64,
    max_us: f64,
    raw_rx_mean_us: f64,
    raw_rx_max_us: f64,
    drift_err_ppm: f64,
}

const BASE_LATENCY_S: f64 = 0.000_5;
/// Errors are reported separately for the first seconds (0.2 s … WARMUP_S) and after.
const WARMUP_S: f64 = 5.0;

fn run(sc: &Scenario, seed: u64) -> Outcome {
    let mut rng = Rng(seed);
    let mut m = TimeMapper::default();
    let rate = 1000.0;
    let n = 60_000u64;
    let board_offset_us = 12_345_678u64;
    let host_offset_s = 1000.0;
    let mut stall_until = f64::NEG_INFINITY;
    let mut errs = Vec::new();
    let mut warmup_max_us = 0.0f64;
    let (mut raw_sum, mut raw_max, mut raw_n) = (0.0, 0.0f64, 0.0);
    for k in 0..n {
        // The board samples on its own clock (every 1 ms of board time); t is the true sample
        // instant in host time.
        let board_us = board_offset_us + k * (1e6 / rate) as u64;
        let t = k as f64 / rate / (1.0 + sc.drift_ppm * 1e-6);
        let mut rx = t + BASE_LATENCY_S + rng.exp(sc.jitter_mean_s);
        if rng.uniform() < sc.stall_prob {
            stall_until = rx + sc.stall_s.0 + rng.uniform() * (sc.stall_s.1 - sc.stall_s.0);
        }
        rx = rx.max(stall_until); // frames received during a stall come out when it ends
        if sc.poll_s > 0.0 {
            rx = (rx / sc.poll_s).ceil() * sc.poll_s;
        }
        let host = host_offset_s + (rx * 1e6).round() * 1e-6; // µs host timestamps
        m.observe(board_us, host);
        if (0.2..WARMUP_S).contains(&t) {
            let truth = host_offset_s + t + BASE_LATENCY_S;
            let est = m.map(board_us).unwrap_or(f64::NAN);
            warmup_max_us = warmup_max_us.max((est - truth).abs() * 1e6);
        }
        if t >= WARMUP_S {
            let truth = host_offset_s + t + BASE_LATENCY_S;
            let est = m.map(board_us).unwrap_or(f64::NAN);
            errs.push((est - truth).abs() * 1e6);
            let raw = (host - truth) * 1e6;
            raw_sum += raw;
            raw_max = raw_max.max(raw);
            raw_n += 1.0;
        }
    }
    let drift_err_ppm = (m.board_drift_ppm().unwrap_or(f64::NAN) - sc.drift_ppm).abs();
    let rms_us = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    errs.sort_by(f64::total_cmp);
    let p99_us = errs[errs.len() * 99 / 100];
    let max_us = errs.last().copied().unwrap_or(f64::NAN);
    Outcome {
        warmup_max_us,
        rms_us,
        p99_us,
        max_us,
        raw_rx_mean_us: raw_sum / raw_n,
        raw_rx_max_us: raw_max,
        drift_err_ppm,
    }
}

#[test]
fn mapper_error_under_drift_jitter_and_stalls() {
    let scenarios = [
        Scenario {
            name: "40 ppm, jitter exp(200 µs)",
            drift_ppm: 40.0,
            jitter_mean_s: 200e-6,
            stall_prob: 0.0,
            stall_s: (0.0, 0.0),
            poll_s: 0.0,
        },
        Scenario {
            name: "-150 ppm, jitter exp(1 ms)",
            drift_ppm: -150.0,
            jitter_mean_s: 1e-3,
            stall_prob: 0.0,
            stall_s: (0.0, 0.0),
            poll_s: 0.0,
        },
        Scenario {
            name: "40 ppm, exp(300 µs) + 0.2 % stalls 5-60 ms",
            drift_ppm: 40.0,
            jitter_mean_s: 300e-6,
            stall_prob: 0.002,
            stall_s: (0.005, 0.060),
            poll_s: 0.0,
        },
        Scenario {
            name: "25 ppm, USB 1 ms polling + exp(300 µs) + 0.2 % stalls 5-60 ms",
            drift_ppm: 25.0,
            jitter_mean_s: 300e-6,
            stall_prob: 0.002,
            stall_s: (0.005, 0.060),
            poll_s: 1e-3,
        },
    ];
    println!(
        "| scenario | max error 0.2-5 s | RMS error 5-60 s | p99 | max | raw receive-time error mean / max | drift error at 60 s |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (i, sc) in scenarios.iter().enumerate() {
        let o = run(sc, 0xC0FFEE + i as u64);
        println!(
            "| {} | {:.0} µs | {:.1} µs | {:.1} µs | {:.1} µs | {:.0} µs / {:.0} µs | {:.3} ppm |",
            sc.name,
            o.warmup_max_us,
            o.rms_us,
            o.p99_us,
            o.max_us,
            o.raw_rx_mean_us,
            o.raw_rx_max_us,
            o.drift_err_ppm
        );
        // Bounds far below the raw receive-time error, loose enough for any seed.
        assert!(
            o.warmup_max_us < 1000.0,
            "{}: warm-up error {:.0} µs",
            sc.name,
            o.warmup_max_us
        );
        // With receive times quantized to a polling period the envelope is a staircase: the
        // error is bounded by the period instead (see the docs).
        let bound_us = if sc.poll_s > 0.0 {
            1.5 * sc.poll_s * 1e6
        } else {
            100.0
        };
        assert!(
            o.max_us < bound_us,
            "{}: max error {:.1} µs",
            sc.name,
            o.max_us
        );
        assert!(
            sc.poll_s > 0.0 || o.rms_us < 0.2 * o.raw_rx_mean_us,
            "{}: RMS {:.1} µs",
            sc.name,
            o.rms_us
        );
        assert!(
            sc.poll_s > 0.0 || o.drift_err_ppm < 2.0,
            "{}: drift error {:.2} ppm",
            sc.name,
            o.drift_err_ppm
        );
    }
}
