//! MLE-IMU: the maximum-likelihood estimator of thesis section 3.3 with the IMU measurement model,
//! reproduced as formulated there but solved with its sparsity.
//!
//! Unknowns: the noise-free IMU signals η_k = (a_x, a_y, ω)_k at every sample (3N values) and β.
//! From η the pivot terms of the regressor follow by the measurement model of the project's
//! conventions, q̇1 = ω_k, q̈1 = (ω_{k+1} − ω_{k−1})/(2T_s) (the central difference (3.67) of the
//! estimated gyro signal), sin q1 = (a_x − l_s q̈1)/g, cos q1 = (a_y − l_s q̇1²)/g; the knee terms are
//! the low-passed optical angle and its filtered central differences, the torque target the
//! low-passed knee torque (steps 1(b)–(c)). Which low-pass is the designer's choice: by default
//! (`wide_knee`) the wide-band knee signals of the preprocessing (80 Hz) and the two-sample mean of
//! the held torque; with `wide_knee = false` the common 10 Hz low-pass, which biases the friction
//! parameters (docs/identification-methods.md, "Friction parameters"). The criterion (3.73) is
//!
//! S = Σ_k e_τ(t_k)ᵀ Σ_τ⁻¹ e_τ(t_k) + e_η(t_k)ᵀ Σ_η⁻¹ e_η(t_k),
//! e_τ = y_τ − Z_η(η̂) β (both rows, τ1 = 0), e_η = y_η − η̂ (the raw IMU samples),
//!
//! initialized with η̂ = the low-passed IMU signals (3.65) and β from WLS (3.69). The thesis
//! computes β by WLS for every η̂ (step 2(d)), i.e. minimizes S over η with β concentrated out; this
//! implementation minimizes S jointly over (η, β) — the same minimizer, because for fixed η the
//! minimum of S over β *is* the WLS solution (3.69) with W = Σ_τ⁻¹ — and, after each accepted step,
//! additionally replaces β by that WLS solution, so every iterate satisfies step 2(d) exactly.
//!
//! Structure: a torque residual at k involves a_x,k, a_y,k and ω_{k−1..k+1}; an IMU residual one
//! entry of η. With η ordered (a_x, a_y, ω) per sample, the Gauss–Newton matrix is a band with 6
//! sub-diagonals bordered by 9 dense β columns; each Levenberg–Marquardt step is a banded Cholesky
//! plus a 9 × 9 Schur complement, O(N). σ(β̂) is from the inverse Schur complement (the Cramér–Rao
//! bound with η marginalized), scaled by the reduced χ² because Σ is known only up to a factor.
//!
//! Σ: the thesis assumes Σ_τ, Σ_η known up to a common scalar (tuned by hand on the rig). Here Σ_η is
//! the white-noise level of each IMU channel (RMS of raw minus low-passed signal, see
//! [`super::latent::noise_levels`]) and both torque rows take the shunt's noise level; only their
//! ratio matters for β̂.

// Index-heavy band kernels.
#![allow(clippy::needless_range_loop)]

use super::consistency::Consistency;
use super::error::IdentifyError;
use super::estimate::Estimate;
use super::latent::{
    LatentSettings, band_cholesky, band_solve, dense_spd_solve, knee_coulomb_column, noise_levels,
};
use super::method::Method;
use super::prepare::Prepared;
use super::regressor::coulomb;
use super::wls::{self, narrow_knee_coulomb_column};
use crate::model::leg::{Beta, N_BETA};

/// Band width (sub-diagonals + 1) of the η block.
const W: usize = 7;
/// Unknown IMU signals per sample.
const NE: usize = 3;

/// Settings of MLE-IMU.
#[derive(Debug, Clone, PartialEq)]
pub struct MleImuSettings {
    /// Iteration limit (Levenberg–Marquardt steps).
    pub max_iterations: usize,
    /// Stop when an accepted step lowers ½S by less than this (absolute) or by a relative 1e-10.
    pub tolerance: f64,
    /// Torque-row noise standard deviation [N·m]; `None` = the shunt's noise level estimated from
    /// the data (raw minus low-passed knee torque).
    pub torque_sigma_nm: Option<f64>,
    /// Knee signals and torque target: `true` = the wide-band knee signals (`Prepared::q2_w` …) and
    /// the two-sample mean of the raw held torque; `false` = the common low-pass of the
    /// preprocessing (default 10 Hz) for both.
    pub wide_knee: bool,
}

impl Default for MleImuSettings {
    fn default() -> Self {
        Self {
            max_iterations: 50,
            tolerance: 1e-2,
            torque_sigma_nm: None,
            wide_knee: true,
        }
    }
}

/// The problem data: measured signals and weights on the prepared grid.
pub(crate) struct MleProblem<'a> {
    pub p: &'a Prepared,
    /// Inverse variances: a_x, a_y, ω, pivot torque, knee torque.
    pub w: [f64; 5],
    sc2: Vec<(f64, f64)>,
    ck2: Vec<f64>,
    /// Knee velocity and acceleration used in the regressor.
    qd2: &'a [f64],
    qdd2: &'a [f64],
    /// Torque target y_τ (knee row).
    tau2: Vec<f64>,
}

/// Regressor rows and pivot-side partial derivatives at one interior sample.
struct Rows {
    z: [[f64; N_BETA]; 2],
    /// ∂(Zβ)/∂η for (a_x,k, a_y,k, ω_k, ω_{k−1}, ω_{k+1}), per row.
    d: [[f64; 5]; 2],
}

impl<'a> MleProblem<'a> {
    pub(crate) fn new(p: &'a Prepared, torque_sigma: Option<f64>, wide_knee: bool) -> Self {
        let sd = noise_levels(p, &LatentSettings::default());
        let st = torque_sigma.filter(|v| *v > 0.0).unwrap_or(sd[4]);
        let w = [
            1.0 / (sd[1] * sd[1]),
            1.0 / (sd[2] * sd[2]),
            1.0 / (sd[0] * sd[0]),
            1.0 / (st * st),
            1.0 / (st * st),
        ];
        Self {
            p,
            w,
            sc2: (if wide_knee { &p.q2_w } else { &p.q2 })
                .iter()
                .map(|q| q.sin_cos())
                .collect(),
            // The knee's Coulomb column through the filter its knee signals went through.
            ck2: if wide_knee {
                knee_coulomb_column(p)
            } else {
                narrow_knee_coulomb_column(p)
            },
            qd2: if wide_knee { &p.qd2_w } else { &p.qd2 },
            qdd2: if wide_knee { &p.qdd2_w } else { &p.qdd2 },
            tau2: if wide_knee {
                (0..p.len())
                    .map(|k| 0.5 * (p.tau2[k.saturating_sub(1)] + p.tau2[k]))
                    .collect()
            } else {
                p.tau2_f.clone()
            },
        }
    }

    /// The initial η̂: the low-passed IMU signals (3.65).
    pub(crate) fn initial_eta(&self) -> Vec<f64> {
        let p = self.p;
        let mut eta = vec![0.0; NE * p.len()];
        for k in 0..p.len() {
            eta[NE * k] = p.g * p.s1_imu[k] + p.l_s * p.qdd1_imu[k];
            eta[NE * k + 1] = p.g * p.c1_imu[k] + p.l_s * p.qd1_imu[k].powi(2);
            eta[NE * k + 2] = p.qd1_imu[k];
        }
        eta
    }

    /// Regressor rows at interior sample k for η̂ (and, with `beta`, the derivatives of Zβ).
    #[inline(always)]
    fn rows(&self, eta: &[f64], k: usize, beta: Option<&[f64; N_BETA]>) -> Rows {
        let p = self.p;
        let (g, ls, h) = (p.g, p.l_s, p.ts);
        let (ax, ay, v) = (eta[NE * k], eta[NE * k + 1], eta[NE * k + 2]);
        let a = (eta[NE * (k + 1) + 2] - eta[NE * (k - 1) + 2]) / (2.0 * h);
        let s1 = (ax - ls * a) / g;
        let c1 = (ay - ls * v * v) / g;
        let (s2, c2) = self.sc2[k];
        let (qd2, qdd2) = (self.qd2[k], self.qdd2[k]);
        let s12 = s1 * c2 + c1 * s2;
        let vs = p.coulomb_vs;
        let cv = coulomb(v, vs);
        let z1 = [
            a,
            a + qdd2,
            c2 * (2.0 * a + qdd2) - s2 * (2.0 * v * qd2 + qd2 * qd2),
            g * s1,
            g * s12,
            v,
            0.0,
            cv,
            0.0,
        ];
        let z2 = [
            0.0,
            a + qdd2,
            c2 * a + s2 * v * v,
            0.0,
            g * s12,
            0.0,
            qd2,
            0.0,
            self.ck2[k],
        ];
        let mut d = [[0.0; 5]; 2];
        if let Some(b) = beta {
            let slope = if vs > 0.0 { (1.0 - cv * cv) / vs } else { 0.0 };
            // Partials of the two rows in (s1, c1, q̇1, q̈1).
            let f1 = [
                g * (b[3] + b[4] * c2),
                g * b[4] * s2,
                -2.0 * b[2] * s2 * qd2 + b[5] + b[7] * slope,
                b[0] + b[1] + 2.0 * b[2] * c2,
            ];
            let f2 = [
                g * b[4] * c2,
                g * b[4] * s2,
                2.0 * b[2] * s2 * v,
                b[1] + b[2] * c2,
            ];
            for (row, f) in [f1, f2].iter().enumerate() {
                let da = f[3] - f[0] * ls / g;
                d[row] = [
                    f[0] / g,
                    f[1] / g,
                    f[2] - f[1] * 2.0 * ls * v / g,
                    -da / (2.0 * h),
                    da / (2.0 * h),
                ];
            }
        }
        Rows { z: [z1, z2], d }
    }

    /// ½ S for (η, β).
    pub(crate) fn cost(&self, eta: &[f64], beta: &[f64; N_BETA]) -> f64 {
        let mut s = 0.0;
        self.for_each_residual(eta, beta, |wi, e| s += wi * e * e);
        0.5 * s
    }

    /// Call `f(weight, residual)` for every residual of S.
    pub(crate) fn for_each_residual(
        &self,
        eta: &[f64],
        beta: &[f64; N_BETA],
        mut f: impl FnMut(f64, f64),
    ) {
        let p = self.p;
        let n = p.len();
        for k in 0..n {
            f(self.w[0], p.ax[k] - eta[NE * k]);
            f(self.w[1], p.ay[k] - eta[NE * k + 1]);
            f(self.w[2], p.gz[k] - eta[NE * k + 2]);
        }
        for k in 1..n - 1 {
            let r = self.rows(eta, k, None);
            let t1: f64 = (0..N_BETA).map(|i| r.z[0][i] * beta[i]).sum();
            let t2: f64 = (0..N_BETA).map(|i| r.z[1][i] * beta[i]).sum();
            f(self.w[3], -t1);
            f(self.w[4], self.tau2[k] - t2);
        }
    }

    /// WLS estimate (3.69) of β for fixed η̂, with W = Σ_τ⁻¹.
    pub(crate) fn wls_beta(&self, eta: &[f64]) -> Option<[f64; N_BETA]> {
        let p = self.p;
        let mut a = [[0.0; N_BETA]; N_BETA];
        let mut b = [0.0; N_BETA];
        for k in 1..p.len() - 1 {
            let r = self.rows(eta, k, None);
            for i in 0..N_BETA {
                let (u1, u2) = (self.w[3] * r.z[0][i], self.w[4] * r.z[1][i]);
                b[i] += u2 * self.tau2[k];
                for j in 0..=i {
                    a[i][j] += u1 * r.z[0][j] + u2 * r.z[1][j];
                }
            }
        }
        for i in 0..N_BETA {
            for j in 0..i {
                a[j][i] = a[i][j];
            }
        }
        dense_spd_solve(&a, &b)
    }
}

/// Bordered-band normal equations of MLE-IMU.
struct Normal {
    band: Vec<[f64; W]>,
    hqg: Vec<[f64; N_BETA]>,
    hgg: [[f64; N_BETA]; N_BETA],
    gq: Vec<f64>,
    gg: [f64; N_BETA],
}

fn assemble(pr: &MleProblem, eta: &[f64], beta: &[f64; N_BETA], ne: &mut Normal) -> f64 {
    let p = pr.p;
    let n = p.len();
    ne.band.fill([0.0; W]);
    ne.hqg.fill([0.0; N_BETA]);
    ne.hgg = [[0.0; N_BETA]; N_BETA];
    ne.gq.fill(0.0);
    ne.gg = [0.0; N_BETA];
    let mut cost = 0.0;
    // IMU residuals e = y − η: J = −1 on one entry.
    for k in 0..n {
        let meas = [p.ax[k], p.ay[k], p.gz[k]];
        for c in 0..NE {
            let i = NE * k + c;
            let e = meas[c] - eta[i];
            cost += pr.w[c] * e * e;
            ne.band[i][0] += pr.w[c];
            ne.gq[i] -= pr.w[c] * e;
        }
    }
    for k in 1..n - 1 {
        let r = pr.rows(eta, k, Some(beta));
        let idx = [
            NE * k,
            NE * k + 1,
            NE * k + 2,
            NE * (k - 1) + 2,
            NE * (k + 1) + 2,
        ];
        let t = [
            (0..N_BETA).map(|i| r.z[0][i] * beta[i]).sum::<f64>(),
            (0..N_BETA).map(|i| r.z[1][i] * beta[i]).sum::<f64>(),
        ];
        let e = [-t[0], pr.tau2[k] - t[1]];
        for row in 0..2 {
            let wr = pr.w[3 + row];
            let er = e[row];
            cost += wr * er * er;
            // J_η = −d, J_β = −z.
            let jd = r.d[row];
            let z = &r.z[row];
            for a in 0..5 {
                let ia = idx[a];
                let wja = wr * jd[a];
                ne.gq[ia] -= wja * er;
                for b in 0..5 {
                    let ib = idx[b];
                    if ib <= ia {
                        ne.band[ia][ia - ib] += wja * jd[b];
                    }
                }
                for i in 0..N_BETA {
                    ne.hqg[ia][i] += wja * z[i];
                }
            }
            for i in 0..N_BETA {
                let wz = wr * z[i];
                ne.gg[i] -= wz * er;
                for j in 0..=i {
                    ne.hgg[i][j] += wz * z[j];
                }
            }
        }
    }
    for i in 0..N_BETA {
        for j in 0..i {
            ne.hgg[j][i] = ne.hgg[i][j];
        }
    }
    0.5 * cost
}

/// Work buffers for the step.
struct Work {
    band: Vec<[f64; W]>,
    x: Vec<[f64; N_BETA + 1]>,
    d_eta: Vec<f64>,
    trial: Vec<f64>,
}

/// Damped bordered-band solve; returns the β step and the Schur complement (η step in `wk.d_eta`).
fn solve(
    ne: &Normal,
    lambda: f64,
    wk: &mut Work,
) -> Result<([f64; N_BETA], [[f64; N_BETA]; N_BETA]), IdentifyError> {
    let m = ne.band.len();
    wk.band.copy_from_slice(&ne.band);
    for row in wk.band.iter_mut() {
        row[0] += lambda * row[0].abs().max(1e-12);
    }
    band_cholesky(&mut wk.band)?;
    for i in 0..m {
        wk.x[i][..N_BETA].copy_from_slice(&ne.hqg[i]);
        wk.x[i][N_BETA] = -ne.gq[i];
    }
    band_solve(&wk.band, &mut wk.x);
    let mut s = ne.hgg;
    let mut rhs = ne.gg.map(|g| -g);
    for i in 0..m {
        let (hg, xi) = (&ne.hqg[i], &wk.x[i]);
        for a in 0..N_BETA {
            rhs[a] -= hg[a] * xi[N_BETA];
            for b in 0..=a {
                s[a][b] -= hg[a] * xi[b];
            }
        }
    }
    for a in 0..N_BETA {
        for b in 0..a {
            s[b][a] = s[a][b];
        }
        s[a][a] += lambda * ne.hgg[a][a].abs().max(1e-12);
    }
    let db = dense_spd_solve(&s, &rhs)
        .ok_or_else(|| IdentifyError::Numerical("mle_imu: Schur complement not SPD".into()))?;
    for (d, row) in wk.d_eta.iter_mut().zip(&wk.x) {
        *d = row[N_BETA] - (0..N_BETA).map(|b| row[b] * db[b]).sum::<f64>();
    }
    Ok((db, s))
}

/// Run MLE-IMU on prepared data.
pub fn mle_imu(p: &Prepared, s: &MleImuSettings) -> Result<Estimate, IdentifyError> {
    let n = p.len();
    if n < 20 {
        return Err(IdentifyError::Settings("mle_imu: session too short".into()));
    }
    let pr = MleProblem::new(p, s.torque_sigma_nm, s.wide_knee);
    let mut eta = pr.initial_eta();
    let mut beta: [f64; N_BETA] = match pr.wls_beta(&eta) {
        Some(b) => b,
        None => {
            let init = wls::wls_imu(p)?;
            std::array::from_fn(|i| init.beta[i])
        }
    };
    let m = NE * n;
    let mut ne = Normal {
        band: vec![[0.0; W]; m],
        hqg: vec![[0.0; N_BETA]; m],
        hgg: [[0.0; N_BETA]; N_BETA],
        gq: vec![0.0; m],
        gg: [0.0; N_BETA],
    };
    let mut wk = Work {
        band: vec![[0.0; W]; m],
        x: vec![[0.0; N_BETA + 1]; m],
        d_eta: vec![0.0; m],
        trial: vec![0.0; m],
    };
    let mut lambda = 1e-6;
    let mut iterations = 0;
    while iterations < s.max_iterations {
        iterations += 1;
        let c0 = assemble(&pr, &eta, &beta, &mut ne);
        let mut accepted = None;
        for _ in 0..15 {
            let Ok((db, _)) = solve(&ne, lambda, &mut wk) else {
                lambda = (lambda * 10.0).max(1e-6);
                continue;
            };
            for i in 0..m {
                wk.trial[i] = eta[i] + wk.d_eta[i];
            }
            let mut tb = beta;
            for (b, d) in tb.iter_mut().zip(&db) {
                *b += d;
            }
            // Step 2(d): β by WLS for the new η̂ — the exact minimizer of S over β for fixed η̂,
            // so never worse than the joint step's β.
            if let Some(bw) = pr.wls_beta(&wk.trial) {
                tb = bw;
            }
            let c1 = pr.cost(&wk.trial, &tb);
            if c1.is_finite() && c1 <= c0 {
                std::mem::swap(&mut eta, &mut wk.trial);
                beta = tb;
                lambda = (lambda / 10.0).max(1e-12);
                accepted = Some(c1);
                break;
            }
            lambda = (lambda * 10.0).max(1e-6);
        }
        let Some(c1) = accepted else { break };
        if c0 - c1 <= s.tolerance.max(1e-10 * c0) {
            break;
        }
    }
    let final_cost = assemble(&pr, &eta, &beta, &mut ne);
    let schur = solve(&ne, 0.0, &mut wk)
        .map(|(_, sc)| sc)
        .unwrap_or([[f64::NAN; N_BETA]; N_BETA]);
    let cov = nalgebra::SMatrix::<f64, N_BETA, N_BETA>::from_fn(|i, j| schur[i][j])
        .try_inverse()
        .unwrap_or_else(|| nalgebra::SMatrix::<f64, N_BETA, N_BETA>::from_element(f64::NAN));
    // Σ is known up to a scalar: scale the covariance by the reduced χ² (residuals − unknowns).
    let dof = (3 * n + 2 * (n - 2)) as f64 - (m + N_BETA) as f64;
    let scale = (2.0 * final_cost / dof.max(1.0)).max(0.0);
    let beta_v = Beta::from_fn(|i, _| beta[i]);
    if !beta_v.iter().all(|v| v.is_finite()) {
        return Err(IdentifyError::Numerical("mle_imu: non-finite β".into()));
    }
    Ok(Estimate {
        method: Method::MleImu,
        beta: beta_v,
        sigma: Beta::from_fn(|i, _| (cov[(i, i)] * scale).max(0.0).sqrt()),
        sigma_model: None,
        sigma_law: None,
        runtime_s: 0.0,
        iterations,
        cost: final_cost,
        gyro_bias_rad_s: None,
        pivot_sigma_nm: None,
        consistency: Consistency::default(),
    })
}
