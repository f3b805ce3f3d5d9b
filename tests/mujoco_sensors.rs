//! Noise-free IMU signals and forward dynamics of the simulated bench against MuJoCo (PyPI `mujoco`),
//! state by state: the same q, q̇ and knee torque are set into MuJoCo, `mj_forward` runs, and its
//! `accelerometer`/`gyro` sensor readings and `qacc` are compared with the bench's ideal sensors and plant
//! accelerations — not two free-running simulations, which would diverge. Coulomb friction is zero here
//! (MuJoCo models it as a constraint, not as a force law); viscous friction is MuJoCo joint damping.

use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::integrate::ChainState;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn rigs() -> Vec<RigConfig> {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut base = RigConfig::default();
    base.leg.coulomb_pivot_nm = 0.0;
    base.leg.coulomb_knee_nm = 0.0;
    let mut out = vec![base.clone()];
    for _ in 0..2 {
        let mut c = base.clone();
        c.leg.l1_m *= rng.random_range(0.85..1.15);
        c.leg.lc1_m = c.leg.l1_m * rng.random_range(0.3..0.6);
        c.leg.m1_kg *= rng.random_range(0.6..1.4);
        c.leg.m2_kg *= rng.random_range(0.6..1.4);
        c.leg.lc2_m *= rng.random_range(0.7..1.3);
        c.leg.i1_kg_m2 *= rng.random_range(0.6..1.4);
        c.leg.i2_kg_m2 *= rng.random_range(0.6..1.4);
        c.leg.viscous_pivot_nm_s_rad = rng.random_range(0.0..0.01);
        c.leg.viscous_knee_nm_s_rad = rng.random_range(0.0..0.1);
        c.sensors.imu.distance_m = c.leg.l1_m * rng.random_range(0.2..0.9);
        out.push(c);
    }
    out
}

#[test]
fn ideal_imu_and_accelerations_match_mujoco() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for (n, cfg) in rigs().iter().enumerate() {
        let states: Vec<[f64; 5]> = (0..300)
            .map(|_| {
                [
                    rng.random_range(-3.1..3.1),
                    rng.random_range(-3.1..3.1),
                    rng.random_range(-8.0..8.0),
                    rng.random_range(-12.0..12.0),
                    rng.random_range(-3.0..3.0),
                ]
            })
            .collect();
        let l = &cfg.leg;
        let params = serde_json::json!({
            "l1": l.l1_m, "lc1": l.lc1_m, "m1": l.m1_kg, "i1": l.i1_kg_m2,
            "lc2": l.lc2_m, "m2": l.m2_kg, "i2": l.i2_kg_m2,
            "b1": l.viscous_pivot_nm_s_rad, "b2": l.viscous_knee_nm_s_rad,
            "l_s": cfg.sensors.imu.distance_m, "g": l.gravity_m_s2,
        });
        let input = dir.path().join(format!("mj{n}.json"));
        std::fs::write(
            &input,
            serde_json::json!({"params": params, "states": states}).to_string(),
        )
        .expect("write");
        let out = leg_tests::run_python(
            "mujoco_leg_sensors.py",
            &[input.to_str().expect("utf-8 path")],
        );
        let v: serde_json::Value = serde_json::from_str(&out).expect("mujoco output is JSON");
        let get = |key: &str, k: usize, i: usize| v[key][k][i].as_f64().expect("number");

        let mut bench = Bench::with_noise(cfg, 0, false);
        let (mut worst_acc, mut worst_gyro, mut worst_qacc) = (0.0f64, 0.0f64, 0.0f64);
        for (k, s) in states.iter().enumerate() {
            bench.set_state(ChainState {
                q: Vector2::new(s[0], s[1]),
                qd: Vector2::new(s[2], s[3]),
            });
            let sample = bench.step(s[4]).expect("bench step");
            for i in 0..3 {
                worst_acc = worst_acc.max((sample.si.accel_m_s2[i] - get("accel", k, i)).abs());
                worst_gyro = worst_gyro.max((sample.si.gyro_rad_s[i] - get("gyro", k, i)).abs());
            }
            for i in 0..2 {
                worst_qacc = worst_qacc.max((sample.truth.qdd[i] - get("qacc", k, i)).abs());
            }
        }
        eprintln!(
            "rig {n}: max |Δaccel| = {worst_acc:e}, |Δgyro| = {worst_gyro:e}, |Δq̈| = {worst_qacc:e}"
        );
        assert!(
            worst_acc < 1e-9,
            "rig {n}: accelerometer differs from MuJoCo by {worst_acc:e} m/s²"
        );
        assert!(
            worst_gyro < 1e-9,
            "rig {n}: gyro differs from MuJoCo by {worst_gyro:e} rad/s"
        );
        assert!(
            worst_qacc < 1e-9,
            "rig {n}: q̈ differs from MuJoCo by {worst_qacc:e} rad/s²"
        );
    }
}
