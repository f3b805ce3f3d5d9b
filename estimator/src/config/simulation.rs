//! `[simulation]` (physics): the simulated bench's step rate, integration and initial state.

use serde::{Deserialize, Serialize};

use super::error::{InvalidValue, positive};

/// Simulated-bench settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationConfig {
    /// Bench step rate (sensor sampling and torque update).
    pub rate_hz: f64,
    /// RK4 sub-steps per bench step.
    pub substeps: u32,
    /// Coulomb friction regularization: F_c · tanh(q̇ / v_s) with this v_s.
    pub coulomb_smoothing_rad_s: f64,
    /// Initial pivot angle.
    pub initial_q1_rad: f64,
    /// Initial knee angle.
    pub initial_q2_rad: f64,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            substeps: 10,
            coulomb_smoothing_rad_s: 0.1,
            initial_q1_rad: 0.0,
            initial_q2_rad: 0.0,
        }
    }
}

impl SimulationConfig {
    /// Check `[simulation]`: a rate > 0, 1…1000 sub-steps, a friction smoothing > 0.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        positive(&[("simulation.rate_hz", self.rate_hz)])?;
        if self.substeps == 0 || self.substeps > 1000 {
            return Err(InvalidValue::new(
                "simulation.substeps",
                format!("must be 1..=1000, got {}", self.substeps),
            ));
        }
        if !(self.coulomb_smoothing_rad_s > 0.0) {
            return Err(InvalidValue::new(
                "simulation.coulomb_smoothing_rad_s",
                "must be > 0",
            ));
        }
        Ok(())
    }
}
