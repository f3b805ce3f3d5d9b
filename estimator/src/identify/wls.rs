//! Weighted least squares on both rows of τ = Z β (thesis 3.2.3): the pivot row with τ1 = 0 and the
//! knee row with the measured torque. Weights are the inverse residual variances of each row,
//! estimated from an ordinary least-squares pass (two-step feasible WLS).

use nalgebra::{SMatrix, SVector};

use super::consistency::Consistency;
use super::error::IdentifyError;
use super::estimate::Estimate;
use super::method::Method;
use super::prepare::Prepared;
use super::regressor::{Sample, rows_vs, rows_with_knee_coulomb};
use crate::model::leg::{Beta, N_BETA};

type M9 = SMatrix<f64, N_BETA, N_BETA>;

/// WLS-Hall: q1, q̇1, q̈1 from the Hall encoder (filtered central differences).
pub fn wls_hall(p: &Prepared) -> Result<Estimate, IdentifyError> {
    let samples = (0..p.len()).map(|k| p.hall_sample(k));
    wls(
        Method::WlsHall,
        samples.collect(),
        &p.tau2_f,
        p.g,
        p.coulomb_vs,
        Some(&narrow_knee_coulomb_column(p)),
    )
}

/// WLS-IMU (WLS-FCD): sin q1 and cos q1 from the accelerometer through the measurement model, q̇1 from
/// the gyroscope, q̈1 from central differences of the filtered gyroscope.
pub fn wls_imu(p: &Prepared) -> Result<Estimate, IdentifyError> {
    let samples = (0..p.len()).map(|k| Sample {
        s1: p.s1_imu[k],
        c1: p.c1_imu[k],
        qd1: p.qd1_imu[k],
        qdd1: p.qdd1_imu[k],
        q2: p.q2[k],
        qd2: p.qd2[k],
        qdd2: p.qdd2[k],
    });
    wls(
        Method::WlsImu,
        samples.collect(),
        &p.tau2_f,
        p.g,
        p.coulomb_vs,
        Some(&narrow_knee_coulomb_column(p)),
    )
}

/// The knee's Coulomb column for the 10 Hz rows: the law's shape at the wide-band knee velocity,
/// passed through the common low-pass (`Prepared::narrow_filter`). The torque target went through
/// that filter, so it holds the filtered friction step at each knee reversal; the shape of the
/// filtered velocity is a slower step, which the fit would answer with too small a Coulomb term and
/// too large a viscous one.
pub(crate) fn narrow_knee_coulomb_column(p: &Prepared) -> Vec<f64> {
    p.knee_coulomb_through(p.narrow_filter.as_ref())
}

/// Two-step WLS on precomputed samples; `tau2` is the knee-row target, `vs` the Coulomb shape
/// (see [`super::regressor::coulomb`]); `knee_coulomb`, when given, replaces the knee row's
/// Coulomb column (one value per sample).
pub fn wls(
    method: Method,
    samples: Vec<Sample>,
    tau2: &[f64],
    g: f64,
    vs: f64,
    knee_coulomb: Option<&[f64]>,
) -> Result<Estimate, IdentifyError> {
    let regs: Vec<([f64; 9], [f64; 9])> = match knee_coulomb {
        Some(c) => {
            debug_assert_eq!(c.len(), samples.len(), "one knee Coulomb value per sample");
            samples
                .iter()
                .zip(c)
                .map(|(s, c)| rows_with_knee_coulomb(s, g, vs, *c))
                .collect()
        }
        None => samples.iter().map(|s| rows_vs(s, g, vs)).collect(),
    };
    let solve = |w1: f64, w2: f64| -> Result<(Beta, M9), IdentifyError> {
        let mut a = M9::zeros();
        let mut b = SVector::<f64, N_BETA>::zeros();
        for ((z1, z2), &t2) in regs.iter().zip(tau2) {
            let z1 = SVector::<f64, N_BETA>::from_column_slice(z1);
            let z2 = SVector::<f64, N_BETA>::from_column_slice(z2);
            a += z1 * z1.transpose() * w1 + z2 * z2.transpose() * w2;
            b += z2 * (t2 * w2);
        }
        let inv = a.try_inverse().ok_or_else(|| {
            IdentifyError::Numerical(format!(
                "{}: normal equations are singular (is the excitation rich enough?)",
                method.id()
            ))
        })?;
        Ok((inv * b, inv))
    };
    let residual_vars = |beta: &Beta| {
        let bt: [f64; 9] = beta.as_slice().try_into().unwrap_or([0.0; 9]);
        let n = regs.len().max(1) as f64;
        let (mut s1, mut s2) = (0.0, 0.0);
        for ((z1, z2), &t2) in regs.iter().zip(tau2) {
            let r1 = super::regressor::dot(z1, &bt);
            let r2 = t2 - super::regressor::dot(z2, &bt);
            s1 += r1 * r1;
            s2 += r2 * r2;
        }
        (s1 / n, s2 / n)
    };
    let (beta0, _) = solve(1.0, 1.0)?;
    let (v1, v2) = residual_vars(&beta0);
    let floor = 1e-18;
    let (beta, inv) = solve(1.0 / v1.max(floor), 1.0 / v2.max(floor))?;
    let (v1f, v2f) = residual_vars(&beta);
    // Scale the covariance by the goodness of fit of the final weights (≈ 1 when the weights are right).
    let m = 2.0 * regs.len() as f64;
    let chi2 = (v1f / v1.max(floor) + v2f / v2.max(floor)) * regs.len() as f64;
    let scale = chi2 / (m - N_BETA as f64).max(1.0);
    let sigma = Beta::from_fn(|i, _| (inv[(i, i)] * scale).max(0.0).sqrt());
    if !beta.iter().all(|v| v.is_finite()) {
        return Err(IdentifyError::Numerical(format!(
            "{}: non-finite β",
            method.id()
        )));
    }
    Ok(Estimate {
        method,
        beta,
        sigma,
        sigma_model: None,
        sigma_law: None,
        runtime_s: 0.0,
        iterations: 2,
        cost: 0.5 * chi2,
        gyro_bias_rad_s: None,
        pivot_sigma_nm: None,
        consistency: Consistency::default(),
    })
}
