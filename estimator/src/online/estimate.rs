//! The filters' output at one sample.

/// The filter's output at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// q1, q2 [rad].
    pub q: [f64; 2],
    /// q̇1, q̇2 [rad/s].
    pub qd: [f64; 2],
    /// Estimated gyro bias [rad/s] (0 when not estimated).
    pub gyro_bias_rad_s: f64,
    /// Standard deviation of q1 [rad] from the filter's covariance.
    pub sigma_q1_rad: f64,
    /// Standard deviation of q̇1 [rad/s].
    pub sigma_qd1_rad_s: f64,
    /// How many times the filter has re-initialized itself after a numerical failure.
    pub resets: u32,
}
