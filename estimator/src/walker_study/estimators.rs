//! The four estimators of Table 3.3 on the walker: WLS-FCD, the thesis's MLE (3.3.1), RLS (2.5.4)
//! and the HEKF (2.5.3), specialised to the 3-link walker (8 parameters, q1ᵃ measured with noise,
//! relative angles noise-free, both motor torques measured with noise).
//!
//! Torque weighting. The torque residual lives in generalized coordinates, y_τ = B y_u with
//! Σ_τ = B Σ_u Bᵀ, which is singular (the unactuated row has no measured torque). Every method uses
//! the regularized Σ_τ + δ 1 with δ = ε σ_u² ([`WalkerEstimatorSettings::torque_regularization`]),
//! as the thesis prescribes for its RLS.

// The numerical kernels index several arrays with the same loop variables.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector2, Vector3};

use super::experiment::{accel, input_matrix};
use crate::identify::IdentifyError;
use crate::identify::diff::{fcd, valid_range};
use crate::identify::filter::{butter_lowpass, filtfilt};
use crate::integrate::{ChainState, rk4_step};
use crate::model::PlanarChain;
use crate::model::walker::{N_WALKER_BETA, Walker, WalkerBeta};

const NB: usize = N_WALKER_BETA;
type Z3 = SMatrix<f64, 3, NB>;
type M8 = SMatrix<f64, NB, NB>;

/// The measured signals of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurements {
    /// Sampling period [s].
    pub ts: f64,
    /// Noisy absolute angle y_q1 (3.78) [rad].
    pub q1: Vec<f64>,
    /// Relative angles q2ʳ, q3ʳ (noise-free encoders) [rad].
    pub q2: Vec<f64>,
    /// See `q2`.
    pub q3: Vec<f64>,
    /// Noisy motor torques y_u [N·m].
    pub u: Vec<[f64; 2]>,
    /// Known variance σ²_q1 of the absolute-angle noise [rad²].
    pub sigma2_q1: f64,
    /// Known variance σ²_u of each motor-torque noise [N²·m²].
    pub sigma2_u: f64,
}

impl Measurements {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.q1.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.q1.is_empty()
    }
}

/// Settings shared by the walker estimators.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkerEstimatorSettings {
    /// Butterworth order of the WLS-FCD filter (Table 3.2: 5).
    pub filter_order: usize,
    /// Half-power frequency of the filter, normalized to the Nyquist frequency as Matlab's `butter`
    /// does (Table 3.2: 1, 0.5, 0.25, 0.1; ≥ 1 = no filtering).
    pub half_power: f64,
    /// Central-difference half-width n_cd of WLS-FCD and RLS (Table 3.2: 2, 3, 5, 7).
    pub n_cd: usize,
    /// Relative regularization ε of Σ_τ: Σ_τ + ε σ_u² 1.
    pub torque_regularization: f64,
    /// MLE iteration limit.
    pub mle_max_iterations: usize,
    /// RLS initial covariance P(0) = p0 · 1.
    pub rls_initial_variance: f64,
    /// HEKF initial standard deviation of β relative to its WLS-FCD start.
    pub hekf_initial_beta_rel_std: f64,
    /// HEKF initial standard deviation of the velocities [rad/s].
    pub hekf_initial_velocity_std: f64,
    /// HEKF variance assigned to the noise-free relative angles (regularization) [rad²].
    pub hekf_relative_angle_variance: f64,
}

impl Default for WalkerEstimatorSettings {
    fn default() -> Self {
        Self {
            filter_order: 5,
            half_power: 1.0,
            n_cd: 2,
            torque_regularization: 1.0,
            mle_max_iterations: 50,
            rls_initial_variance: 1e4,
            hekf_initial_beta_rel_std: 0.5,
            hekf_initial_velocity_std: 0.1,
            hekf_relative_angle_variance: 1e-10,
        }
    }
}

/// An estimate of the walker's β.
#[derive(Debug, Clone, PartialEq)]
pub struct WalkerEstimate {
    /// β̂1…β̂8 of (3.81).
    pub beta: WalkerBeta,
    /// Iterations (LM iterations for the MLE, 1 otherwise).
    pub iterations: usize,
}

fn lowpass(x: &[f64], s: &WalkerEstimatorSettings) -> Result<Vec<f64>, IdentifyError> {
    if s.half_power >= 1.0 {
        return Ok(x.to_vec());
    }
    // butter_lowpass takes Hz at a sampling rate; with fs = 2 the cut-off in "Hz" is Wn.
    let tf = butter_lowpass(s.filter_order, s.half_power, 2.0)?;
    filtfilt(&tf, x)
}

/// Regularized Σ_τ = B Σ_u Bᵀ + δ 1 and its whitening matrix L (Lᵀ L = Σ_τ⁻¹).
fn torque_covariance(
    m: &Measurements,
    s: &WalkerEstimatorSettings,
) -> (SMatrix<f64, 3, 3>, SMatrix<f64, 3, 3>) {
    let b = input_matrix();
    let var_u = m.sigma2_u.max(1e-16);
    let sigma = b * b.transpose() * var_u
        + SMatrix::<f64, 3, 3>::identity() * (s.torque_regularization * var_u);
    let c = sigma
        .cholesky()
        .map(|c| c.l())
        .unwrap_or_else(SMatrix::identity);
    let l = c.try_inverse().unwrap_or_else(SMatrix::identity);
    (sigma, l)
}

/// Regressor rows and torque targets of the samples in the valid range.
struct Regression {
    z: Vec<Z3>,
    y: Vec<Vector3<f64>>,
}

fn regression(
    q: [&[f64]; 3],
    qd: [&[f64]; 3],
    qdd: [&[f64]; 3],
    tau: &[Vector3<f64>],
    range: std::ops::Range<usize>,
) -> Regression {
    let mut z = Vec::with_capacity(range.len());
    let mut y = Vec::with_capacity(range.len());
    for k in range {
        let qk = Vector3::new(q[0][k], q[1][k], q[2][k]);
        let qdk = Vector3::new(qd[0][k], qd[1][k], qd[2][k]);
        let qddk = Vector3::new(qdd[0][k], qdd[1][k], qdd[2][k]);
        z.push(Walker.regressor(&qk, &qdk, &qddk));
        y.push(tau[k]);
    }
    Regression { z, y }
}

fn wls_solve(r: &Regression, w: &SMatrix<f64, 3, 3>) -> Option<WalkerBeta> {
    let mut a = M8::zeros();
    let mut b = SVector::<f64, NB>::zeros();
    for (z, y) in r.z.iter().zip(&r.y) {
        let zw = z.transpose() * w;
        a += zw * z;
        b += zw * y;
    }
    let beta = a.cholesky()?.solve(&b);
    beta.iter().all(|v| v.is_finite()).then_some(beta)
}

/// Generalized torques y_τ = B û_f from the (low-passed) measured motor torques.
fn generalized_torques(
    m: &Measurements,
    s: &WalkerEstimatorSettings,
) -> Result<Vec<Vector3<f64>>, IdentifyError> {
    let u1 = lowpass(&m.u.iter().map(|u| u[0]).collect::<Vec<_>>(), s)?;
    let u2 = lowpass(&m.u.iter().map(|u| u[1]).collect::<Vec<_>>(), s)?;
    let b = input_matrix();
    Ok(u1
        .iter()
        .zip(&u2)
        .map(|(a, c)| b * Vector2::new(*a, *c))
        .collect())
}

/// The WLS-FCD data: filtered q1, unfiltered relative angles, (3.83)–(3.84) derivatives.
struct FcdData {
    q1_f: Vec<f64>,
    reg: Regression,
    q: [Vec<f64>; 3],
    qd: [Vec<f64>; 3],
}

fn fcd_data(m: &Measurements, s: &WalkerEstimatorSettings) -> Result<FcdData, IdentifyError> {
    let q1_f = lowpass(&m.q1, s)?;
    let q = [q1_f.clone(), m.q2.clone(), m.q3.clone()];
    let d: Vec<(Vec<f64>, Vec<f64>)> = q.iter().map(|x| fcd(x, s.n_cd, m.ts)).collect();
    let range = valid_range(m.len(), s.n_cd);
    if range.len() < 2 * NB {
        return Err(IdentifyError::Settings(format!(
            "walker: {} samples leave only {} for n_cd = {}",
            m.len(),
            range.len(),
            s.n_cd
        )));
    }
    let tau = generalized_torques(m, s)?;
    let reg = regression(
        [&q[0], &q[1], &q[2]],
        [&d[0].0, &d[1].0, &d[2].0],
        [&d[0].1, &d[1].1, &d[2].1],
        &tau,
        range,
    );
    let qd = [d[0].0.clone(), d[1].0.clone(), d[2].0.clone()];
    Ok(FcdData { q1_f, reg, q, qd })
}

/// WLS with filtered central differences (3.56) with the case's filter and n_cd.
pub fn wls_fcd(
    m: &Measurements,
    s: &WalkerEstimatorSettings,
) -> Result<WalkerEstimate, IdentifyError> {
    let data = fcd_data(m, s)?;
    let (sigma, _) = torque_covariance(m, s);
    let w = sigma
        .try_inverse()
        .ok_or_else(|| IdentifyError::Numerical("walker: singular Σ_τ".into()))?;
    let beta = wls_solve(&data.reg, &w)
        .ok_or_else(|| IdentifyError::Numerical("wls-fcd: singular normal equations".into()))?;
    Ok(WalkerEstimate {
        beta,
        iterations: 1,
    })
}

/// Recursive least squares (2.73)–(2.76) over the WLS-FCD regressor, from β̂(0) = 0, P(0) = p0 1.
pub fn rls(m: &Measurements, s: &WalkerEstimatorSettings) -> Result<WalkerEstimate, IdentifyError> {
    let data = fcd_data(m, s)?;
    let (r, _) = torque_covariance(m, s);
    let mut beta = WalkerBeta::zeros();
    let mut p = M8::identity() * s.rls_initial_variance;
    let eye = M8::identity();
    for (z, y) in data.reg.z.iter().zip(&data.reg.y) {
        let pz = p * z.transpose();
        let si = (z * pz + r).try_inverse().ok_or_else(|| {
            IdentifyError::Numerical("rls: singular innovation covariance".into())
        })?;
        let k = pz * si;
        beta += k * (y - z * beta);
        let ikz = eye - k * z;
        p = ikz * p * ikz.transpose() + k * r * k.transpose();
    }
    if !beta.iter().all(|v| v.is_finite()) {
        return Err(IdentifyError::Numerical("rls: non-finite estimate".into()));
    }
    Ok(WalkerEstimate {
        beta,
        iterations: 1,
    })
}

/// The thesis's MLE (3.61) for a directly measured absolute angle: minimize over η = q̂1(t_1…t_N)
/// the sum Σ e_τᵀ Σ_τ⁻¹ e_τ + Σ (y_q1 − η)²/σ²_q1, where for every η the parameters are the WLS
/// estimate (3.69) on the design matrix built from η and the relative angles, velocities and
/// accelerations by the central differences (3.7)–(3.8) / (3.66)–(3.67) with step T_s, and the
/// torques are low-passed as in (3.62). Initial η: the WLS-FCD filtered angle (3.65). The
/// minimization is Levenberg–Marquardt with a forward-difference Jacobian (the thesis's numerical
/// gradient and Hessian, step 3).
pub fn mle(m: &Measurements, s: &WalkerEstimatorSettings) -> Result<WalkerEstimate, IdentifyError> {
    let n = m.len();
    let init = fcd_data(m, s)?;
    let tau = generalized_torques(m, s)?;
    let (sigma, l) = torque_covariance(m, s);
    let w = sigma
        .try_inverse()
        .ok_or_else(|| IdentifyError::Numerical("walker: singular Σ_τ".into()))?;
    let range = valid_range(n, 1);
    let (d2, d3) = (fcd(&m.q2, 1, m.ts), fcd(&m.q3, 1, m.ts));
    let inv_sq1 = 1.0 / m.sigma2_q1.max(1e-300).sqrt();
    let n_res = 3 * range.len() + n;
    // Residual vector of η; `None` when the WLS step fails.
    let residuals = |eta: &[f64]| -> Option<(DVector<f64>, WalkerBeta)> {
        let d1 = fcd(eta, 1, m.ts);
        let reg = regression(
            [eta, &m.q2, &m.q3],
            [&d1.0, &d2.0, &d3.0],
            [&d1.1, &d2.1, &d3.1],
            &tau,
            range.clone(),
        );
        let beta = wls_solve(&reg, &w)?;
        let mut r = DVector::zeros(n_res);
        for (i, (z, y)) in reg.z.iter().zip(&reg.y).enumerate() {
            let e = l * (y - z * beta);
            for j in 0..3 {
                r[3 * i + j] = e[j];
            }
        }
        let off = 3 * reg.z.len();
        for k in 0..n {
            r[off + k] = (m.q1[k] - eta[k]) * inv_sq1;
        }
        Some((r, beta))
    };
    let mut eta = init.q1_f.clone();
    let (mut r, mut beta) = residuals(&eta).ok_or_else(|| {
        IdentifyError::Numerical("mle: WLS at the initial estimate failed".into())
    })?;
    let mut cost = 0.5 * r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut jac = DMatrix::<f64>::zeros(n_res, n);
    for _ in 0..s.mle_max_iterations {
        iterations += 1;
        for k in 0..n {
            let h = 1e-7 * (1.0 + eta[k].abs());
            let mut e2 = eta.clone();
            e2[k] += h;
            let (r2, _) = residuals(&e2).ok_or_else(|| {
                IdentifyError::Numerical("mle: WLS failed in the Jacobian".into())
            })?;
            jac.set_column(k, &((r2 - &r) / h));
        }
        let jt = jac.transpose();
        let hess = &jt * &jac;
        let grad = &jt * &r;
        let mut improved = false;
        while lambda < 1e12 {
            let mut a = hess.clone();
            for i in 0..n {
                a[(i, i)] += lambda * hess[(i, i)].max(1e-12);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 8.0;
                continue;
            };
            let step = ch.solve(&(-&grad));
            let trial: Vec<f64> = eta.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
            match residuals(&trial) {
                Some((r2, b2)) if 0.5 * r2.norm_squared() < cost => {
                    let c2 = 0.5 * r2.norm_squared();
                    let decrease = cost - c2;
                    eta = trial;
                    r = r2;
                    beta = b2;
                    cost = c2;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = decrease > 1e-10 * cost.max(1e-300);
                    break;
                }
                _ => lambda *= 8.0,
            }
        }
        if !improved {
            break;
        }
    }
    Ok(WalkerEstimate { beta, iterations })
}

/// The hybrid EKF (2.66)–(2.72) on the walker with the state augmented by β: continuous prediction
/// by RK4 with the measured torques held over each period (their noise enters as process noise
/// through D⁻¹B), covariance by Ṗ = A P + P Aᵀ + L Σ_Q Lᵀ over the same sub-steps, discrete update
/// with y = (y_q1, q2ʳ, q3ʳ) in Joseph form. Initial β: the WLS-FCD estimate; initial state: the first
/// measurements and forward differences of the filtered angles. Fails when the filter diverges.
pub fn hekf(
    m: &Measurements,
    s: &WalkerEstimatorSettings,
) -> Result<WalkerEstimate, IdentifyError> {
    const NX: usize = 6 + NB;
    type Mx = SMatrix<f64, NX, NX>;
    type Vx = SVector<f64, NX>;
    let n = m.len();
    let beta0 = wls_fcd(m, s)?.beta;
    let data = fcd_data(m, s)?;
    let b_in = input_matrix();
    let fail = |k: usize, what: &str| {
        IdentifyError::Numerical(format!("hekf: diverged at sample {k} ({what})"))
    };
    let acc = |x: &Vx, u: &[f64; 2]| -> Option<Vector3<f64>> {
        let beta = WalkerBeta::from_fn(|i, _| x[6 + i]);
        accel(
            &beta,
            &Vector3::new(x[0], x[1], x[2]),
            &Vector3::new(x[3], x[4], x[5]),
            u,
        )
    };
    let mut x = Vx::zeros();
    for j in 0..3 {
        let qj = &data.q[j];
        x[j] = if j == 0 { m.q1[0] } else { qj[0] };
        x[3 + j] = if n >= 3 {
            (-3.0 * qj[0] + 4.0 * qj[1] - qj[2]) / (2.0 * m.ts)
        } else {
            data.qd[j][0]
        };
    }
    for i in 0..NB {
        x[6 + i] = beta0[i];
    }
    let mut p = Mx::zeros();
    p[(0, 0)] = m.sigma2_q1.max(1e-12);
    p[(1, 1)] = s.hekf_relative_angle_variance;
    p[(2, 2)] = s.hekf_relative_angle_variance;
    for j in 3..6 {
        p[(j, j)] = s.hekf_initial_velocity_std.powi(2);
    }
    for i in 0..NB {
        p[(6 + i, 6 + i)] = (s.hekf_initial_beta_rel_std * beta0[i].abs())
            .powi(2)
            .max(1e-6);
    }
    let r = SMatrix::<f64, 3, 3>::from_diagonal(&Vector3::new(
        m.sigma2_q1.max(1e-14),
        s.hekf_relative_angle_variance,
        s.hekf_relative_angle_variance,
    ));
    let mut hm = SMatrix::<f64, 3, NX>::zeros();
    hm[(0, 0)] = 1.0;
    hm[(1, 1)] = 1.0;
    hm[(2, 2)] = 1.0;
    // Input noise held over a period as continuous process noise: Σ_Q = Σ_u T_s.
    let q_u = SMatrix::<f64, 2, 2>::identity() * (m.sigma2_u * m.ts);
    let eye = Mx::identity();
    let sub = super::experiment::SUBSTEPS;
    let h = m.ts / f64::from(sub);
    for k in 0..n {
        if k > 0 {
            let u = m.u[k - 1];
            for _ in 0..sub {
                // Jacobian of q̈ with respect to x̄ by central differences.
                let mut a = Mx::zeros();
                for j in 0..3 {
                    a[(j, 3 + j)] = 1.0;
                }
                for i in 0..NX {
                    let d = 1e-6 * (1.0 + x[i].abs());
                    let (mut xp, mut xm) = (x, x);
                    xp[i] += d;
                    xm[i] -= d;
                    let g = (acc(&xp, &u).ok_or_else(|| fail(k, "D not PD"))?
                        - acc(&xm, &u).ok_or_else(|| fail(k, "D not PD"))?)
                        / (2.0 * d);
                    for j in 0..3 {
                        a[(3 + j, i)] = g[j];
                    }
                }
                let beta = WalkerBeta::from_fn(|i, _| x[6 + i]);
                let dinv = Walker
                    .mass_matrix(&beta, &Vector3::new(x[0], x[1], x[2]))
                    .try_inverse()
                    .ok_or_else(|| fail(k, "singular D"))?;
                let lu = dinv * b_in;
                let mut l = SMatrix::<f64, NX, 2>::zeros();
                for i in 0..3 {
                    for j in 0..2 {
                        l[(3 + i, j)] = lu[(i, j)];
                    }
                }
                let ah = a * h;
                let phi = eye + ah + ah * ah * 0.5;
                p = phi * p * phi.transpose() + l * q_u * l.transpose() * h;
                let st = ChainState {
                    q: Vector3::new(x[0], x[1], x[2]),
                    qd: Vector3::new(x[3], x[4], x[5]),
                };
                let mut ok = true;
                let next = rk4_step(&st, h, &mut |q, qd| {
                    accel(&beta, q, qd, &u).unwrap_or_else(|| {
                        ok = false;
                        Vector3::repeat(f64::NAN)
                    })
                });
                if !ok || !next.is_finite() || next.qd.amax() > 1e3 {
                    return Err(fail(k, "state integration"));
                }
                for j in 0..3 {
                    x[j] = next.q[j];
                    x[3 + j] = next.qd[j];
                }
            }
            p = (p + p.transpose()) * 0.5;
        }
        let y = Vector3::new(m.q1[k], m.q2[k], m.q3[k]);
        let innov = y - Vector3::new(x[0], x[1], x[2]);
        let ph = p * hm.transpose();
        let si = (hm * ph + r)
            .try_inverse()
            .ok_or_else(|| fail(k, "singular innovation covariance"))?;
        let gain = ph * si;
        x += gain * innov;
        let ikh = eye - gain * hm;
        p = ikh * p * ikh.transpose() + gain * r * gain.transpose();
        if !x.iter().chain(p.iter()).all(|v| v.is_finite()) {
            return Err(fail(k, "non-finite state"));
        }
    }
    let beta = WalkerBeta::from_fn(|i, _| x[6 + i]);
    Ok(WalkerEstimate {
        beta,
        iterations: 1,
    })
}
