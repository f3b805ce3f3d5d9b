//! The result of one estimator.

use super::consistency::Consistency;
use super::method::Method;
use crate::model::leg::Beta;

/// Result of one estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The method.
    pub method: Method,
    /// β̂1…β̂9 in the order of (3.85).
    pub beta: Beta,
    /// Standard deviations of β̂ as the method states them: the asymptotic covariance of the
    /// estimator (Cramér–Rao where the method has nothing else; the robust sandwich for the
    /// latent-q1 ML, see `identify::latent`).
    pub sigma: Beta,
    /// σ(β̂) from the Fisher matrix alone — right only if the model and the noise levels are —
    /// where the method states a robust σ besides it (the latent-q1 ML); `None` otherwise.
    pub sigma_model: Option<Beta>,
    /// Wall-clock runtime of the estimator (after preprocessing) [s].
    pub runtime_s: f64,
    /// Iterations (re-weighting passes for WLS, Gauss–Newton/LM iterations for ML).
    pub iterations: usize,
    /// Final value of the estimator's cost (½ Σ weighted residual², per method's weighting).
    pub cost: f64,
    /// Estimated gyro bias [rad/s] (latent ML with bias enabled).
    pub gyro_bias_rad_s: Option<f64>,
    /// Physical-consistency check of β̂.
    pub consistency: Consistency,
}
