//! One row of the design as a session: the MuJoCo generator's input (the physical parameters, the
//! knee torque, the sensor noise and the hidden effects in MuJoCo's terms), the generator run as a
//! Python subprocess, and the rig file a lab would write for that leg.
//!
//! The physics — the MJCF model, the friction laws, every hidden effect and the sensor models —
//! lives in tests/python/mujoco_leg_session.py, written from the mechanics and not from the
//! project's Rust model. This side only supplies numbers.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use leg_estimator::RigConfig;
use leg_estimator::discrepancy::EffectId;
use leg_estimator::interchange::{InterchangeRow, read_csv_file};
use serde_json::{Value, json};

use super::design::{Effect, Excitation, Friction, Hidden, Row};

/// Multipliers on the default rig, one parameter set per row: m1, m2, i1, i2, lc1, lc2, b1, b2,
/// fc1, fc2, l1, l2, and the IMU distance [m]. Every inertial and friction parameter is 20–40 %
/// away from `configs/rig.toml`.
pub const PARAMETER_SETS: [([f64; 12], f64); 3] = [
    (
        [
            1.3, 0.75, 1.35, 0.7, 0.8, 1.25, 1.4, 0.65, 0.7, 1.35, 1.0, 1.0,
        ],
        0.20,
    ),
    (
        [
            0.75, 1.3, 0.7, 1.35, 1.25, 0.8, 0.65, 1.4, 1.35, 0.7, 1.2, 0.8,
        ],
        0.15,
    ),
    (
        [
            1.2, 1.4, 1.25, 1.3, 1.3, 0.7, 0.7, 1.3, 1.3, 0.75, 0.8, 1.25,
        ],
        0.18,
    ),
];

/// The leg of parameter set `i`, as a full rig (the generator's truth).
pub fn leg_of(i: usize) -> RigConfig {
    let (k, l_s) = PARAMETER_SETS[i];
    let mut rig = RigConfig::default();
    let l = &mut rig.leg;
    l.m1_kg *= k[0];
    l.m2_kg *= k[1];
    l.i1_kg_m2 *= k[2];
    l.i2_kg_m2 *= k[3];
    l.lc1_m *= k[4];
    l.lc2_m *= k[5];
    l.viscous_pivot_nm_s_rad *= k[6];
    l.viscous_knee_nm_s_rad *= k[7];
    l.coulomb_pivot_nm *= k[8];
    l.coulomb_knee_nm *= k[9];
    l.l1_m *= k[10];
    l.l2_m *= k[11];
    rig.sensors.imu.distance_m = l_s;
    rig
}

/// The rig the analysis gets: the default rig with only what a lab measures with a ruler and a
/// scale — l1, l2, m1, m2, g and the IMU distance — taken from the leg.
pub fn sparse_rig(truth: &RigConfig) -> RigConfig {
    let mut rig = RigConfig::default();
    rig.leg.l1_m = truth.leg.l1_m;
    rig.leg.l2_m = truth.leg.l2_m;
    rig.leg.m1_kg = truth.leg.m1_kg;
    rig.leg.m2_kg = truth.leg.m2_kg;
    rig.leg.gravity_m_s2 = truth.leg.gravity_m_s2;
    rig.sensors.imu.distance_m = truth.sensors.imu.distance_m;
    rig
}

/// The knee torque of `row` at 1 kHz: the excitation under 1 s raised-cosine ramps at both ends.
pub fn knee_torque(row: &Row) -> Vec<f64> {
    let n = (row.seconds * 1000.0) as usize;
    let tau = std::f64::consts::TAU;
    (0..n)
        .map(|k| {
            let t = k as f64 / 1000.0;
            let raw = match row.excitation {
                Excitation::Multisine => {
                    const F: [f64; 6] = [0.23, 0.52, 0.97, 1.61, 2.35, 3.3];
                    const A: [f64; 6] = [0.22, 0.17, 0.12, 0.09, 0.07, 0.05];
                    F.iter()
                        .zip(A)
                        .enumerate()
                        .map(|(i, (f, a))| a * (tau * f * t + 1.3 * (i * i) as f64).sin())
                        .sum::<f64>()
                }
                Excitation::Chirp => {
                    let (f0, f1) = (0.2f64, 3.0f64);
                    let k = (f1 / f0).powf(1.0 / row.seconds);
                    0.45 * (tau * f0 * (k.powf(t) - 1.0) / k.ln()).sin()
                }
            };
            raw * leg_estimator::excitation::ramp_window(t, row.seconds, 1.0)
        })
        .collect()
}

/// The generator's terms for `effect` at `strength` × its default size (the sizes of
/// `configs/rig.toml`'s `[effects]`, with laws of the generator's own: an exponential Stribeck
/// curve at 0.1 rad/s, a cogging period of 0.5 rad, a piecewise-linear backlash, a fractional IMU
/// delay).
fn effect_terms(effect: Effect, strength: f64) -> Vec<(&'static str, Value)> {
    let s = strength;
    match effect {
        Effect::Library(e) => match e {
            EffectId::StribeckFriction => vec![(
                "knee_stribeck",
                json!({"excess": 0.05 * s, "v": 0.1, "delta": 1.0}),
            )],
            EffectId::AsymmetricCoulomb => vec![("knee_asymmetric", json!(0.015 * s))],
            EffectId::Cogging => vec![(
                "knee_cogging",
                json!({"amplitude": 0.03 * s, "period": 0.5, "phase": 0.4}),
            )],
            EffectId::KneeSpring => vec![("knee_stiffness", json!(0.3 * s))],
            EffectId::RotorInertia => vec![("knee_armature", json!(0.003 * s))],
            EffectId::Backlash => vec![("backlash", json!({"play": 0.01 * s, "transition": 0.01}))],
            EffectId::ImuDelay => vec![("imu_delay_s", json!(0.0013 * s))],
            EffectId::GyroBias => vec![("gyro_bias", json!(0.01 * s))],
            EffectId::AccelMisalignment => vec![("accel_misalignment", json!(0.03 * s))],
            EffectId::CurrentOffset => vec![("current_offset", json!(0.05 * s))],
            EffectId::ResidualVsKneeVelocity | EffectId::ResidualVsKneeAngle => vec![],
        },
        Effect::Drag => vec![("knee_drag", json!(0.01 * s))],
    }
}

/// The generator's input for `row` with noise seed `seed`.
pub fn generator_input(row: &Row, seed: u64) -> Value {
    let rig = leg_of(row.params);
    let l = &rig.leg;
    let imu = &rig.sensors.imu;
    let (law, vs) = match row.friction {
        Friction::Tanh { vs } => ("tanh", vs),
        Friction::Frictionloss => ("frictionloss", 1.0),
    };
    let knee_torque_per_amp = rig.motor.torque_constant_nm_a * rig.motor.gear_ratio;
    let mut v = json!({
        "params": {
            "l1": l.l1_m, "lc1": l.lc1_m, "m1": l.m1_kg, "i1": l.i1_kg_m2,
            "lc2": l.lc2_m, "m2": l.m2_kg, "i2": l.i2_kg_m2,
            "b1": l.viscous_pivot_nm_s_rad, "b2": l.viscous_knee_nm_s_rad,
            "fc1": l.coulomb_pivot_nm, "fc2": l.coulomb_knee_nm,
            "vs": vs, "l_s": imu.distance_m, "g": l.gravity_m_s2,
        },
        "coulomb_law": law,
        "tau": knee_torque(row),
        "rate_hz": 1000.0,
        "substeps": 10,
        "noise": {
            "accel": row.noise * imu.accel_noise_density_m_s2_rthz * imu.rate_hz.sqrt(),
            "gyro": row.noise * imu.gyro_noise_density_rad_s_rthz * imu.rate_hz.sqrt(),
            "torque": row.noise * rig.sensors.shunt.noise_a * knee_torque_per_amp,
            "hall_counts": row.noise * rig.sensors.hall.noise_counts,
            "hall_bits": rig.sensors.hall.bits,
            "optical_counts_per_rad": rig.sensors.optical.counts_per_rev as f64
                * rig.motor.gear_ratio / std::f64::consts::TAU,
        },
        "q0": [row.start_q1, 0.0],
        "seed": seed,
    });
    let terms = match row.hidden {
        Hidden::Clean => vec![],
        Hidden::One { effect, strength } => effect_terms(effect, strength),
        Hidden::Pair { a, b } => {
            let mut t = effect_terms(Effect::Library(a), 1.0);
            t.extend(effect_terms(Effect::Library(b), 1.0));
            t
        }
    };
    if let Some(obj) = v.as_object_mut() {
        for (k, x) in terms {
            obj.insert(k.to_string(), x);
        }
    }
    v
}

/// Where the generator runs.
#[derive(Debug, Clone)]
pub struct Generator {
    /// The Python interpreter with `mujoco` and `numpy`.
    pub python: PathBuf,
    /// tests/python/mujoco_leg_session.py.
    pub script: PathBuf,
}

impl Generator {
    /// The interpreter of `LEG_PYTHON` (default: the test suite's venv, ~/.cache/leg/venv) and the
    /// script of this source tree.
    pub fn from_env() -> Self {
        let python = std::env::var_os("LEG_PYTHON")
            .map(PathBuf::from)
            .unwrap_or_else(|| {
                let home = std::env::var_os("HOME").unwrap_or_default();
                Path::new(&home).join(".cache/leg/venv/bin/python")
            });
        let script =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/mujoco_leg_session.py");
        Self { python, script }
    }

    /// Simulate `row` with noise seed `seed`, working in `dir`.
    pub fn session(&self, row: &Row, seed: u64, dir: &Path) -> Result<Vec<InterchangeRow>> {
        let input = dir.join(format!("session-{seed}.json"));
        let csv = dir.join(format!("session-{seed}.csv"));
        std::fs::write(&input, generator_input(row, seed).to_string())
            .with_context(|| format!("writing {}", input.display()))?;
        let out = Command::new(&self.python)
            .arg(&self.script)
            .arg(&input)
            .arg(&csv)
            .output()
            .with_context(|| {
                format!(
                    "running the MuJoCo generator {} with {} (set LEG_PYTHON to a Python with \
                     mujoco; `bash scripts/setup-test-env.sh` makes one)",
                    self.script.display(),
                    self.python.display()
                )
            })?;
        if !out.status.success() {
            bail!(
                "the MuJoCo generator failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
        let rows = read_csv_file(&csv).with_context(|| format!("reading {}", csv.display()))?;
        std::fs::remove_file(&csv).ok();
        std::fs::remove_file(&input).ok();
        Ok(rows)
    }
}
