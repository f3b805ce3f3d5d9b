//! Conversion of raw sensor readings to SI values in the project's conventions.

use std::f64::consts::TAU;

use crate::config::RigConfig;

use super::wrap_pi;

/// Calibration constants derived from a rig configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Optical encoder counts per radian of *knee* angle (motor counts × gear ratio / 2π).
    pub optical_counts_per_rad: f64,
    /// Hall counts per joint revolution (2^bits).
    pub hall_span: u32,
    /// Hall reading at q1 = 0.
    pub hall_pivot_zero: u32,
    /// Hall reading at q2 = 0.
    pub hall_knee_zero: u32,
    /// Shunt ADC code at zero current (mid-scale).
    pub shunt_mid_code: i32,
    /// Shunt ADC highest code.
    pub shunt_max_code: i32,
    /// Amperes per shunt ADC code.
    pub shunt_amps_per_code: f64,
    /// Knee torque per ampere (k_t · N).
    pub knee_torque_per_amp: f64,
    /// Accelerometer m/s² per count.
    pub accel_lsb: f64,
    /// Gyroscope rad/s per count.
    pub gyro_lsb: f64,
}

impl Calibration {
    /// Calibration of the rig described by `cfg`.
    pub fn from_config(cfg: &RigConfig) -> Self {
        let s = &cfg.sensors;
        let codes = 1i32 << s.shunt.adc_bits;
        Self {
            optical_counts_per_rad: f64::from(s.optical.counts_per_rev) * cfg.motor.gear_ratio
                / TAU,
            hall_span: 1u32 << s.hall.bits,
            hall_pivot_zero: s.hall.pivot_zero_counts,
            hall_knee_zero: s.hall.knee_zero_counts,
            shunt_mid_code: codes / 2,
            shunt_max_code: codes - 1,
            shunt_amps_per_code: 2.0 * s.shunt.full_scale_a / f64::from(codes),
            knee_torque_per_amp: cfg.motor.knee_torque_per_amp(),
            accel_lsb: s.imu.accel_lsb_m_s2(cfg.leg.gravity_m_s2),
            gyro_lsb: s.imu.gyro_lsb_rad_s(),
        }
    }

    /// Knee angle q2 [rad] from optical encoder counts (0 counts ↔ q2 = 0 after homing).
    pub fn optical_rad(&self, counts: i64) -> f64 {
        counts as f64 / self.optical_counts_per_rad
    }

    /// Optical counts for a knee angle (rounded to the nearest count).
    pub fn optical_counts(&self, q2_rad: f64) -> i64 {
        (q2_rad * self.optical_counts_per_rad).round() as i64
    }

    fn hall_rad(&self, counts: u32, zero: u32) -> f64 {
        let span = f64::from(self.hall_span);
        wrap_pi((f64::from(counts) - f64::from(zero)) * TAU / span)
    }

    /// Pivot angle q1 [rad] in (−π, π] from the pivot Hall encoder.
    pub fn hall_pivot_rad(&self, counts: u32) -> f64 {
        self.hall_rad(counts, self.hall_pivot_zero)
    }

    /// Knee angle q2 [rad] in (−π, π] from the knee Hall encoder.
    pub fn hall_knee_rad(&self, counts: u32) -> f64 {
        self.hall_rad(counts, self.hall_knee_zero)
    }

    /// Hall reading for an angle, given as a real number of counts (noise may be added before rounding).
    pub fn hall_counts(&self, angle_rad: f64, zero: u32, extra_counts: f64) -> u32 {
        let span = i64::from(self.hall_span);
        let c = (angle_rad * f64::from(self.hall_span) / TAU + f64::from(zero) + extra_counts)
            .round() as i64;
        c.rem_euclid(span) as u32
    }

    /// Motor current [A] from a shunt ADC code.
    pub fn current_a(&self, code: u16) -> f64 {
        f64::from(i32::from(code) - self.shunt_mid_code) * self.shunt_amps_per_code
    }

    /// Shunt ADC code for a current, saturated to the ADC range.
    pub fn shunt_code(&self, current_a: f64) -> u16 {
        let c =
            (current_a / self.shunt_amps_per_code).round() as i64 + i64::from(self.shunt_mid_code);
        c.clamp(0, i64::from(self.shunt_max_code)) as u16
    }

    /// Knee torque [N·m] from a shunt ADC code.
    pub fn knee_torque_nm(&self, code: u16) -> f64 {
        self.current_a(code) * self.knee_torque_per_amp
    }

    /// Acceleration [m/s²] from accelerometer counts.
    pub fn accel_m_s2(&self, counts: i16) -> f64 {
        f64::from(counts) * self.accel_lsb
    }

    /// Angular rate [rad/s] from gyroscope counts.
    pub fn gyro_rad_s(&self, counts: i16) -> f64 {
        f64::from(counts) * self.gyro_lsb
    }

    /// Accelerometer counts for an acceleration, saturated to the i16 range.
    pub fn accel_counts(&self, a: f64) -> i16 {
        saturate_i16(a / self.accel_lsb)
    }

    /// Gyroscope counts for an angular rate, saturated to the i16 range.
    pub fn gyro_counts(&self, w: f64) -> i16 {
        saturate_i16(w / self.gyro_lsb)
    }
}

fn saturate_i16(x: f64) -> i16 {
    x.round()
        .clamp(f64::from(i16::MIN + 1), f64::from(i16::MAX)) as i16
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_within_one_lsb() {
        let c = Calibration::from_config(&RigConfig::default());
        for &q in &[-1.3, -0.2, 0.0, 0.7, 1.5] {
            assert!(
                (c.optical_rad(c.optical_counts(q)) - q).abs()
                    <= 0.5 / c.optical_counts_per_rad + 1e-15
            );
            let h = c.hall_counts(q, c.hall_pivot_zero, 0.0);
            assert!((c.hall_pivot_rad(h) - q).abs() <= 0.5 * TAU / f64::from(c.hall_span) + 1e-12);
        }
        for &i in &[-4.9, -1.0, 0.0, 0.3, 4.9] {
            assert!(
                (c.current_a(c.shunt_code(i)) - i).abs() <= 0.5 * c.shunt_amps_per_code + 1e-12
            );
        }
        assert_eq!(c.shunt_code(100.0) as i32, c.shunt_max_code);
        assert_eq!(c.shunt_code(-100.0), 0);
        assert_eq!(c.accel_counts(1e9), i16::MAX);
    }

    #[test]
    fn hall_wraps_across_zero_count() {
        let mut cfg = RigConfig::default();
        cfg.sensors.hall.pivot_zero_counts = 3;
        let c = Calibration::from_config(&cfg);
        let h = c.hall_counts(-0.01, 3, 0.0);
        assert!(h > 16000, "reading wrapped to the top of the range: {h}");
        assert!((c.hall_pivot_rad(h) + 0.01).abs() < 4e-4);
    }
}
