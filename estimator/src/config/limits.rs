//! `[limits]` (shared): the safety limits the daemon enforces and experiments are checked against.

use serde::{Deserialize, Serialize};

use super::error::{InvalidValue, positive};

/// Safety limits enforced by the daemon and checked on experiments before they run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Largest knee torque magnitude that may be commanded.
    pub knee_torque_nm: f64,
    /// Lowest allowed knee angle q2.
    pub knee_angle_min_rad: f64,
    /// Highest allowed knee angle q2.
    pub knee_angle_max_rad: f64,
    /// Largest knee speed magnitude |q̇2|.
    pub knee_speed_rad_s: f64,
    /// Largest pivot angle magnitude |q1|.
    pub pivot_angle_rad: f64,
    /// Largest pivot speed magnitude |q̇1|.
    pub pivot_speed_rad_s: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            knee_torque_nm: 3.0,
            knee_angle_min_rad: -1.6,
            knee_angle_max_rad: 1.6,
            knee_speed_rad_s: 12.0,
            pivot_angle_rad: 1.4,
            pivot_speed_rad_s: 10.0,
        }
    }
}

impl LimitsConfig {
    /// Check `[limits]`: magnitudes > 0 and the knee's range not empty.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        positive(&[
            ("limits.knee_torque_nm", self.knee_torque_nm),
            ("limits.knee_speed_rad_s", self.knee_speed_rad_s),
            ("limits.pivot_angle_rad", self.pivot_angle_rad),
            ("limits.pivot_speed_rad_s", self.pivot_speed_rad_s),
        ])?;
        if self.knee_angle_min_rad >= self.knee_angle_max_rad {
            return Err(InvalidValue::new(
                "limits.knee_angle_min_rad",
                format!(
                    "must be below limits.knee_angle_max_rad ({} ≥ {})",
                    self.knee_angle_min_rad, self.knee_angle_max_rad
                ),
            ));
        }
        Ok(())
    }
}
