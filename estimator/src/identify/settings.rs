//! Settings of every estimator of the harness.

use super::hekf::HekfSettings;
use super::latent::LatentSettings;
use super::mle_imu::MleImuSettings;
use super::prepare::PrepSettings;
use super::rls::RlsSettings;

/// Settings of every estimator of the harness.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IdentifySettings {
    /// Preprocessing (filters, central differences, decimation).
    pub prep: PrepSettings,
    /// Latent-q1 ML settings.
    pub latent: LatentSettings,
    /// MLE-IMU settings.
    pub mle_imu: MleImuSettings,
    /// RLS settings.
    pub rls: RlsSettings,
    /// HEKF settings.
    pub hekf: HekfSettings,
}
