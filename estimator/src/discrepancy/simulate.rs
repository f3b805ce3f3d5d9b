//! The validation simulation (windowed open loop against the Hall benchmark) of a model with
//! effects: the knee-row effects become state-dependent knee torques or added knee inertia; sensor
//! effects (IMU delay, gyro bias, misalignment, current offset on the *measured* torque, backlash on
//! the optical angle) change what the sensors report, not the motion, so they enter only through β
//! and — for the current offset — through the applied torque.

use super::fit::ModelFit;
use super::library::EffectId;
use crate::identify::Prepared;
use crate::identify::regressor::coulomb;
use crate::identify::validate::{SimExtras, ValidateSettings, Validation, validate_with};

/// Simulate `model` on `pv` and score it against the Hall benchmark.
pub fn validate_model(model: &ModelFit, pv: &Prepared, s: &ValidateSettings) -> Validation {
    let vs = s.coulomb_smoothing_rad_s.max(1e-9);
    let mut terms: Vec<(EffectId, Option<f64>, Vec<f64>)> = Vec::new();
    let mut inertia = 0.0;
    for (i, c) in model.effects.iter().enumerate() {
        let th = model.theta(i).to_vec();
        match c.effect {
            EffectId::RotorInertia => inertia += th[0],
            EffectId::StribeckFriction
            | EffectId::AsymmetricCoulomb
            | EffectId::Cogging
            | EffectId::KneeSpring
            | EffectId::CurrentOffset => terms.push((c.effect, c.setting, th)),
            _ => {}
        }
    }
    // The model reads τ − Σ θ c(q2, q̇2) = Z β: the motion sees the extra torque −Σ θ c.
    let knee = |q2: f64, qd2: f64| -> f64 {
        let shape = coulomb(qd2, vs);
        terms
            .iter()
            .map(|(e, setting, th)| match e {
                EffectId::StribeckFriction => {
                    let v = setting.unwrap_or(0.1).max(1e-6);
                    -th[0] * (-(qd2 / v).powi(2)).exp() * shape
                }
                EffectId::AsymmetricCoulomb => -th[0] * shape.abs(),
                EffectId::Cogging => {
                    let w = setting.unwrap_or(1.0);
                    th[0] * (w * q2).sin() + th[1] * (w * q2).cos()
                }
                EffectId::KneeSpring => -(th[0] * q2 + th[1]),
                EffectId::CurrentOffset => -th[0],
                _ => 0.0,
            })
            .sum()
    };
    let extras = SimExtras {
        knee_torque: (!terms.is_empty()).then_some(&knee as &dyn Fn(f64, f64) -> f64),
        knee_inertia: inertia,
    };
    validate_with(&model.beta(), pv, s, extras)
}
