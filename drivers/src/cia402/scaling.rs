//! Torque scaling: knee torque in N·m ↔ CiA 402 per-mille of the motor's rated torque (0x6076).

/// Converts between knee torque and the drive's per-mille torque units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueScale {
    /// Motor rated torque 0x6076 [mN·m], at the motor shaft.
    pub rated_motor_mnm: f64,
    /// Gear ratio N (knee torque = N × motor torque).
    pub gear_ratio: f64,
}

impl TorqueScale {
    /// Knee torque [N·m] corresponding to 1000 ‰.
    pub fn rated_knee_nm(&self) -> f64 {
        self.rated_motor_mnm * 1e-3 * self.gear_ratio
    }

    /// Per-mille set-point for a knee torque, rounded and clamped to ±`limit_permille`.
    pub fn knee_nm_to_permille(&self, tau_nm: f64, limit_permille: u16) -> i16 {
        let rated = self.rated_knee_nm();
        if !(rated > 0.0) || !tau_nm.is_finite() {
            return 0;
        }
        let lim = f64::from(limit_permille.min(i16::MAX as u16));
        (tau_nm / rated * 1000.0).round().clamp(-lim, lim) as i16
    }

    /// Knee torque [N·m] for a per-mille value.
    pub fn permille_to_knee_nm(&self, permille: i16) -> f64 {
        f64::from(permille) * 1e-3 * self.rated_knee_nm()
    }

    /// Per-mille value for a knee torque limit, rounded down (for 0x6072).
    pub fn limit_permille(&self, tau_max_nm: f64) -> u16 {
        let rated = self.rated_knee_nm();
        if !(rated > 0.0) || !(tau_max_nm >= 0.0) {
            return 0;
        }
        (tau_max_nm / rated * 1000.0)
            .floor()
            .clamp(0.0, f64::from(u16::MAX)) as u16
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_and_clamps() {
        let s = TorqueScale {
            rated_motor_mnm: 60.0,
            gear_ratio: 51.0,
        };
        assert!((s.rated_knee_nm() - 3.06).abs() < 1e-12);
        assert_eq!(s.knee_nm_to_permille(1.53, 1000), 500);
        assert_eq!(s.knee_nm_to_permille(-1.53, 1000), -500);
        assert_eq!(s.knee_nm_to_permille(10.0, 800), 800);
        assert_eq!(s.knee_nm_to_permille(f64::NAN, 800), 0);
        assert!((s.permille_to_knee_nm(500) - 1.53).abs() < 1e-12);
        assert_eq!(s.limit_permille(3.0), 980);
        let zero = TorqueScale {
            rated_motor_mnm: 0.0,
            gear_ratio: 51.0,
        };
        assert_eq!(zero.knee_nm_to_permille(1.0, 1000), 0);
    }
}
