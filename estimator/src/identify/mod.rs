//! Identification of the leg's parameters β1…β9 (thesis (3.85)) from a recorded or simulated session.
//!
//! Data flow: a session (`Vec<InterchangeRow>` + [`RigConfig`]) becomes a [`dataset::Dataset`]
//! (column vectors, sampling period, l_s, g); [`prepare::Prepared`] low-pass filters it with the
//! zero-phase Butterworth of [`filter`] and forms filtered central differences ([`diff`]); every
//! estimator ([`wls`], [`latent`]) maps the prepared data to an [`Estimate`] (β̂, σ(β̂), runtime,
//! iterations, physical consistency from [`consistency`]); [`validate`] simulates the identified model
//! open-loop on a validation session and scores it against the Hall benchmark.
//!
//! Methods (stable ids, used by the CLI and the JSON report):
//! * `wls_hall` — weighted least squares with q1 from the Hall encoder (the benchmark of Table 3.5);
//! * `wls_imu` — WLS-FCD with the q1 terms from the IMU measurement model;
//! * `mle_imu` — the MLE of thesis 3.3 over the IMU signals η and β, solved with its band structure;
//! * `ml_latent` — maximum likelihood over β and the latent pivot trajectory q1(t) (beyond the thesis);
//! * `rls` — recursive least squares (thesis 2.5.4), a comparison method;
//! * `hekf` — hybrid EKF on the state augmented with β (thesis 2.5.3), a comparison method.

pub mod consistency;
pub mod constrain;
pub mod dataset;
pub mod dense;
pub mod diff;
pub mod filter;
pub mod hekf;
pub mod latent;
pub mod mle_imu;
pub mod physical;
pub mod prepare;
pub mod regressor;
pub mod report;
pub mod rls;
pub mod study;
pub mod validate;
pub mod wls;

use std::time::Instant;

use serde::Serialize;

use crate::model::leg::{Beta, N_BETA};

pub use consistency::Consistency;
pub use dataset::Dataset;
pub use prepare::{PrepSettings, Prepared};

/// Errors of the identification.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// Invalid settings or a session too short for them.
    #[error("identification settings: {0}")]
    Settings(String),
    /// A numerical failure (singular normal equations, non-finite values, divergence).
    #[error("numerical failure: {0}")]
    Numerical(String),
}

/// An identification method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// WLS with q1 from the Hall encoder (benchmark).
    WlsHall,
    /// WLS-FCD with the q1 terms from the IMU.
    WlsImu,
    /// ML over β and the latent q1 trajectory.
    MlLatent,
    /// MLE over the IMU signals η and β (thesis 3.3), banded.
    MleImu,
    /// Recursive least squares (thesis 2.5.4) on the WLS-IMU regressor.
    Rls,
    /// Hybrid EKF over the state augmented with β (thesis 2.5.3).
    Hekf,
}

impl Method {
    /// All methods, in report order.
    pub const ALL: [Method; 6] = [
        Method::WlsHall,
        Method::WlsImu,
        Method::MleImu,
        Method::MlLatent,
        Method::Rls,
        Method::Hekf,
    ];

    /// Stable id (`wls_hall`, `wls_imu`, `ml_latent`).
    pub fn id(self) -> &'static str {
        match self {
            Method::WlsHall => "wls_hall",
            Method::WlsImu => "wls_imu",
            Method::MlLatent => "ml_latent",
            Method::MleImu => "mle_imu",
            Method::Rls => "rls",
            Method::Hekf => "hekf",
        }
    }

    /// Table label.
    pub fn label(self) -> &'static str {
        match self {
            Method::WlsHall => "WLS-Hall",
            Method::WlsImu => "WLS-IMU",
            Method::MlLatent => "ML-latent-q1",
            Method::MleImu => "MLE-IMU",
            Method::Rls => "RLS",
            Method::Hekf => "HEKF",
        }
    }

    /// Parse a stable id.
    pub fn from_id(s: &str) -> Option<Method> {
        Self::ALL.into_iter().find(|m| m.id() == s)
    }
}

/// Result of one estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// The method.
    pub method: Method,
    /// β̂1…β̂9 in the order of (3.85).
    pub beta: Beta,
    /// Standard deviations of β̂ (Cramér–Rao / asymptotic covariance of the estimator).
    pub sigma: Beta,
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

/// Settings of every estimator of the harness.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IdentifySettings {
    /// Preprocessing (filters, central differences, decimation).
    pub prep: PrepSettings,
    /// Latent-q1 ML settings.
    pub latent: latent::LatentSettings,
    /// MLE-IMU settings.
    pub mle_imu: mle_imu::MleImuSettings,
    /// RLS settings.
    pub rls: rls::RlsSettings,
    /// HEKF settings.
    pub hekf: hekf::HekfSettings,
}

/// Run `method` on prepared data.
pub fn run_method(
    method: Method,
    data: &Prepared,
    settings: &IdentifySettings,
) -> Result<Estimate, IdentifyError> {
    let start = Instant::now();
    let mut est = match method {
        Method::WlsHall => wls::wls_hall(data)?,
        Method::WlsImu => wls::wls_imu(data)?,
        Method::MlLatent => latent::ml_latent(data, &settings.latent)?,
        Method::MleImu => mle_imu::mle_imu(data, &settings.mle_imu)?,
        Method::Rls => rls::rls(data, &settings.rls)?,
        Method::Hekf => hekf::hekf(data, &settings.hekf)?,
    };
    est.runtime_s = start.elapsed().as_secs_f64();
    est.consistency = Consistency::check(&est.beta, data);
    Ok(est)
}

/// Relative errors (β̂ − β)/|β| per parameter, for known-truth studies.
pub fn relative_errors(est: &Beta, truth: &Beta) -> [f64; N_BETA] {
    std::array::from_fn(|i| (est[i] - truth[i]) / truth[i].abs().max(f64::MIN_POSITIVE))
}
