//! The identification methods and their stable ids.

use serde::Serialize;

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
