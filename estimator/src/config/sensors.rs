//! `[sensors]` (physics): the models and calibration of the optical encoder, the Hall encoders, the
//! current shunt and the IMU.

use serde::{Deserialize, Serialize};

use super::error::{InvalidValue, non_negative, positive};

/// All sensor models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// Optical incremental encoder on the knee motor shaft.
    pub optical: OpticalConfig,
    /// Contactless Hall absolute encoders on both joints (the benchmark).
    pub hall: HallConfig,
    /// Current-shunt monitor of the knee motor.
    pub shunt: ShuntConfig,
    /// IMU (LSM9DS1) on link 1.
    pub imu: ImuConfig,
}

/// Optical incremental encoder on the motor shaft.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpticalConfig {
    /// Counts per motor revolution after quadrature decoding (4 × lines).
    pub counts_per_rev: u32,
}

/// Hall absolute encoders.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HallConfig {
    /// Resolution in bits (counts per joint revolution = 2^bits).
    pub bits: u32,
    /// Standard deviation of the reading noise, in counts.
    pub noise_counts: f64,
    /// Reading of the pivot encoder at q1 = 0, in counts.
    pub pivot_zero_counts: u32,
    /// Reading of the knee encoder at q2 = 0, in counts.
    pub knee_zero_counts: u32,
}

/// Current-shunt monitor with an ADC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShuntConfig {
    /// ADC resolution in bits; the code range is bipolar around mid-scale.
    pub adc_bits: u32,
    /// Current at full scale (± this value).
    pub full_scale_a: f64,
    /// Standard deviation of the current noise.
    pub noise_a: f64,
    /// Offset of the current reading (part of the realistic sensor; 0 = calibrated).
    pub offset_a: f64,
}

/// IMU on link 1 (accelerometer + gyroscope, LSM9DS1-like).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    /// Distance l_s from the pivot to the IMU along link 1.
    pub distance_m: f64,
    /// Output data rate; must divide the bench rate (the last sample is held in between).
    pub rate_hz: f64,
    /// Accelerometer full scale: 2, 4, 8 or 16 g.
    pub accel_range_g: u32,
    /// Accelerometer white-noise density (continuous-time σ).
    pub accel_noise_density_m_s2_rthz: f64,
    /// Constant accelerometer bias per axis (x_s, y_s, z_s), part of the noise model.
    pub accel_bias_m_s2: [f64; 3],
    /// Gyroscope full scale: 245, 500 or 2000 °/s.
    pub gyro_range_dps: u32,
    /// Gyroscope white-noise density.
    pub gyro_noise_density_rad_s_rthz: f64,
    /// Gyroscope bias random walk (rate of the Wiener process driving the bias).
    pub gyro_bias_random_walk_rad_s2_rthz: f64,
}

impl ImuConfig {
    /// Accelerometer LSB in m/s² (LSM9DS1 sensitivities), assuming `accel_range_g` was validated.
    pub fn accel_lsb_m_s2(&self, g: f64) -> f64 {
        let mg_per_lsb = match self.accel_range_g {
            2 => 0.061,
            4 => 0.122,
            8 => 0.244,
            _ => 0.732,
        };
        mg_per_lsb * 1e-3 * g
    }
    /// Gyroscope LSB in rad/s (LSM9DS1 sensitivities).
    pub fn gyro_lsb_rad_s(&self) -> f64 {
        let mdps_per_lsb: f64 = match self.gyro_range_dps {
            245 => 8.75,
            500 => 17.5,
            _ => 70.0,
        };
        (mdps_per_lsb * 1e-3).to_radians()
    }
}

impl Default for OpticalConfig {
    fn default() -> Self {
        Self {
            counts_per_rev: 4096,
        }
    }
}

impl Default for HallConfig {
    fn default() -> Self {
        Self {
            bits: 14,
            noise_counts: 0.7,
            pivot_zero_counts: 8192,
            knee_zero_counts: 4100,
        }
    }
}

impl Default for ShuntConfig {
    fn default() -> Self {
        Self {
            adc_bits: 12,
            full_scale_a: 5.0,
            noise_a: 0.004,
            offset_a: 0.0,
        }
    }
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            distance_m: 0.20,
            rate_hz: 1000.0,
            accel_range_g: 4,
            accel_noise_density_m_s2_rthz: 1.5e-3,
            accel_bias_m_s2: [0.0; 3],
            gyro_range_dps: 500,
            gyro_noise_density_rad_s_rthz: 2.6e-4,
            gyro_bias_random_walk_rad_s2_rthz: 1e-4,
        }
    }
}

impl SensorsConfig {
    /// Check `[sensors]` and its subsections (the IMU rate against the bench rate is checked by
    /// [`super::RigConfig::validate`], which sees both).
    pub fn validate(&self) -> Result<(), InvalidValue> {
        positive(&[
            ("sensors.shunt.full_scale_a", self.shunt.full_scale_a),
            ("sensors.imu.distance_m", self.imu.distance_m),
        ])?;
        non_negative(&[
            ("sensors.hall.noise_counts", self.hall.noise_counts),
            ("sensors.shunt.noise_a", self.shunt.noise_a),
            (
                "sensors.imu.accel_noise_density_m_s2_rthz",
                self.imu.accel_noise_density_m_s2_rthz,
            ),
            (
                "sensors.imu.gyro_noise_density_rad_s_rthz",
                self.imu.gyro_noise_density_rad_s_rthz,
            ),
        ])?;
        if self.optical.counts_per_rev == 0 {
            return Err(InvalidValue::new(
                "sensors.optical.counts_per_rev",
                "must be > 0",
            ));
        }
        if !(8..=24).contains(&self.hall.bits) {
            return Err(InvalidValue::new(
                "sensors.hall.bits",
                format!("must be 8..=24, got {}", self.hall.bits),
            ));
        }
        let hall_span = 1u32 << self.hall.bits;
        if self.hall.pivot_zero_counts >= hall_span {
            return Err(InvalidValue::new(
                "sensors.hall.pivot_zero_counts",
                format!("must be below 2^bits = {hall_span}"),
            ));
        }
        if self.hall.knee_zero_counts >= hall_span {
            return Err(InvalidValue::new(
                "sensors.hall.knee_zero_counts",
                format!("must be below 2^bits = {hall_span}"),
            ));
        }
        if !(8..=16).contains(&self.shunt.adc_bits) {
            return Err(InvalidValue::new(
                "sensors.shunt.adc_bits",
                format!("must be 8..=16, got {}", self.shunt.adc_bits),
            ));
        }
        if ![2, 4, 8, 16].contains(&self.imu.accel_range_g) {
            return Err(InvalidValue::new(
                "sensors.imu.accel_range_g",
                format!("must be 2, 4, 8 or 16, got {}", self.imu.accel_range_g),
            ));
        }
        if ![245, 500, 2000].contains(&self.imu.gyro_range_dps) {
            return Err(InvalidValue::new(
                "sensors.imu.gyro_range_dps",
                format!("must be 245, 500 or 2000, got {}", self.imu.gyro_range_dps),
            ));
        }
        Ok(())
    }
}
