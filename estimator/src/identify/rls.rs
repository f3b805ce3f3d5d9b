//! Recursive least squares (thesis 2.5.4), one of the thesis's comparison methods.
//!
//! The regressor is the WLS-IMU one: sin q1 and cos q1 from the accelerometer through the measurement
//! model, q̇1 from the filtered gyroscope, q̈1 from its central difference, q2 and its derivatives by
//! filtered central differences of the optical encoder, the knee's Coulomb column filtered like the
//! torque (see [`super::wls::wls_imu`]). At every sample
//! the two rows of τ = Z β (pivot row with target 0, knee row with the filtered measured torque) update
//! the estimate:
//!
//! * K = P Zᵀ (Z P Zᵀ + R)⁻¹, β̂ ← β̂ + K (y_τ − Z β̂),
//! * P ← (1 − K Z) P (1 − K Z)ᵀ + K R Kᵀ (Joseph form, (2.76)).
//!
//! R = B Σ_u Bᵀ has rank 1 for the leg (only the knee is actuated), so, as the thesis prescribes, it is
//! regularized: R = B Σ_u Bᵀ + δ 1 with δ = ε σ_u². σ_u² is the variance of the torque measurement,
//! estimated as the variance of (raw − low-passed) knee torque unless given. δ is "small" in absolute
//! terms (the default ε = 1 makes it the torque variance, ~1e-5 N²·m² on the default rig); a much
//! smaller δ lets the pivot row, whose residual is dominated by the IMU-derived regressor errors,
//! outweigh the knee row that fixes the scale of β: on a noisy 10 s session ε = 1e-2 biased β1…β5 by
//! −4 % and ε = 1e-4 by −80 %, against < 0.5 % for ε = 1 … 100. The final P is
//! the covariance of β̂ under that noise model; σ(β̂) is reported from P scaled by the reduced χ² of the
//! final residuals (the residual variance relative to R), as for the batch WLS.

use nalgebra::{SMatrix, SVector};

use super::consistency::Consistency;
use super::error::IdentifyError;
use super::estimate::Estimate;
use super::method::Method;
use super::prepare::Prepared;
use super::regressor::{Sample, dot, rows_with_knee_coulomb};
use super::wls::narrow_knee_coulomb_column;
use crate::model::leg::{Beta, N_BETA};

type M9 = SMatrix<f64, N_BETA, N_BETA>;
type Z2 = SMatrix<f64, 2, N_BETA>;

/// Settings of the RLS estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct RlsSettings {
    /// Initial parameter estimate β̂(0).
    pub initial_beta: Beta,
    /// Initial covariance P(0) = p0 · 1 [β units²]; large means an uninformative start.
    pub initial_variance: f64,
    /// Relative regularization ε of the rank-deficient R: R = B Σ_u Bᵀ + ε σ_u² 1.
    pub pivot_regularization: f64,
    /// Torque-measurement variance σ_u² [N²·m²]; `None` estimates it from the data.
    pub torque_variance: Option<f64>,
}

impl Default for RlsSettings {
    fn default() -> Self {
        Self {
            initial_beta: Beta::zeros(),
            initial_variance: 100.0,
            pivot_regularization: 1.0,
            torque_variance: None,
        }
    }
}

/// Variance of the high-frequency part (raw − low-passed) of the knee torque: the measurement noise
/// when the excitation lives well below the low-pass cut-off.
pub fn torque_noise_variance(p: &Prepared) -> f64 {
    let n = p.len().max(1) as f64;
    p.tau2
        .iter()
        .zip(&p.tau2_f)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / n
}

/// The IMU-based samples of WLS-IMU.
pub(crate) fn imu_samples(p: &Prepared) -> Vec<Sample> {
    (0..p.len())
        .map(|k| Sample {
            s1: p.s1_imu[k],
            c1: p.c1_imu[k],
            qd1: p.qd1_imu[k],
            qdd1: p.qdd1_imu[k],
            q2: p.q2[k],
            qd2: p.qd2[k],
            qdd2: p.qdd2[k],
        })
        .collect()
}

/// Recursive least squares over the prepared session, in time order.
pub fn rls(p: &Prepared, s: &RlsSettings) -> Result<Estimate, IdentifyError> {
    if !(s.initial_variance > 0.0) || !(s.pivot_regularization > 0.0) {
        return Err(IdentifyError::Settings(
            "rls: initial_variance and pivot_regularization must be > 0".into(),
        ));
    }
    let var_u = s
        .torque_variance
        .unwrap_or_else(|| torque_noise_variance(p))
        .max(1e-16);
    let delta = s.pivot_regularization * var_u;
    let r = SMatrix::<f64, 2, 2>::new(delta, 0.0, 0.0, var_u + delta);
    let r_inv = [1.0 / r[(0, 0)], 1.0 / r[(1, 1)]];
    let samples = imu_samples(p);
    let mut beta = s.initial_beta;
    let mut cov = M9::identity() * s.initial_variance;
    let eye = M9::identity();
    // The knee's Coulomb column through the common low-pass, as in the WLS methods.
    let ck2 = narrow_knee_coulomb_column(p);
    let rows = |k: usize, x: &Sample| rows_with_knee_coulomb(x, p.g, p.coulomb_vs, ck2[k]);
    for (k, (x, &t2)) in samples.iter().zip(&p.tau2_f).enumerate() {
        let (z1, z2) = rows(k, x);
        let z = Z2::from_fn(|i, j| if i == 0 { z1[j] } else { z2[j] });
        let y = SVector::<f64, 2>::new(0.0, t2);
        let pz = cov * z.transpose();
        let sm = z * pz + r;
        let Some(s_inv) = sm.try_inverse() else {
            return Err(IdentifyError::Numerical(
                "rls: innovation covariance is singular".into(),
            ));
        };
        let k = pz * s_inv;
        beta += k * (y - z * beta);
        let ikz = eye - k * z;
        cov = ikz * cov * ikz.transpose() + k * r * k.transpose();
    }
    if !beta.iter().chain(cov.iter()).all(|v| v.is_finite()) {
        return Err(IdentifyError::Numerical("rls: non-finite estimate".into()));
    }
    let bt: [f64; N_BETA] = std::array::from_fn(|i| beta[i]);
    let chi2: f64 = samples
        .iter()
        .zip(&p.tau2_f)
        .enumerate()
        .map(|(k, (x, &t2))| {
            let (z1, z2) = rows(k, x);
            let r1 = dot(&z1, &bt);
            let r2 = t2 - dot(&z2, &bt);
            r1 * r1 * r_inv[0] + r2 * r2 * r_inv[1]
        })
        .sum();
    let dof = (2.0 * samples.len() as f64 - N_BETA as f64).max(1.0);
    let scale = chi2 / dof;
    let sigma = Beta::from_fn(|i, _| (cov[(i, i)] * scale).max(0.0).sqrt());
    Ok(Estimate {
        method: Method::Rls,
        beta,
        sigma,
        sigma_model: None,
        sigma_law: None,
        runtime_s: 0.0,
        iterations: 1,
        cost: 0.5 * chi2,
        gyro_bias_rad_s: None,
        pivot_sigma_nm: None,
        consistency: Consistency::default(),
    })
}
