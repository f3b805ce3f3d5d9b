//! The straightforward dense implementation of the thesis's MLE (section 3.3.1), as a baseline for
//! the banded [`super::mle_imu`]: the same criterion, none of the structure.
//!
//! Unknowns are the IMU signals η (3N values); β is recomputed by WLS (3.69) inside every evaluation
//! of the criterion (step 2(d)). Each iteration forms the numerical gradient and Hessian of S by
//! forward differences of the weighted residual vector over *all* unknowns — a dense (5N × 3N)
//! Jacobian, i.e. 3N evaluations of the residuals (each O(N)) — takes the Gauss–Newton Hessian JᵀJ
//! (O(N³)) and solves the damped system by dense Cholesky (O(N³)). This is what the thesis's steps
//! 3(a)–(c) amount to when implemented literally, and is practical only for a few hundred samples.

use nalgebra::{DMatrix, DVector};

use super::consistency::Consistency;
use super::error::IdentifyError;
use super::estimate::Estimate;
use super::method::Method;
use super::mle_imu::{MleImuSettings, MleProblem};
use super::prepare::Prepared;
use crate::model::leg::{Beta, N_BETA};

/// Settings of the dense baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseSettings {
    /// Criterion and weights (shared with the banded MLE-IMU).
    pub mle: MleImuSettings,
    /// Refuse sessions with more samples than this (memory: (5N × 3N) doubles).
    pub max_samples: usize,
    /// Relative forward-difference step of the numerical Jacobian.
    pub fd_step: f64,
}

impl Default for DenseSettings {
    fn default() -> Self {
        Self {
            mle: MleImuSettings::default(),
            max_samples: 1500,
            fd_step: 1e-6,
        }
    }
}

/// Weighted residual vector √w·e of S for η, with β = WLS(η); also returns β.
fn residuals(pr: &MleProblem, eta: &[f64]) -> Option<(Vec<f64>, [f64; N_BETA])> {
    let beta = pr.wls_beta(eta)?;
    let mut r = Vec::with_capacity(5 * pr.p.len());
    pr.for_each_residual(eta, &beta, |w, e| r.push(w.sqrt() * e));
    Some((r, beta))
}

/// Run the dense MLE-IMU baseline (slow: O(N³) per iteration).
pub fn dense_mle_imu(p: &Prepared, s: &DenseSettings) -> Result<Estimate, IdentifyError> {
    let n = p.len();
    if n < 20 {
        return Err(IdentifyError::Settings(
            "dense MLE: session too short".into(),
        ));
    }
    if n > s.max_samples {
        return Err(IdentifyError::Settings(format!(
            "dense MLE: {n} samples exceed the limit of {} (memory and O(N³) time)",
            s.max_samples
        )));
    }
    let pr = MleProblem::new(p, s.mle.torque_sigma_nm, s.mle.wide_knee);
    let mut eta = pr.initial_eta();
    let m = eta.len();
    let singular = || IdentifyError::Numerical("dense MLE: WLS normal equations singular".into());
    let (mut r0, mut beta) = residuals(&pr, &eta).ok_or_else(singular)?;
    let mut cost = 0.5 * r0.iter().map(|v| v * v).sum::<f64>();
    let mut lambda = 1e-6;
    let mut iterations = 0;
    let mut jac = DMatrix::<f64>::zeros(r0.len(), m);
    let mut hess = DMatrix::<f64>::zeros(m, m);
    while iterations < s.mle.max_iterations {
        iterations += 1;
        // Numerical Jacobian by forward differences over every unknown.
        for j in 0..m {
            let h = s.fd_step * eta[j].abs().max(1.0);
            let saved = eta[j];
            eta[j] = saved + h;
            let (rj, _) = residuals(&pr, &eta).ok_or_else(singular)?;
            eta[j] = saved;
            for (i, (a, b)) in rj.iter().zip(&r0).enumerate() {
                jac[(i, j)] = (a - b) / h;
            }
        }
        let rv = DVector::from_column_slice(&r0);
        let jt = jac.transpose();
        let grad = &jt * &rv;
        jt.mul_to(&jac, &mut hess);
        let mut accepted = None;
        for _ in 0..15 {
            let mut a = hess.clone();
            for i in 0..m {
                a[(i, i)] += lambda * hess[(i, i)].max(1e-12);
            }
            let Some(ch) = a.cholesky() else {
                lambda = (lambda * 10.0).max(1e-6);
                continue;
            };
            let step = ch.solve(&(-&grad));
            let trial: Vec<f64> = eta.iter().zip(step.iter()).map(|(e, d)| e + d).collect();
            if let Some((rt, bt)) = residuals(&pr, &trial) {
                let ct = 0.5 * rt.iter().map(|v| v * v).sum::<f64>();
                if ct.is_finite() && ct <= cost {
                    accepted = Some((trial, rt, bt, ct));
                    lambda = (lambda / 10.0).max(1e-12);
                    break;
                }
            }
            lambda = (lambda * 10.0).max(1e-6);
        }
        let Some((trial, rt, bt, ct)) = accepted else {
            break;
        };
        let decrease = cost - ct;
        eta = trial;
        r0 = rt;
        beta = bt;
        cost = ct;
        if decrease <= s.mle.tolerance.max(1e-10 * cost) {
            break;
        }
    }
    let beta_v = Beta::from_fn(|i, _| beta[i]);
    if !beta_v.iter().all(|v| v.is_finite()) {
        return Err(IdentifyError::Numerical("dense MLE: non-finite β".into()));
    }
    Ok(Estimate {
        method: Method::MleImu,
        beta: beta_v,
        // The dense baseline is for timing and cross-checking; σ(β̂) comes from the banded solver.
        sigma: Beta::from_element(f64::NAN),
        sigma_model: None,
        sigma_law: None,
        runtime_s: 0.0,
        iterations,
        cost,
        gyro_bias_rad_s: None,
        pivot_sigma_nm: None,
        consistency: Consistency::check(&beta_v, p),
    })
}
