//! [`OnlineFilter`]: the UKF or the EKF, with or without the gyro-bias state, behind one interface.

use super::ekf::Ekf;
use super::error::OnlineError;
use super::estimate::Estimate;
use super::measurement::Measurement;
use super::params::FilterParams;
use super::settings::{FilterKind, FilterSettings};
use super::ukf::Ukf;

/// A UKF or EKF with or without the gyro-bias state, behind one interface.
#[derive(Debug, Clone)]
pub enum OnlineFilter {
    /// UKF, chain state only.
    Ukf4(Ukf<4>),
    /// UKF with gyro bias.
    Ukf5(Ukf<5>),
    /// EKF, chain state only.
    Ekf4(Ekf<4>),
    /// EKF with gyro bias.
    Ekf5(Ekf<5>),
}

impl OnlineFilter {
    /// A filter for `params` and `settings`. The bias state is used only if the gyroscope is.
    pub fn new(params: &FilterParams, settings: &FilterSettings) -> Result<Self, OnlineError> {
        let bias = settings.gyro_bias && settings.sensors.gyro();
        Ok(match (settings.kind, bias) {
            (FilterKind::Ukf, false) => Self::Ukf4(Ukf::new(params, settings)?),
            (FilterKind::Ukf, true) => Self::Ukf5(Ukf::new(params, settings)?),
            (FilterKind::Ekf, false) => Self::Ekf4(Ekf::new(params, settings)?),
            (FilterKind::Ekf, true) => Self::Ekf5(Ekf::new(params, settings)?),
        })
    }

    /// Correct with the measurement of t_k, return the estimate at t_k, predict t_{k+1} under the knee
    /// torque `u_tau` [N·m] applied from t_k on. Allocation-free.
    pub fn step(&mut self, u_tau: f64, meas: &Measurement) -> Estimate {
        match self {
            Self::Ukf4(f) => f.step(u_tau, meas),
            Self::Ukf5(f) => f.step(u_tau, meas),
            Self::Ekf4(f) => f.step(u_tau, meas),
            Self::Ekf5(f) => f.step(u_tau, meas),
        }
    }

    /// Number of states (4, or 5 with the gyro bias).
    pub fn state_dim(&self) -> usize {
        match self {
            Self::Ukf4(_) | Self::Ekf4(_) => 4,
            Self::Ukf5(_) | Self::Ekf5(_) => 5,
        }
    }
}
