//! `[motor]` (physics): the knee motor and gearbox.

use serde::{Deserialize, Serialize};

use super::error::{InvalidValue, positive};

/// Knee motor and gearbox.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorConfig {
    /// Gear ratio N (motor turns per knee turn).
    pub gear_ratio: f64,
    /// Motor torque constant k_t at the motor shaft.
    pub torque_constant_nm_a: f64,
    /// Rated motor torque (CiA 402 object 0x6076 is this, in mN·m), at the motor shaft.
    pub rated_torque_mnm: f64,
}

impl MotorConfig {
    /// Check `[motor]`: every value > 0.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        positive(&[
            ("motor.gear_ratio", self.gear_ratio),
            ("motor.torque_constant_nm_a", self.torque_constant_nm_a),
            ("motor.rated_torque_mnm", self.rated_torque_mnm),
        ])
    }

    /// Knee torque per ampere of motor current: k_t · N.
    pub fn knee_torque_per_amp(&self) -> f64 {
        self.torque_constant_nm_a * self.gear_ratio
    }
    /// Rated torque referred to the knee (N·m): 0x6076 × N / 1000.
    pub fn rated_knee_torque_nm(&self) -> f64 {
        self.rated_torque_mnm * 1e-3 * self.gear_ratio
    }
}

impl Default for MotorConfig {
    fn default() -> Self {
        Self {
            gear_ratio: 51.0,
            torque_constant_nm_a: 0.0302,
            rated_torque_mnm: 60.0,
        }
    }
}
