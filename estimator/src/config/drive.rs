//! `[drive]` (the daemon's): the units the knee drive reports its feedback in, and the plausibility
//! check that catches a unit the rig gets wrong.

use serde::{Deserialize, Serialize};

use super::error::InvalidValue;

/// Unit of velocity actual 0x606C.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum VelocityUnit {
    /// Revolutions per minute (× 10^`velocity_exponent`): 0x60A9 = `EE B4 47 00`.
    #[default]
    Rpm,
    /// Optical-encoder increments per second (× 10^`velocity_exponent`), the CiA 402 default of
    /// drives without the factor group.
    IncrementsPerS,
}

/// Which shaft a velocity refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Shaft {
    /// The motor shaft (before the gearbox).
    #[default]
    Motor,
    /// The knee (after the gearbox).
    Knee,
}

/// Unit of position actual 0x6064: only optical-encoder increments of the motor shaft (the
/// calibration's `sensors.optical`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PositionUnit {
    /// Increments of the motor's optical encoder.
    #[default]
    Increments,
}

/// Unit of torque (0x6071 target, 0x6077 actual): only per mille of the rated torque 0x6076.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TorqueUnit {
    /// ‰ of the motor's rated torque 0x6076.
    #[default]
    PerMilleRated,
}

/// The drive's units, as the rig says, and the velocity plausibility check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveProfile {
    /// Unit of 0x606C.
    pub velocity_unit: VelocityUnit,
    /// Power of ten of that unit (0x60A9's prefix byte; −3: milli-rpm).
    pub velocity_exponent: i8,
    /// The shaft 0x606C refers to (rpm only: increments are always the motor encoder's).
    pub velocity_shaft: Shaft,
    /// Unit of 0x6064.
    pub position_unit: PositionUnit,
    /// Unit of 0x6071 and 0x6077.
    pub torque_unit: TorqueUnit,
    /// Velocity check: the drive's velocity may differ from the derivative of its position by this
    /// fraction of the larger of the two ...
    pub velocity_check_tolerance: f64,
    /// ... or by this much [knee rad/s], whichever is larger (the derivative's quantization and
    /// the two values' sampling at slightly different instants).
    pub velocity_check_floor_rad_s: f64,
}

impl Default for DriveProfile {
    fn default() -> Self {
        Self {
            velocity_unit: VelocityUnit::Rpm,
            velocity_exponent: 0,
            velocity_shaft: Shaft::Motor,
            position_unit: PositionUnit::Increments,
            torque_unit: TorqueUnit::PerMilleRated,
            velocity_check_tolerance: 0.3,
            velocity_check_floor_rad_s: 0.3,
        }
    }
}

/// Revolution, the numerator of rpm in an SI unit code (ETG.6010 / CiA 402 notation).
const UNIT_REVOLUTION: u8 = 0xB4;
/// Minute, its denominator.
const UNIT_MINUTE: u8 = 0x47;

impl DriveProfile {
    /// Check `[drive]`: an exponent of −6…6 and a positive tolerance and floor.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        if !(-6..=6).contains(&self.velocity_exponent) {
            return Err(InvalidValue::new(
                "drive.velocity_exponent",
                format!("must be −6…6, got {}", self.velocity_exponent),
            ));
        }
        if !(self.velocity_check_tolerance > 0.0 && self.velocity_check_tolerance < 10.0) {
            return Err(InvalidValue::new(
                "drive.velocity_check_tolerance",
                format!("must be in (0, 10), got {}", self.velocity_check_tolerance),
            ));
        }
        if !(self.velocity_check_floor_rad_s > 0.0 && self.velocity_check_floor_rad_s.is_finite()) {
            return Err(InvalidValue::new(
                "drive.velocity_check_floor_rad_s",
                format!("must be positive, got {}", self.velocity_check_floor_rad_s),
            ));
        }
        Ok(())
    }

    /// Knee rad/s per unit of 0x606C, for a gear ratio (motor turns per knee turn) and the optical
    /// encoder's increments per knee radian.
    pub fn knee_rad_s_per_unit(&self, gear_ratio: f64, optical_counts_per_rad: f64) -> f64 {
        let scale = 10f64.powi(i32::from(self.velocity_exponent));
        match self.velocity_unit {
            VelocityUnit::Rpm => {
                let per_rpm = std::f64::consts::TAU / 60.0;
                match self.velocity_shaft {
                    Shaft::Motor => scale * per_rpm / gear_ratio,
                    Shaft::Knee => scale * per_rpm,
                }
            }
            VelocityUnit::IncrementsPerS => scale / optical_counts_per_rad,
        }
    }

    /// The unit in words, e.g. "motor rpm", "0.001 motor rpm", "increments/s".
    pub fn describe_velocity(&self) -> String {
        let prefix = if self.velocity_exponent == 0 {
            String::new()
        } else {
            format!("1e{} ", self.velocity_exponent)
        };
        match (self.velocity_unit, self.velocity_shaft) {
            (VelocityUnit::Rpm, Shaft::Motor) => format!("{prefix}motor rpm"),
            (VelocityUnit::Rpm, Shaft::Knee) => format!("{prefix}knee rpm"),
            (VelocityUnit::IncrementsPerS, _) => format!("{prefix}increments/s"),
        }
    }

    /// Whether the drive's 0x60A9 (SI unit velocity) agrees with this profile: `Ok` with what it
    /// says, or `Err` naming both. A code this check cannot read (other than rpm) agrees with an
    /// increments profile only if it is not rpm: the velocity check during the session is then
    /// what catches a wrong unit.
    pub fn check_si_unit_velocity(&self, code: u32) -> Result<String, String> {
        let [exponent, numerator, denominator, _] = code.to_be_bytes();
        let exponent = exponent as i8;
        let is_rpm = numerator == UNIT_REVOLUTION && denominator == UNIT_MINUTE;
        let said = if is_rpm {
            if exponent == 0 {
                "rpm".to_string()
            } else {
                format!("1e{exponent} rpm")
            }
        } else {
            "a unit that is not rpm".to_string()
        };
        match self.velocity_unit {
            VelocityUnit::Rpm if is_rpm && exponent == self.velocity_exponent => Ok(said),
            VelocityUnit::IncrementsPerS if !is_rpm => Ok(said),
            _ => Err(format!(
                "the drive reports velocity in {said} (0x60A9 = {code:#010x}), the rig says {} ([drive] velocity_unit, velocity_exponent)",
                self.describe_velocity()
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpm_and_increments_convert_to_knee_rad_s() {
        let gear = 51.0;
        let counts_per_rad = 4096.0 * gear / std::f64::consts::TAU;
        let rpm = DriveProfile::default();
        // 60 motor rpm = 1 motor rev/s = 2π/51 knee rad/s.
        let k = rpm.knee_rad_s_per_unit(gear, counts_per_rad);
        assert!((60.0 * k - std::f64::consts::TAU / gear).abs() < 1e-12);
        let inc = DriveProfile {
            velocity_unit: VelocityUnit::IncrementsPerS,
            ..DriveProfile::default()
        };
        // 4096 increments/s = 1 motor rev/s.
        let k = inc.knee_rad_s_per_unit(gear, counts_per_rad);
        assert!((4096.0 * k - std::f64::consts::TAU / gear).abs() < 1e-12);
        let milli = DriveProfile {
            velocity_exponent: -3,
            ..DriveProfile::default()
        };
        assert!(
            (milli.knee_rad_s_per_unit(gear, counts_per_rad) * 1000.0
                - rpm.knee_rad_s_per_unit(gear, counts_per_rad))
            .abs()
                < 1e-15
        );
    }

    #[test]
    fn the_drive_s_si_unit_must_agree_with_the_rig() {
        let rpm = DriveProfile::default();
        assert_eq!(rpm.check_si_unit_velocity(0x00B4_4700), Ok("rpm".into()));
        // milli-rpm against rpm: both named.
        let e = rpm.check_si_unit_velocity(0xFDB4_4700).unwrap_err();
        assert!(
            e.contains("1e-3 rpm") && e.contains("the rig says motor rpm"),
            "{e}"
        );
        let milli = DriveProfile {
            velocity_exponent: -3,
            ..DriveProfile::default()
        };
        assert!(milli.check_si_unit_velocity(0xFDB4_4700).is_ok());
        // Increments per second (any non-rpm code) against rpm, and the reverse.
        let e = rpm.check_si_unit_velocity(0x00B5_0300).unwrap_err();
        assert!(
            e.contains("not rpm") && e.contains("0x00b50300") && e.contains("motor rpm"),
            "{e}"
        );
        let inc = DriveProfile {
            velocity_unit: VelocityUnit::IncrementsPerS,
            ..DriveProfile::default()
        };
        assert!(inc.check_si_unit_velocity(0x00B5_0300).is_ok());
        assert!(inc.check_si_unit_velocity(0x00B4_4700).is_err());
    }

    #[test]
    fn bad_values_name_their_key() {
        let mut d = DriveProfile {
            velocity_exponent: 9,
            ..DriveProfile::default()
        };
        assert_eq!(d.validate().unwrap_err().key, "drive.velocity_exponent");
        d.velocity_exponent = 0;
        d.velocity_check_tolerance = 0.0;
        assert_eq!(
            d.validate().unwrap_err().key,
            "drive.velocity_check_tolerance"
        );
    }
}
