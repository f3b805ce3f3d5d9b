//! The plant-side unmodelled effects of the simulated bench and its simulation friction.
//!
//! Coulomb friction is simulated regularized: F_c·tanh(q̇/v_s) with v_s =
//! `simulation.coulomb_smoothing_rad_s` (default 0.1 rad/s: 76 % of F_c at 0.1 rad/s, 96 % at 0.2 rad/s).
//! A sharper switch makes q̈ change within a fraction of a 1 ms step at every velocity reversal, which no
//! sampled sensor or finite difference resolves; 0.1 rad/s keeps the noise-free IMU channels consistent
//! with central differences of the joint angles to ~0.15 % of their range. With the default 10 RK4
//! sub-steps per step the stiffness
//! F_c/v_s this introduces is integrated stably. Estimators use the ideal sign() of (3.89).

use nalgebra::Vector2;

use crate::config::RigConfig;

/// Precomputed plant-side effect parameters (all zero when the effect is off).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantEffects {
    v_s: f64,
    viscous: [f64; 2],
    coulomb: [f64; 2],
    stribeck_extra: f64,
    stribeck_v: f64,
    asym_delta: f64,
    cog_amp: f64,
    cog_wavenumber: f64,
    cog_phase: f64,
    spring_k: f64,
    spring_rest: f64,
    drag_c: f64,
    /// Reflected rotor inertia added to D22.
    pub armature: f64,
}

impl PlantEffects {
    /// Effects of `cfg` (only the enabled ones contribute).
    pub fn from_config(cfg: &RigConfig) -> Self {
        let e = &cfg.effects;
        let on = |b: bool, v: f64| if b { v } else { 0.0 };
        Self {
            v_s: cfg.simulation.coulomb_smoothing_rad_s,
            viscous: [
                cfg.leg.viscous_pivot_nm_s_rad,
                cfg.leg.viscous_knee_nm_s_rad,
            ],
            coulomb: [cfg.leg.coulomb_pivot_nm, cfg.leg.coulomb_knee_nm],
            stribeck_extra: on(
                e.stribeck.enabled,
                e.stribeck.static_knee_nm - cfg.leg.coulomb_knee_nm,
            ),
            stribeck_v: if e.stribeck.enabled {
                e.stribeck.velocity_rad_s
            } else {
                1.0
            },
            asym_delta: on(e.asymmetric_coulomb.enabled, e.asymmetric_coulomb.delta_nm),
            cog_amp: on(e.cogging.enabled, e.cogging.amplitude_nm),
            cog_wavenumber: if e.cogging.enabled {
                std::f64::consts::TAU / e.cogging.period_rad
            } else {
                0.0
            },
            cog_phase: e.cogging.phase_rad,
            spring_k: on(e.knee_spring.enabled, e.knee_spring.stiffness_nm_rad),
            spring_rest: e.knee_spring.rest_angle_rad,
            drag_c: on(
                e.quadratic_drag.enabled,
                e.quadratic_drag.coefficient_nm_s2_rad2,
            ),
            armature: on(e.rotor_inertia.enabled, e.rotor_inertia.reflected_kg_m2),
        }
    }

    /// Friction torques opposing the motion (positive values oppose positive velocity).
    pub fn friction(&self, qd: &Vector2<f64>) -> Vector2<f64> {
        let t1 = (qd[0] / self.v_s).tanh();
        let t2 = (qd[1] / self.v_s).tanh();
        let stribeck = self.stribeck_extra * (-(qd[1] / self.stribeck_v).powi(2)).exp() * t2;
        let drag = self.drag_c * qd[1] * qd[1].abs();
        Vector2::new(
            self.viscous[0] * qd[0] + self.coulomb[0] * t1,
            self.viscous[1] * qd[1]
                + self.coulomb[1] * t2
                + self.asym_delta * t2.abs()
                + stribeck
                + drag,
        )
    }

    /// Conservative and position-dependent torques acting on the knee (cogging, spring), as applied torque.
    pub fn knee_position_torque(&self, q2: f64) -> f64 {
        self.cog_amp * (self.cog_wavenumber * q2 + self.cog_phase).sin()
            - self.spring_k * (q2 - self.spring_rest)
    }
}
