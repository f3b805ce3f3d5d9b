//! The knee controller: turns the experiment's reference into a knee-torque *request* (which the safety
//! layer then gates). Open-loop torque mode passes the reference through; position mode tracks a knee-angle
//! reference with PD plus the model's collocated feedforward.
//!
//! Collocated feedforward: with the pivot unactuated, the pivot row D11 q̈1 + D12 q̈2 + h1 = 0 fixes q̈1 for a
//! desired q̈2, and the knee row then needs τ = (D22 − D12²/D11)·q̈2 + h2 − (D12/D11)·h1, with
//! h = C q̇ + G + F evaluated at the measured state.

use leg_estimator::model::PlanarChain;
use leg_estimator::model::leg::{Beta, Leg};
use nalgebra::Vector2;

use super::signal::{Ref, Reference};
use super::spec::{ExperimentSpec, Mode, PositionControl};
use crate::live::ExperimentPhase;

/// The state the controller sees: measured joint angles and speeds.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlState {
    /// q1, q2 [rad].
    pub q: [f64; 2],
    /// q̇1, q̇2 [rad/s].
    pub qd: [f64; 2],
}

/// The controller of one experiment.
#[derive(Debug, Clone)]
pub struct KneeController {
    reference: Reference,
    mode: Mode,
    gains: PositionControl,
    leg: Leg,
    beta: Beta,
    duration_s: f64,
    ramp_s: f64,
    validation_start_s: Option<f64>,
}

impl KneeController {
    /// A controller for `spec` using the model `beta` (nominal or identified) under gravity `g`.
    pub fn new(spec: &ExperimentSpec, beta: Beta, g: f64) -> Self {
        Self {
            reference: Reference::new(spec),
            mode: spec.mode,
            gains: spec.position,
            leg: Leg::new(g),
            beta,
            duration_s: spec.duration_s,
            ramp_s: spec.ramp_s,
            validation_start_s: spec.segments.validation_s.map(|v| v[0]),
        }
    }

    /// The experiment phase at time `t` while the excitation runs: ramp-in, identification,
    /// validation (from the start of the validation segment) or ramp-out.
    pub fn phase(&self, t: f64) -> ExperimentPhase {
        if t < self.ramp_s {
            ExperimentPhase::RampIn
        } else if t >= self.duration_s - self.ramp_s {
            ExperimentPhase::RampOut
        } else if self.validation_start_s.is_some_and(|v| t >= v) {
            ExperimentPhase::Validation
        } else {
            ExperimentPhase::Identification
        }
    }

    /// The reference at time `t`.
    pub fn reference(&self, t: f64) -> Ref {
        self.reference.at(t)
    }

    /// Requested knee torque at time `t` in state `x`.
    pub fn torque(&self, t: f64, x: &ControlState) -> f64 {
        let r = self.reference.at(t);
        match self.mode {
            Mode::Torque => r.x,
            Mode::Position => {
                let g = &self.gains;
                let pd = g.kp_nm_rad * (r.x - x.q[1]) + g.kd_nm_s_rad * (r.xd - x.qd[1]);
                let ff = if g.feedforward {
                    self.feedforward(x, r.xdd)
                } else {
                    0.0
                };
                pd + ff
            }
        }
    }

    /// The collocated feedforward torque for knee acceleration `qdd2` at state `x`.
    pub fn feedforward(&self, x: &ControlState, qdd2: f64) -> f64 {
        let q = Vector2::new(x.q[0], x.q[1]);
        let qd = Vector2::new(x.qd[0], x.qd[1]);
        let d = self.leg.mass_matrix(&self.beta, &q);
        let h = self.leg.coriolis(&self.beta, &q, &qd)
            + self.leg.gravity(&self.beta, &q)
            + self.leg.friction(&self.beta, &qd);
        let k = d[(1, 0)] / d[(0, 0)];
        (d[(1, 1)] - k * d[(0, 1)]) * qdd2 + h[1] - k * h[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use leg_estimator::RigConfig;

    #[test]
    fn feedforward_produces_the_desired_knee_acceleration() {
        let rig = RigConfig::default();
        let beta = rig.leg.params().beta();
        let spec = ExperimentSpec::from_toml_str(
            "name='x'\nduration_s=5\nmode='position'\n[excitation]\nkind='multisine'\ncomponents=[{freq_hz=1.0, amplitude=0.2}]\n",
            "x",
        )
        .expect("spec");
        let c = KneeController::new(&spec, beta, rig.leg.gravity_m_s2);
        let leg = Leg::new(rig.leg.gravity_m_s2);
        for (q1, q2, qd1, qd2, a) in [
            (0.1, 0.5, 0.3, -1.0, 4.0),
            (-0.4, -1.0, -0.2, 2.0, -7.0),
            (0.0, 0.0, 0.0, 0.0, 1.0),
        ] {
            let x = ControlState {
                q: [q1, q2],
                qd: [qd1, qd2],
            };
            let tau = c.feedforward(&x, a);
            let qdd = leg
                .forward_dynamics(
                    &beta,
                    &Vector2::new(q1, q2),
                    &Vector2::new(qd1, qd2),
                    &nalgebra::Vector1::new(tau),
                )
                .expect("forward dynamics");
            assert!(
                (qdd[1] - a).abs() < 1e-9,
                "knee acceleration {} instead of {a}",
                qdd[1]
            );
        }
    }
}
