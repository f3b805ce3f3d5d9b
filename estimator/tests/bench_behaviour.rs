//! The simulated bench: deterministic for a seed, ideal sensors obey the measurement model exactly, every
//! effect is off by default and changes the output when switched on.

use leg_estimator::RigConfig;
use leg_estimator::bench::{Bench, BenchSample};
use leg_estimator::excitation::Multisine;
use leg_estimator::sensors::imu_kinematics;

fn run(cfg: &RigConfig, seed: u64, noise: bool, seconds: f64) -> Vec<BenchSample> {
    let mut b = Bench::with_noise(cfg, seed, noise);
    let ex = Multisine::default_knee_torque();
    let n = (seconds * cfg.simulation.rate_hz) as usize;
    (0..n)
        .map(|_| b.step(ex.value(b.time_s(), seconds)).expect("bench step"))
        .collect()
}

#[test]
fn same_seed_same_output_other_seed_other_noise() {
    let cfg = RigConfig::default();
    let a = run(&cfg, 42, true, 2.0);
    let b = run(&cfg, 42, true, 2.0);
    let c = run(&cfg, 43, true, 2.0);
    assert_eq!(a, b);
    assert_ne!(
        a.iter().map(|s| s.si).collect::<Vec<_>>(),
        c.iter().map(|s| s.si).collect::<Vec<_>>()
    );
    // The plant does not depend on the sensor seed.
    assert_eq!(
        a.iter().map(|s| s.truth).collect::<Vec<_>>(),
        c.iter().map(|s| s.truth).collect::<Vec<_>>()
    );
}

#[test]
fn ideal_sensors_are_exact() {
    let cfg = RigConfig::default();
    let l_s = cfg.sensors.imu.distance_m;
    let g = cfg.leg.gravity_m_s2;
    for s in run(&cfg, 1, false, 3.0) {
        let t = &s.truth;
        assert_eq!(s.si.q1_hall_rad, t.q[0]);
        assert_eq!(s.si.q2_hall_rad, t.q[1]);
        assert_eq!(s.si.q2_opt_rad, t.q[1]);
        assert_eq!(s.si.tau2_meas_nm, s.tau_applied_nm);
        let (a, w) = imu_kinematics(t.q[0], t.qd[0], t.qdd1_imu, l_s, g);
        assert_eq!(s.si.accel_m_s2, a);
        assert_eq!(s.si.gyro_rad_s, w);
    }
}

#[test]
fn noisy_sensors_stay_near_the_truth() {
    let cfg = RigConfig::default();
    let samples = run(&cfg, 5, true, 3.0);
    let n = samples.len() as f64;
    let rms = |f: &dyn Fn(&BenchSample) -> f64| {
        (samples.iter().map(|s| f(s).powi(2)).sum::<f64>() / n).sqrt()
    };
    let hall = rms(&|s| s.si.q1_hall_rad - s.truth.q[0]);
    let opt = rms(&|s| s.si.q2_opt_rad - s.truth.q[1]);
    let gz = rms(&|s| s.si.gyro_rad_s[2] - s.truth.qd[0]);
    // Hall: 0.7 counts of 16384 per turn ≈ 2.7e-4 rad plus quantization; optical: quantization only.
    assert!(hall > 1e-4 && hall < 6e-4, "Hall rms error {hall:e}");
    assert!(opt < 2e-5, "optical rms error {opt:e}");
    assert!(gz > 3e-3 && gz < 3e-2, "gyro rms error {gz:e}");
}

#[test]
fn every_effect_is_off_by_default_and_changes_the_output_when_on() {
    let base = RigConfig::default();
    let reference = run(&base, 3, false, 4.0);
    let mut variants: Vec<(&str, RigConfig)> = Vec::new();
    let mut add = |name: &'static str, f: &dyn Fn(&mut RigConfig)| {
        let mut c = base.clone();
        f(&mut c);
        variants.push((name, c));
    };
    add("stribeck", &|c| c.effects.stribeck.enabled = true);
    add("asymmetric_coulomb", &|c| {
        c.effects.asymmetric_coulomb.enabled = true
    });
    add("cogging", &|c| c.effects.cogging.enabled = true);
    add("knee_spring", &|c| c.effects.knee_spring.enabled = true);
    add("rotor_inertia", &|c| c.effects.rotor_inertia.enabled = true);
    add("backlash", &|c| c.effects.backlash.enabled = true);
    add("imu_delay", &|c| c.effects.imu_delay.enabled = true);
    add("gyro_bias", &|c| c.effects.gyro_bias.enabled = true);
    add("accel_misalignment", &|c| {
        c.effects.accel_misalignment.enabled = true
    });
    add("current_offset", &|c| {
        c.effects.current_offset.enabled = true
    });
    add("torque_constant_error", &|c| {
        c.effects.torque_constant_error.enabled = true
    });
    add("quadratic_drag", &|c| {
        c.effects.quadratic_drag.enabled = true
    });
    for (name, cfg) in &variants {
        let out = run(cfg, 3, false, 4.0);
        let max_diff = out
            .iter()
            .zip(&reference)
            .map(|(a, b)| {
                let (x, y) = (&a.si, &b.si);
                [
                    x.q2_opt_rad - y.q2_opt_rad,
                    x.q1_hall_rad - y.q1_hall_rad,
                    x.tau2_meas_nm - y.tau2_meas_nm,
                    x.accel_m_s2[0] - y.accel_m_s2[0],
                    x.accel_m_s2[1] - y.accel_m_s2[1],
                    x.gyro_rad_s[2] - y.gyro_rad_s[2],
                ]
                .iter()
                .fold(0.0f64, |m, d| m.max(d.abs()))
            })
            .fold(0.0, f64::max);
        assert!(
            max_diff > 1e-4,
            "effect {name} left the output unchanged (max diff {max_diff:e})"
        );
    }
}

#[test]
fn imu_delay_shifts_the_imu_stream_by_whole_steps() {
    let mut cfg = RigConfig::default();
    cfg.effects.imu_delay.enabled = true;
    cfg.effects.imu_delay.delay_steps = 7;
    let delayed = run(&cfg, 1, false, 2.0);
    let plain = run(&RigConfig::default(), 1, false, 2.0);
    for k in 7..delayed.len() {
        assert_eq!(delayed[k].si.gyro_rad_s, plain[k - 7].si.gyro_rad_s);
        assert_eq!(delayed[k].si.q1_hall_rad, plain[k].si.q1_hall_rad);
    }
}

#[test]
fn slower_imu_rate_holds_samples() {
    let mut cfg = RigConfig::default();
    cfg.sensors.imu.rate_hz = 250.0;
    let s = run(&cfg, 1, true, 0.5);
    for k in 0..s.len() {
        assert_eq!(s[k].raw.imu_fresh, k % 4 == 0, "step {k}");
        if k % 4 != 0 {
            assert_eq!(s[k].raw.gyro_counts, s[k - 1].raw.gyro_counts);
        }
    }
}

#[test]
fn hanging_at_rest_reads_plus_g_on_y() {
    let cfg = RigConfig::default();
    let mut b = Bench::with_noise(&cfg, 0, false);
    let s = b.step(0.0).expect("step");
    assert_eq!(s.si.accel_m_s2, [0.0, cfg.leg.gravity_m_s2, 0.0]);
    assert_eq!(s.si.gyro_rad_s, [0.0; 3]);
}
