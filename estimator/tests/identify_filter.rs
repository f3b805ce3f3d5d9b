//! Preprocessing: Butterworth design, filtfilt, filtered central differences, decimation.

use leg_estimator::identify::diff::{central_difference, decimate, fcd, valid_range};
use leg_estimator::identify::filter::{butter_lowpass, filtfilt, lfilter, lfilter_zi};

#[test]
fn butter_matches_published_coefficients() {
    // butter(2, 0.2) as printed by MATLAB/SciPy: b = [0.0675 0.1349 0.0675], a = [1 −1.1430 0.4128].
    let tf = butter_lowpass(2, 0.2 * 500.0, 1000.0).unwrap();
    let b = [
        0.067_455_273_889_07,
        0.134_910_547_778_14,
        0.067_455_273_889_07,
    ];
    let a = [1.0, -1.142_980_502_539_9, 0.412_801_598_096_19];
    for (x, y) in tf.b.iter().zip(b) {
        assert!((x - y).abs() < 1e-9, "b {x} vs {y}");
    }
    for (x, y) in tf.a.iter().zip(a) {
        assert!((x - y).abs() < 1e-9, "a {x} vs {y}");
    }
}

#[test]
fn butter_has_unit_dc_gain_and_minus_3db_at_cutoff_for_any_order() {
    for order in 1..=8 {
        for &(fc, fs) in &[(20.0, 1000.0), (5.0, 100.0), (200.0, 1000.0)] {
            let tf = butter_lowpass(order, fc, fs).unwrap();
            let dc = tf.response(0.0).norm();
            assert!((dc - 1.0).abs() < 1e-9, "order {order}: DC gain {dc}");
            let wc = std::f64::consts::TAU * fc / fs;
            let hc = tf.response(wc).norm();
            assert!(
                (hc - 0.5f64.sqrt()).abs() < 1e-6,
                "order {order} fc {fc}: |H(fc)| = {hc}"
            );
            // Maximally flat and monotone: the gain decreases with frequency.
            let mut last = 1.0 + 1e-12;
            for i in 1..50 {
                let g = tf.response(std::f64::consts::PI * i as f64 / 50.0).norm();
                assert!(g <= last + 1e-12, "order {order}: gain not monotone");
                last = g;
            }
            // Roll-off of order·20 dB/decade: at 4·fc (when below Nyquist/2) the gain is ≤ (1/4)^order·1.5.
            if 8.0 * fc < fs {
                let g4 = tf.response(4.0 * wc).norm();
                assert!(
                    g4 < 1.5 * 0.25f64.powi(order as i32),
                    "order {order}: |H(4fc)| = {g4}"
                );
            }
        }
    }
}

#[test]
fn butter_rejects_bad_settings() {
    assert!(butter_lowpass(0, 10.0, 100.0).is_err());
    assert!(butter_lowpass(2, 60.0, 100.0).is_err());
    assert!(butter_lowpass(2, 0.0, 100.0).is_err());
}

#[test]
fn lfilter_zi_is_the_step_steady_state() {
    let tf = butter_lowpass(4, 30.0, 1000.0).unwrap();
    let zi = lfilter_zi(&tf).unwrap();
    let y = lfilter(&tf, &[1.0; 50], &zi);
    for v in y {
        assert!(
            (v - 1.0).abs() < 1e-9,
            "step response with zi starts off steady: {v}"
        );
    }
}

#[test]
fn filtfilt_is_zero_phase_with_squared_magnitude() {
    let fs = 1000.0;
    let tf = butter_lowpass(4, 20.0, fs).unwrap();
    let n = 4000;
    for &f in &[2.0, 20.0, 40.0] {
        let x: Vec<f64> = (0..n)
            .map(|k| (std::f64::consts::TAU * f * k as f64 / fs).sin())
            .collect();
        let y = filtfilt(&tf, &x).unwrap();
        let h2 = tf.response(std::f64::consts::TAU * f / fs).norm_sqr();
        // Interior only: the response is the input scaled by |H|², with no delay.
        for k in 1000..3000 {
            assert!(
                (y[k] - h2 * x[k]).abs() < 1e-6,
                "f = {f}: y = {}, |H|² x = {}",
                y[k],
                h2 * x[k]
            );
        }
    }
}

#[test]
fn filtfilt_preserves_constants_and_ramps_to_the_edges() {
    let tf = butter_lowpass(3, 10.0, 1000.0).unwrap();
    let c = filtfilt(&tf, &[2.5; 300]).unwrap();
    assert!(c.iter().all(|v| (v - 2.5).abs() < 1e-9));
    // A zero-phase unit-DC filter passes a line without lag (away from the edge transients, which
    // decay like the filter's impulse response since the padding is only 3·(order+1) samples).
    let ramp: Vec<f64> = (0..2000).map(|k| 0.001 * k as f64 - 1.0).collect();
    let y = filtfilt(&tf, &ramp).unwrap();
    for k in 500..1500 {
        assert!(
            (y[k] - ramp[k]).abs() < 1e-6,
            "ramp {} filtered to {}",
            ramp[k],
            y[k]
        );
    }
    // Near the edges the odd extension keeps the error far below zero padding's (which starts at −1).
    assert!(
        (y[0] - ramp[0]).abs() < 0.1 && (y[1999] - ramp[1999]).abs() < 0.1,
        "{} {}",
        y[0],
        y[1999]
    );
    assert!(
        filtfilt(&tf, &[1.0; 5]).is_err(),
        "too short for the padding"
    );
}

#[test]
fn filtfilt_reduces_white_noise() {
    let tf = butter_lowpass(4, 20.0, 1000.0).unwrap();
    // Deterministic pseudo-noise.
    let mut s = 12345u64;
    let x: Vec<f64> = (0..5000)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        })
        .collect();
    let y = filtfilt(&tf, &x).unwrap();
    let rms = |v: &[f64]| (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt();
    // Equivalent noise bandwidth of |H|² at 20 Hz of 500 Hz Nyquist ≈ 4 %: rms falls to ~0.2.
    assert!(rms(&y) < 0.3 * rms(&x), "rms {} → {}", rms(&x), rms(&y));
}

#[test]
fn fcd_differentiates_polynomials_exactly() {
    let ts = 0.01;
    let x: Vec<f64> = (0..100)
        .map(|k| {
            let t = k as f64 * ts;
            1.0 + 2.0 * t + 3.0 * t * t
        })
        .collect();
    for n_cd in 1..=4 {
        let (v, a) = fcd(&x, n_cd, ts);
        for k in valid_range(x.len(), n_cd) {
            let t = k as f64 * ts;
            assert!((v[k] - (2.0 + 6.0 * t)).abs() < 1e-9, "v at {k}");
            assert!((a[k] - 6.0).abs() < 1e-6, "a at {k}: {}", a[k]);
        }
    }
    assert_eq!(valid_range(100, 3), 6..94);
    assert_eq!(central_difference(&x, 2, ts).len(), x.len());
}

#[test]
fn decimate_keeps_every_nth_sample() {
    let x: Vec<usize> = (0..10).collect();
    assert_eq!(decimate(&x, 3), vec![0, 3, 6, 9]);
    assert_eq!(decimate(&x, 1), x);
}
