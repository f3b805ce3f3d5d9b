//! Sensor models of the bench and their calibration (raw reading → SI, in the project's conventions).
//!
//! * [`imu_kinematics`] — the exact IMU measurement model on link 1 (see `docs/conventions.md`).
//! * [`calibration::Calibration`] — raw counts/codes to SI values, used by the daemon on real and
//!   simulated devices alike.
//! * [`noise::SensorNoise`] — the stochastic parts (white noise, bias random walk, quantization), which
//!   can all be switched off together ("ideal sensors").

pub mod calibration;
pub mod noise;

/// Accelerometer (proper acceleration, sensor frame x_s, y_s, z_s) and gyroscope readings of an ideal IMU
/// on link 1 at distance `l_s` from the pivot:
/// a_x = l_s q̈1 + g sin q1, a_y = l_s q̇1² + g cos q1, a_z = 0; ω = (0, 0, q̇1).
pub fn imu_kinematics(q1: f64, qd1: f64, qdd1: f64, l_s: f64, g: f64) -> ([f64; 3], [f64; 3]) {
    let (s1, c1) = q1.sin_cos();
    (
        [l_s * qdd1 + g * s1, l_s * qd1 * qd1 + g * c1, 0.0],
        [0.0, 0.0, qd1],
    )
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut w = a.rem_euclid(t);
    if w > std::f64::consts::PI {
        w -= t;
    }
    w
}
