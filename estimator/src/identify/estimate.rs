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
    /// latent-q1 ML, see `identify::latent`), and the friction law's part where one is folded in
    /// ([`with_law_sigma`](Self::with_law_sigma)).
    pub sigma: Beta,
    /// σ(β̂) from the Fisher matrix alone — right only if the model and the noise levels are —
    /// where the method states a robust σ besides it (the latent-q1 ML); `None` otherwise.
    pub sigma_model: Option<Beta>,
    /// σ(β̂) from choosing the friction law from the session (`discrepancy::friction::LawSpread`),
    /// already in [`sigma`](Self::sigma); `None` where the law was given, or the method is not the
    /// one the law was chosen with.
    pub sigma_law: Option<Beta>,
    /// Wall-clock runtime of the estimator (after preprocessing) [s].
    pub runtime_s: f64,
    /// Iterations (re-weighting passes for WLS, Gauss–Newton/LM iterations for ML).
    pub iterations: usize,
    /// Final value of the estimator's cost (½ Σ weighted residual², per method's weighting).
    pub cost: f64,
    /// Estimated gyro bias [rad/s] (latent ML with bias enabled).
    pub gyro_bias_rad_s: Option<f64>,
    /// The pivot row's noise level chosen by the marginal likelihood [N·m] (the latent ML,
    /// `identify::pivot_noise::choose_pivot_sigma`); `None` where it was not chosen.
    pub pivot_sigma_nm: Option<f64>,
    /// Physical-consistency check of β̂.
    pub consistency: Consistency,
}

impl Estimate {
    /// This estimate with the friction law's σ `law` folded into the stated σ (added in
    /// quadrature: the spread across laws the data cannot tell apart is independent of the
    /// sampling spread of one law's fit) and kept apart in [`sigma_law`](Self::sigma_law).
    pub fn with_law_sigma(mut self, law: Beta) -> Self {
        self.sigma = self.sigma.zip_map(&law, |s, l| s.hypot(l));
        self.sigma_law = Some(law);
        self
    }
}
