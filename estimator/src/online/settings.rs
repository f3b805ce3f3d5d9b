//! Everything that configures a filter besides the parameters: algorithm, sensor set, noise model and
//! initial state.

use crate::config::RigConfig;
use crate::sensors::calibration::Calibration;

/// The filter algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FilterKind {
    /// Unscented Kalman filter (2n sigma points, equal weights, as in thesis section 4.2).
    Ukf,
    /// Extended Kalman filter (analytic Jacobians, thesis section 4.1).
    Ekf,
}

impl FilterKind {
    /// Both, in report order.
    pub const ALL: [FilterKind; 2] = [FilterKind::Ukf, FilterKind::Ekf];

    /// Stable id: `ukf`, `ekf`.
    pub fn id(self) -> &'static str {
        match self {
            FilterKind::Ukf => "ukf",
            FilterKind::Ekf => "ekf",
        }
    }

    /// Parse an id.
    pub fn from_id(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == s)
    }
}

/// Which sensors feed the filter (the optical knee encoder always does).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SensorSet {
    /// Optical encoder q2 only (q1 observable only through the dynamics).
    Encoder,
    /// Encoder and gyroscope ω_z.
    EncoderGyro,
    /// Encoder and accelerometer (a_x, a_y).
    EncoderAccel,
    /// Encoder, accelerometer and gyroscope.
    All,
}

impl SensorSet {
    /// The four setups, in the order of Tables 4.2/4.3.
    pub const ALL: [SensorSet; 4] = [
        SensorSet::Encoder,
        SensorSet::EncoderGyro,
        SensorSet::EncoderAccel,
        SensorSet::All,
    ];

    /// Stable id: `enc`, `enc+gyro`, `enc+accel`, `all`.
    pub fn id(self) -> &'static str {
        match self {
            SensorSet::Encoder => "enc",
            SensorSet::EncoderGyro => "enc+gyro",
            SensorSet::EncoderAccel => "enc+accel",
            SensorSet::All => "all",
        }
    }

    /// Parse an id.
    pub fn from_id(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == s)
    }

    /// Whether the gyroscope is used.
    pub fn gyro(self) -> bool {
        matches!(self, SensorSet::EncoderGyro | SensorSet::All)
    }

    /// Whether the accelerometer is used.
    pub fn accel(self) -> bool {
        matches!(self, SensorSet::EncoderAccel | SensorSet::All)
    }
}

/// Default generalized-torque process noise per sample [N·m] (tuned in `docs/estimation.md`).
pub const DEFAULT_SIGMA_TAU_NM: f64 = 0.2;

/// Noise model of the filters: measurement standard deviations and the process noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSettings {
    /// Optical encoder q2 [rad].
    pub sigma_q2_rad: f64,
    /// Accelerometer, per axis [m/s²].
    pub sigma_accel_m_s2: f64,
    /// Gyroscope [rad/s].
    pub sigma_gyro_rad_s: f64,
    /// Generalized-torque process noise per sample (pivot, knee) [N·m]: shunt noise and model error.
    pub sigma_tau_nm: [f64; 2],
    /// Floor added to the position variance per step [rad].
    pub floor_q_rad: f64,
    /// Floor added to the velocity variance per step [rad/s].
    pub floor_qd_rad_s: f64,
    /// Gyro bias random walk [rad/s/√s].
    pub bias_random_walk: f64,
}

impl NoiseSettings {
    /// From the rig's sensor specification: encoder quantization, IMU noise densities at the IMU rate
    /// plus quantization; the generalized-torque process noise ([`DEFAULT_SIGMA_TAU_NM`], at least
    /// the shunt noise as knee torque) and the floors are tuning values (see `docs/estimation.md`).
    pub fn from_rig(rig: &RigConfig) -> Self {
        let cal = Calibration::from_config(rig);
        let imu = &rig.sensors.imu;
        let q2_step = 1.0 / cal.optical_counts_per_rad;
        let fs = imu.rate_hz;
        let accel = ((imu.accel_noise_density_m_s2_rthz.powi(2) * fs)
            + cal.accel_lsb.powi(2) / 12.0)
            .sqrt();
        let gyro =
            ((imu.gyro_noise_density_rad_s_rthz.powi(2) * fs) + cal.gyro_lsb.powi(2) / 12.0).sqrt();
        let shunt_tau = rig.sensors.shunt.noise_a * cal.knee_torque_per_amp;
        Self {
            sigma_q2_rad: (q2_step / 12f64.sqrt()).max(1e-6),
            sigma_accel_m_s2: accel.max(1e-4),
            sigma_gyro_rad_s: gyro.max(1e-5),
            // Model error dominates the shunt noise (≈ 0.006 N·m on the default rig); 0.2 N·m keeps
            // the filters consistent with 10 %-wrong β at little cost with the correct β.
            sigma_tau_nm: [DEFAULT_SIGMA_TAU_NM, DEFAULT_SIGMA_TAU_NM.max(shunt_tau)],
            floor_q_rad: 1e-7,
            floor_qd_rad_s: 1e-5,
            bias_random_walk: imu.gyro_bias_random_walk_rad_s2_rthz.max(1e-6),
        }
    }
}

/// Initial state and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialSettings {
    /// Initial guess of q1 [rad] when the accelerometer is not used (0 = hanging).
    pub q1_rad: f64,
    /// Take the initial q1 from the first accelerometer sample (atan2(a_x, a_y), leg assumed at rest)
    /// when the sensor set uses the accelerometer.
    pub q1_from_accel: bool,
    /// Initial standard deviation of q1 [rad].
    pub sigma_q1_rad: f64,
    /// Initial standard deviation of q2 [rad].
    pub sigma_q2_rad: f64,
    /// Initial standard deviation of q̇1, q̇2 [rad/s].
    pub sigma_qd_rad_s: f64,
    /// Initial standard deviation of the gyro bias [rad/s].
    pub sigma_bias_rad_s: f64,
}

impl Default for InitialSettings {
    fn default() -> Self {
        Self {
            q1_rad: 0.0,
            q1_from_accel: true,
            sigma_q1_rad: 0.1,
            sigma_q2_rad: 1e-3,
            sigma_qd_rad_s: 0.1,
            sigma_bias_rad_s: 0.02,
        }
    }
}

/// Everything that configures a filter besides the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// UKF or EKF.
    pub kind: FilterKind,
    /// Sensor set.
    pub sensors: SensorSet,
    /// Estimate a gyro bias (5th state). Only meaningful when the gyroscope is used.
    pub gyro_bias: bool,
    /// Noise model.
    pub noise: NoiseSettings,
    /// Initial state.
    pub initial: InitialSettings,
    /// Coulomb smoothing v_s of the filter's friction model [rad/s] (0 = sign(), unusable by the EKF).
    pub coulomb_smoothing_rad_s: f64,
    /// RK4 sub-steps of the prediction per sample period.
    pub substeps: u32,
}

impl FilterSettings {
    /// Defaults for `rig`: noise from the sensor specification, the rig's Coulomb smoothing, one RK4
    /// step per period, gyro bias estimated when the gyroscope is used.
    pub fn new(kind: FilterKind, sensors: SensorSet, rig: &RigConfig) -> Self {
        Self {
            kind,
            sensors,
            gyro_bias: sensors.gyro(),
            noise: NoiseSettings::from_rig(rig),
            initial: InitialSettings::default(),
            coulomb_smoothing_rad_s: rig.simulation.coulomb_smoothing_rad_s.max(1e-3),
            substeps: 1,
        }
    }
}
