//! Running one identification method on prepared data, and scoring an estimate against a known truth.

use std::time::Instant;

use super::consistency::Consistency;
use super::error::IdentifyError;
use super::estimate::Estimate;
use super::method::Method;
use super::prepare::Prepared;
use super::settings::IdentifySettings;
use super::{hekf, mle_imu, pivot_noise, rls, wls};
use crate::model::leg::{Beta, N_BETA};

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
        Method::MlLatent => pivot_noise::ml_latent_at_chosen_pivot(data, &settings.latent)?,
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
