//! Maximum likelihood over β and the latent pivot trajectory q1(t) — the errors-in-variables form of
//! the identification problem, beyond the thesis's MLE over all IMU-related signals.
//!
//! Unknowns: q1 at every sample of the prepared grid, β1…β9 and (optionally) a constant gyro bias b.
//! On the grid, q̇1 and q̈1 are central differences of the latent q1 (step T_s). Residuals at every
//! interior sample k, each divided by its noise standard deviation:
//!
//! * gyroscope: g_z − b − q̇1,
//! * accelerometer: a_x − l_s q̈1 − g sin q1 and a_y − l_s q̇1² − g cos q1,
//! * torque, pivot row: 0 − Z_pivot β, knee row: τ2 − Z_knee β (q2 and its derivatives from the
//!   optical encoder by filtered central differences, as in WLS-FCD).
//!
//! Every residual at k touches q1 at k−1, k, k+1 only, so JᵀJ is a pentadiagonal band in q1 bordered
//! by the 10 global columns (β, b). Each Levenberg–Marquardt step factors the band by banded Cholesky
//! and eliminates q1 with a Schur complement onto the 10 globals: O(N) per iteration. The noise
//! variances are unknown too; they are re-estimated from the residuals between passes (concentrated
//! likelihood), starting from the residuals of the initial guess (q1 from the IMU measurement model,
//! β from WLS-IMU). σ(β̂) is the square root of the diagonal of the inverse Schur complement at the
//! solution — the Cramér–Rao bound with q1 and b marginalized.

// The band/Schur kernels index several arrays with the same loop variables; iterator chains would
// obscure the linear algebra.
#![allow(clippy::needless_range_loop)]

use super::regressor::{Sample, d_torque_d_pivot, dot, rows_vs};
use super::{Consistency, Estimate, IdentifyError, Method, Prepared, wls};
use crate::model::leg::{Beta, N_BETA};

/// Number of global unknowns (β1…β9, gyro bias).
const NG: usize = N_BETA + 1;
/// Residual groups: gyro, accel x, accel y, pivot torque, knee torque.
const NR: usize = 5;

/// Settings of the latent-q1 ML estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct LatentSettings {
    /// Estimate a constant gyroscope bias.
    pub gyro_bias: bool,
    /// Variance re-estimation passes (≥ 1).
    pub passes: usize,
    /// Iteration limit per pass.
    pub max_iterations: usize,
    /// Decrease of the cost ½χ² below which the last pass has converged (absolute; a decrease of
    /// 0.5 is one standard deviation of the likelihood-ratio statistic, so 1e-3 is converged far
    /// beyond statistical relevance). Earlier passes stop at a decrease of 1.
    pub tolerance: f64,
}

impl Default for LatentSettings {
    fn default() -> Self {
        Self {
            gyro_bias: true,
            passes: 3,
            max_iterations: 30,
            tolerance: 1e-3,
        }
    }
}

/// The measured signals the latent ML uses, on the prepared grid.
struct Problem<'a> {
    p: &'a Prepared,
    sigma: [f64; NR],
    bias: bool,
}

/// State of the optimization: q1 trajectory and the globals (β, b).
#[derive(Clone)]
struct State {
    q1: Vec<f64>,
    glob: [f64; NG],
}

/// Normal equations in bordered-band form.
struct Normal {
    /// H(i, i−d) for d = 0, 1, 2.
    hqq: Vec<[f64; 3]>,
    /// H(q_i, globals).
    hqg: Vec<[f64; NG]>,
    /// H(globals, globals).
    hgg: [[f64; NG]; NG],
    /// Jᵀr, q part.
    gq: Vec<f64>,
    /// Jᵀr, globals.
    gg: [f64; NG],
}

impl Problem<'_> {
    fn sample(&self, st: &State, k: usize) -> (Sample, f64, f64) {
        let p = self.p;
        let h = p.ts;
        let v = (st.q1[k + 1] - st.q1[k - 1]) / (2.0 * h);
        let a = (st.q1[k + 1] - 2.0 * st.q1[k] + st.q1[k - 1]) / (h * h);
        let (s1, c1) = st.q1[k].sin_cos();
        (
            Sample {
                s1,
                c1,
                qd1: v,
                qdd1: a,
                q2: p.q2[k],
                qd2: p.qd2[k],
                qdd2: p.qdd2[k],
            },
            v,
            a,
        )
    }

    /// Unscaled residuals of the five groups at interior sample k.
    fn raw_residuals(&self, st: &State, k: usize) -> [f64; NR] {
        let p = self.p;
        let (x, v, a) = self.sample(st, k);
        let beta: [f64; 9] = std::array::from_fn(|i| st.glob[i]);
        let (z1, z2) = rows_vs(&x, p.g, p.coulomb_vs);
        [
            p.gz[k] - st.glob[N_BETA] - v,
            p.ax[k] - p.l_s * a - p.g * x.s1,
            p.ay[k] - p.l_s * v * v - p.g * x.c1,
            -dot(&z1, &beta),
            p.tau2[k] - dot(&z2, &beta),
        ]
    }

    fn cost(&self, st: &State) -> f64 {
        let mut c = 0.0;
        for k in 1..self.p.len() - 1 {
            let r = self.raw_residuals(st, k);
            for (ri, si) in r.iter().zip(&self.sigma) {
                c += (ri / si).powi(2);
            }
        }
        0.5 * c
    }

    fn group_rms(&self, st: &State) -> [f64; NR] {
        let mut s = [0.0; NR];
        let n = (self.p.len() - 2).max(1) as f64;
        for k in 1..self.p.len() - 1 {
            let r = self.raw_residuals(st, k);
            for (acc, ri) in s.iter_mut().zip(&r) {
                *acc += ri * ri;
            }
        }
        s.map(|v| (v / n).sqrt())
    }

    fn normal(&self, st: &State) -> (Normal, f64) {
        let p = self.p;
        let n = p.len();
        let h = p.ts;
        let mut ne = Normal {
            hqq: vec![[0.0; 3]; n],
            hqg: vec![[0.0; NG]; n],
            hgg: [[0.0; NG]; NG],
            gq: vec![0.0; n],
            gg: [0.0; NG],
        };
        let dv = [-1.0 / (2.0 * h), 0.0, 1.0 / (2.0 * h)];
        let da = [1.0 / (h * h), -2.0 / (h * h), 1.0 / (h * h)];
        let beta: [f64; 9] = std::array::from_fn(|i| st.glob[i]);
        let mut cost = 0.0;
        for k in 1..n - 1 {
            let (x, v, _) = self.sample(st, k);
            let r = self.raw_residuals(st, k);
            let (z1, z2) = rows_vs(&x, p.g, p.coulomb_vs);
            let (d1, d2) = d_torque_d_pivot(&x, &beta, p.g, p.coulomb_vs);
            let mut jq = [[0.0; 3]; NR];
            let mut jg = [[0.0; NG]; NR];
            for u in 0..3 {
                let e = if u == 1 { 1.0 } else { 0.0 };
                jq[0][u] = -dv[u];
                jq[1][u] = -p.l_s * da[u] - p.g * x.c1 * e;
                jq[2][u] = -2.0 * p.l_s * v * dv[u] + p.g * x.s1 * e;
                jq[3][u] = -(d1[0] * e + d1[1] * dv[u] + d1[2] * da[u]);
                jq[4][u] = -(d2[0] * e + d2[1] * dv[u] + d2[2] * da[u]);
            }
            if self.bias {
                jg[0][N_BETA] = -1.0;
            }
            for i in 0..N_BETA {
                jg[3][i] = -z1[i];
                jg[4][i] = -z2[i];
            }
            for g in 0..NR {
                let w = 1.0 / self.sigma[g];
                let rg = r[g] * w;
                cost += rg * rg;
                let jqg = jq[g].map(|j| j * w);
                let jgg = jg[g].map(|j| j * w);
                for u in 0..3 {
                    let i = k - 1 + u;
                    for wv in 0..=u {
                        ne.hqq[i][u - wv] += jqg[u] * jqg[wv];
                    }
                    ne.gq[i] += jqg[u] * rg;
                    if g >= 3 || (g == 0 && self.bias) {
                        for c in 0..NG {
                            ne.hqg[i][c] += jqg[u] * jgg[c];
                        }
                    }
                }
                if g >= 3 || (g == 0 && self.bias) {
                    for a in 0..NG {
                        ne.gg[a] += jgg[a] * rg;
                        for b in 0..=a {
                            ne.hgg[a][b] += jgg[a] * jgg[b];
                        }
                    }
                }
            }
        }
        for a in 0..NG {
            for b in 0..a {
                ne.hgg[b][a] = ne.hgg[a][b];
            }
        }
        (ne, 0.5 * cost)
    }
}

/// In-place banded Cholesky (bandwidth 2) of `band` (band[i][d] = A(i, i−d)).
fn band_cholesky(band: &mut [[f64; 3]]) -> Result<(), IdentifyError> {
    for i in 0..band.len() {
        for d in (0..=2usize.min(i)).rev() {
            let j = i - d;
            let mut s = band[i][d];
            // Σ_{m} L(i, m) L(j, m) for m in [i−2, j).
            for m in i.saturating_sub(2)..j {
                s -= band[i][i - m] * band[j][j - m];
            }
            if d == 0 {
                if !(s > 0.0) || !s.is_finite() {
                    return Err(IdentifyError::Numerical(format!(
                        "ml_latent: band not positive definite at sample {i}"
                    )));
                }
                band[i][0] = s.sqrt();
            } else {
                band[i][d] = s / band[j][0];
            }
        }
    }
    Ok(())
}

/// Solve L Lᵀ X = R in place for every column of the rows `r`.
fn band_solve<const M: usize>(l: &[[f64; 3]], r: &mut [[f64; M]]) {
    let n = l.len();
    for i in 0..n {
        for d in 1..=2usize.min(i) {
            let lij = l[i][d];
            let (head, tail) = r.split_at_mut(i);
            let src = &head[i - d];
            for c in 0..M {
                tail[0][c] -= lij * src[c];
            }
        }
        for c in 0..M {
            r[i][c] /= l[i][0];
        }
    }
    for i in (0..n).rev() {
        for d in 1..=2usize {
            if i + d < n {
                let lji = l[i + d][d];
                let (head, tail) = r.split_at_mut(i + 1);
                let src = &tail[d - 1];
                for c in 0..M {
                    head[i][c] -= lji * src[c];
                }
            }
        }
        for c in 0..M {
            r[i][c] /= l[i][0];
        }
    }
}

/// Solve a small dense SPD system by Cholesky; returns None if not positive definite.
fn dense_spd_solve(a: &[[f64; NG]; NG], b: &[f64; NG]) -> Option<[f64; NG]> {
    let m = nalgebra::SMatrix::<f64, NG, NG>::from_fn(|i, j| a[i][j]);
    let v = nalgebra::SVector::<f64, NG>::from_column_slice(b);
    let x = m.cholesky()?.solve(&v);
    Some(std::array::from_fn(|i| x[i]))
}

/// A step: (δq1 per sample, δ globals, the damped Schur complement it was solved with).
type Step = (Vec<f64>, [f64; NG], [[f64; NG]; NG]);

/// Result of the Schur elimination: the step and the (damped) Schur complement.
fn solve_step(ne: &Normal, lambda: f64, bias: bool) -> Result<Step, IdentifyError> {
    let n = ne.hqq.len();
    let mut band = ne.hqq.clone();
    for row in band.iter_mut() {
        row[0] += lambda * row[0].max(1e-12);
    }
    band_cholesky(&mut band)?;
    // Columns 0..NG: A⁻¹ Hqg; column NG: A⁻¹(−gq).
    let mut x: Vec<[f64; NG + 1]> = (0..n)
        .map(|i| {
            let mut r = [0.0; NG + 1];
            r[..NG].copy_from_slice(&ne.hqg[i]);
            r[NG] = -ne.gq[i];
            r
        })
        .collect();
    band_solve(&band, &mut x);
    let mut s = ne.hgg;
    let mut rhs = ne.gg.map(|g| -g);
    for i in 0..n {
        let hg = &ne.hqg[i];
        for a in 0..NG {
            rhs[a] -= hg[a] * x[i][NG];
            for b in 0..NG {
                s[a][b] -= hg[a] * x[i][b];
            }
        }
    }
    for a in 0..NG {
        s[a][a] += lambda * ne.hgg[a][a].max(1e-12);
    }
    if !bias {
        for a in 0..NG {
            s[N_BETA][a] = 0.0;
            s[a][N_BETA] = 0.0;
        }
        s[N_BETA][N_BETA] = 1.0;
        rhs[N_BETA] = 0.0;
    }
    let dg = dense_spd_solve(&s, &rhs)
        .ok_or_else(|| IdentifyError::Numerical("ml_latent: Schur complement not SPD".into()))?;
    let dq = x
        .iter()
        .map(|row| row[NG] - (0..NG).map(|b| row[b] * dg[b]).sum::<f64>())
        .collect();
    Ok((dq, dg, s))
}

/// Run the latent-q1 ML estimator.
pub fn ml_latent(p: &Prepared, s: &LatentSettings) -> Result<Estimate, IdentifyError> {
    if p.len() < 20 {
        return Err(IdentifyError::Settings(
            "ml_latent: session too short".into(),
        ));
    }
    let init = wls::wls_imu(p)?;
    let mut st = State {
        q1: p
            .s1_imu
            .iter()
            .zip(&p.c1_imu)
            .map(|(s, c)| s.atan2(*c))
            .collect(),
        glob: std::array::from_fn(|i| if i < N_BETA { init.beta[i] } else { 0.0 }),
    };
    let mut prob = Problem {
        p,
        sigma: [1.0; NR],
        bias: s.gyro_bias,
    };
    let floor = |v: f64| v.max(1e-9);
    prob.sigma = prob.group_rms(&st).map(floor);
    let mut iterations = 0;
    let mut schur = [[0.0; NG]; NG];
    let passes = s.passes.max(1);
    for pass in 0..passes {
        if pass > 0 {
            prob.sigma = prob.group_rms(&st).map(floor);
        }
        // Early passes only need to get the variances right; the last one converges tightly.
        let tol = if pass + 1 < passes {
            s.tolerance.max(1.0)
        } else {
            s.tolerance
        };
        let mut lambda = 1e-6;
        for _ in 0..s.max_iterations {
            iterations += 1;
            let (ne, c0) = prob.normal(&st);
            let mut cost = c0;
            let mut accepted = false;
            for _ in 0..12 {
                let (dq, dg, _) = solve_step(&ne, lambda, s.gyro_bias)?;
                let mut trial = st.clone();
                for (q, d) in trial.q1.iter_mut().zip(&dq) {
                    *q += d;
                }
                for (g, d) in trial.glob.iter_mut().zip(&dg) {
                    *g += d;
                }
                let c1 = prob.cost(&trial);
                if c1.is_finite() && c1 <= c0 {
                    st = trial;
                    lambda = (lambda / 3.0).max(1e-12);
                    accepted = true;
                    cost = c1;
                    break;
                }
                lambda *= 8.0;
            }
            if !accepted || (c0 - cost) <= tol {
                break;
            }
        }
    }
    let (ne, final_cost) = prob.normal(&st);
    if let Ok((_, _, sc)) = solve_step(&ne, 0.0, s.gyro_bias) {
        schur = sc;
    }
    let cov = nalgebra::SMatrix::<f64, NG, NG>::from_fn(|i, j| schur[i][j])
        .try_inverse()
        .unwrap_or_else(|| nalgebra::SMatrix::<f64, NG, NG>::from_element(f64::NAN));
    let beta = Beta::from_fn(|i, _| st.glob[i]);
    if !beta.iter().all(|v| v.is_finite()) {
        return Err(IdentifyError::Numerical("ml_latent: non-finite β".into()));
    }
    Ok(Estimate {
        method: Method::MlLatent,
        beta,
        sigma: Beta::from_fn(|i, _| cov[(i, i)].max(0.0).sqrt()),
        runtime_s: 0.0,
        iterations,
        cost: final_cost,
        gyro_bias_rad_s: s.gyro_bias.then_some(st.glob[N_BETA]),
        consistency: Consistency::default(),
    })
}
