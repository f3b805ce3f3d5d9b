//! Maximum likelihood over β and the latent pivot trajectory q1(t) — the errors-in-variables form of
//! the identification problem, beyond the thesis's MLE over all IMU-related signals.
//!
//! Unknowns: q1 at every sample of the prepared grid, β1…β9 and (optionally) a constant gyro bias b.
//! On the grid, q̇1 and q̈1 are central differences of the latent q1 (step T_s). Residuals at every
//! interior sample k, each divided by its noise standard deviation:
//!
//! * gyroscope: g_z − b − q̇1,
//! * accelerometer: a_x − l_s q̈1 − g sin q1 and a_y − l_s q̇1² − g cos q1,
//! * torque, pivot row: 0 − Z_pivot β, knee row: τ̄2 − Z_knee β, where τ̄2(t_k) is the mean of the
//!   held torques before and after t_k — the torque a central difference around t_k sees — and q2
//!   and its derivatives are the *wide-band* optical knee signals (`Prepared::q2_w` etc., 80 Hz,
//!   n_cd = 1 by default): the IMU and torque residuals are unfiltered, and a narrow knee filter
//!   smooths away the q̈2 kinks of the friction torque at knee reversals, which biases the friction
//!   parameters (see docs/identification-methods.md).
//!
//! Every residual at k touches q1 at k−1, k, k+1 only, so the Hessian is a pentadiagonal band in q1
//! bordered by the 10 global columns (β, b). Each damped Newton step factors the band by a banded
//! Cholesky and eliminates q1 with a Schur complement onto the 10 globals: O(N) per iteration, one
//! fused pass for residuals, Jacobian and Hessian, no allocation inside the loop.
//!
//! Steps are Levenberg–Marquardt on the Gauss–Newton matrix JᵀWJ (Marquardt scaling). Optionally
//! (`full_newton`) the second-order term Σ r W ∇²r, local to each stencil too, is added; with the
//! fixed noise levels below it does not reduce the iteration count (6 on the 60 s benchmark either
//! way), so it is off by default. Where the full Hessian is not positive definite the step falls
//! back to Gauss–Newton.
//!
//! Noise levels are fixed before the optimization ([`noise_levels`]): each sensor group's white-noise
//! level from the raw-minus-low-passed signal, the pivot row weighted like the knee torque. (Joint
//! ML estimation of the variances is degenerate here, see [`noise_levels`].) Initial guess: q1 from
//! the IMU measurement model, β from WLS-IMU. Two covariances come out of the solution: the inverse
//! Schur complement of the Gauss–Newton (Fisher) matrix — the Cramér–Rao bound with q1 and b
//! marginalized, `Estimate::sigma_model` — and the robust sandwich around it ([`robust_covariance`]),
//! which is the stated σ(β̂).

// The band/Schur kernels index several arrays with the same loop variables; iterator chains would
// obscure the linear algebra.
#![allow(clippy::needless_range_loop)]

mod marginal;

use super::consistency::Consistency;
use super::error::IdentifyError;
use super::estimate::Estimate;
use super::filter::filtfilt_or_pass;
use super::method::Method;
use super::prepare::Prepared;
use super::regressor::coulomb;
use super::wls;
use crate::model::leg::{Beta, N_BETA};

/// Number of global unknowns of the plain estimator (β1…β9, gyro bias).
const NG: usize = N_BETA + 1;
/// Residual groups: gyro, accel x, accel y, pivot torque, knee torque.
pub const NR: usize = 5;
/// Index of the gyro-bias global.
const BIAS: usize = N_BETA;
/// Most extra linear columns [`ml_latent_extended`] takes.
pub const MAX_EXTRA: usize = 24;
/// Globals of the extended estimator: β1…β9, gyro bias, up to [`MAX_EXTRA`] extra columns.
pub const NG_EXT: usize = NG + MAX_EXTRA;

/// Extra linear terms of the residuals, for model extensions (the discrepancy workflow's candidate
/// effects): with parameters θ, residual group g at sample k becomes r_g(k) − Σ_j θ_j c_j,g(k).
/// The columns depend on the data only, so they enter the problem linearly.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExtraColumns {
    /// Number of columns m.
    pub m: usize,
    /// c_j,g(k) at index k·m + j, on the prepared grid.
    pub values: Vec<[f64; NR]>,
}

impl ExtraColumns {
    /// No extra columns.
    pub fn none() -> Self {
        Self::default()
    }

    /// Columns from per-column series (each of length n).
    pub fn from_columns(cols: &[Vec<[f64; NR]>], n: usize) -> Result<Self, IdentifyError> {
        let m = cols.len();
        if m > MAX_EXTRA {
            return Err(IdentifyError::Settings(format!(
                "{m} extra columns; at most {MAX_EXTRA}"
            )));
        }
        if let Some(c) = cols.iter().find(|c| c.len() != n) {
            return Err(IdentifyError::Settings(format!(
                "extra column of length {} on a grid of {n}",
                c.len()
            )));
        }
        let mut values = Vec::with_capacity(n * m);
        for k in 0..n {
            for c in cols {
                values.push(c[k]);
            }
        }
        Ok(Self { m, values })
    }

    #[inline(always)]
    fn at(&self, k: usize) -> &[[f64; NR]] {
        &self.values[k * self.m..(k + 1) * self.m]
    }
}

/// Settings of the latent-q1 ML estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct LatentSettings {
    /// Estimate a constant gyroscope bias.
    pub gyro_bias: bool,
    /// Iteration limit (damped Newton steps).
    pub max_iterations: usize,
    /// Convergence: stop when an accepted step lowers ½χ² by less than this (absolute; a decrease
    /// of 0.5 is one standard deviation of the likelihood-ratio statistic, so 1e-2 is converged far
    /// beyond statistical relevance).
    pub tolerance: f64,
    /// Add the second-order term Σ r W ∇²r to the Gauss–Newton matrix (full Newton steps).
    pub full_newton: bool,
    /// Noise standard deviation of the pivot torque row [N·m]; `None` = that of the knee torque.
    pub pivot_sigma_nm: Option<f64>,
    /// Fit β to the marginal likelihood with the latent q1 integrated out (Laplace; module
    /// `marginal`) instead of the joint likelihood over (q1, β): q1 at the joint optimum, β at the
    /// marginal one (the Laplace terms' dependence on q1 is left out of the steps). σ(β̂) leaves
    /// out the Laplace terms' curvature in β.
    pub marginal: bool,
    /// Without a `pivot_sigma_nm`: choose the pivot row's noise level by the marginal likelihood
    /// and fit β marginally at it (`identify::pivot_noise`; read by the `ml_latent` method of
    /// `identify::run_method`, not by the estimators here: the discrepancy workflow compares
    /// models at fixed noise levels).
    pub choose_pivot_sigma: bool,
}

impl Default for LatentSettings {
    fn default() -> Self {
        Self {
            gyro_bias: true,
            max_iterations: 40,
            tolerance: 1e-2,
            full_newton: false,
            pivot_sigma_nm: None,
            marginal: false,
            choose_pivot_sigma: true,
        }
    }
}

/// The measured signals the latent ML uses, on the prepared grid, with per-sample constants.
struct Problem<'a, const G: usize> {
    p: &'a Prepared,
    /// sin q2, cos q2 per sample.
    sc2: Vec<(f64, f64)>,
    /// Knee Coulomb column per sample ([`knee_coulomb_column`]: the law at q̇2_w, filtered).
    ck2: Vec<f64>,
    /// Knee torque at t_k as the central differences see it: the mean of the torques held before
    /// and after t_k.
    tau2: Vec<f64>,
    /// Inverse variances of the groups.
    w: [f64; NR],
    /// Which globals are estimated (the others stay at their current values).
    active: [bool; G],
    /// Extra linear columns (globals NG.. in order).
    extra: &'a ExtraColumns,
    /// Stick band [rad/s] of both joints (0: no stick phase).
    stick: f64,
}

/// Normal equations in bordered-band form.
pub(crate) struct Normal<const G: usize> {
    /// H(i, i−d) for d = 0, 1, 2.
    pub hqq: Vec<[f64; 3]>,
    /// H(q_i, globals).
    pub hqg: Vec<[f64; G]>,
    /// H(globals, globals).
    pub hgg: [[f64; G]; G],
    /// Gradient, q part.
    pub gq: Vec<f64>,
    /// Gradient, globals.
    pub gg: [f64; G],
}

impl<const G: usize> Normal<G> {
    fn new(n: usize) -> Self {
        Self {
            hqq: vec![[0.0; 3]; n],
            hqg: vec![[0.0; G]; n],
            hgg: [[0.0; G]; G],
            gq: vec![0.0; n],
            gg: [0.0; G],
        }
    }

    fn clear(&mut self) {
        self.hqq.fill([0.0; 3]);
        self.hqg.fill([0.0; G]);
        self.hgg = [[0.0; G]; G];
        self.gq.fill(0.0);
        self.gg = [0.0; G];
    }
}

/// A joint's state in the stick band at one sample.
#[derive(Debug, Clone, Copy, Default)]
struct Stuck {
    /// The joint's measured velocity is in the band.
    in_band: bool,
    /// Its friction took an inner value: the torque row is free.
    free: bool,
    /// In the band: the torque row's residual without the Coulomb term (what the friction holds).
    held: f64,
}

/// The torque rows (residual index, Coulomb global) of the pivot and the knee.
const STICK_ROWS: [(usize, usize); 2] = [(3, 7), (4, 8)];
/// Residual indices of the torque rows (pivot, knee).
const G_ROWS: [usize; 2] = [STICK_ROWS[0].0, STICK_ROWS[1].0];

/// Central-difference weights of q̇1 (× 1/T_s) and q̈1 (× 1/T_s²) on the stencil k−1, k, k+1.
const DV: [f64; 3] = [-0.5, 0.0, 0.5];
const DA: [f64; 3] = [1.0, -2.0, 1.0];

/// Derivatives at one interior sample with respect to the latent q1.
struct Stencil {
    /// ∂r_g/∂q_{k−1+u} for each residual group g and u = 0, 1, 2.
    jq: [[f64; 3]; NR],
    /// ∂(Zβ)/∂(q1, q̇1, q̈1) of the pivot and the knee row.
    d: [[f64; 3]; 2],
}

/// Residuals of one interior sample and the pivot-variable derivatives of the torque rows.
struct Local {
    r: [f64; NR],
    /// Regressor rows (pivot, knee).
    z: [[f64; N_BETA]; 2],
    /// Velocity of the latent q1.
    v: f64,
    /// Stick band state of the pivot and the knee.
    stuck: [Stuck; 2],
    /// Pivot Coulomb shape and its first two derivatives at v.
    cf: [f64; 3],
    s1: f64,
    c1: f64,
    s2: f64,
    c2: f64,
    s12: f64,
    c12: f64,
}

impl<const G: usize> Problem<'_, G> {
    fn new<'a>(p: &'a Prepared, active: [bool; G], extra: &'a ExtraColumns) -> Problem<'a, G> {
        Problem {
            p,
            sc2: p.q2_w.iter().map(|q| q.sin_cos()).collect(),
            ck2: knee_coulomb_column(p),
            tau2: (0..p.len())
                .map(|k| 0.5 * (p.tau2[k.saturating_sub(1)] + p.tau2[k]))
                .collect(),
            w: [1.0; NR],
            active,
            extra,
            stick: p.stick_band_rad_s.max(0.0),
        }
    }

    /// Residuals and regressor rows at interior sample k for trajectory `q` and globals `g`.
    #[inline(always)]
    fn local(&self, q: &[f64], glob: &[f64; G], k: usize) -> Local {
        let p = self.p;
        let h = p.ts;
        let v = (q[k + 1] - q[k - 1]) / (2.0 * h);
        let a = (q[k + 1] - 2.0 * q[k] + q[k - 1]) / (h * h);
        let (s1, c1) = q[k].sin_cos();
        let (s2, c2) = self.sc2[k];
        let (qd2, qdd2) = (p.qd2_w[k], p.qdd2_w[k]);
        let s12 = s1 * c2 + c1 * s2;
        let c12 = c1 * c2 - s1 * s2;
        let g = p.g;
        let mut cf = coulomb_all(v, p.pivot_vs());
        let mut z1 = [
            a,
            a + qdd2,
            c2 * (2.0 * a + qdd2) - s2 * (2.0 * v * qd2 + qd2 * qd2),
            g * s1,
            g * s12,
            v,
            0.0,
            cf[0],
            0.0,
        ];
        let mut z2 = [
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
        let mut t1 = 0.0;
        let mut t2 = 0.0;
        for i in 0..N_BETA {
            t1 += z1[i] * glob[i];
            t2 += z2[i] * glob[i];
        }
        let mut r = [
            p.gz[k] - glob[BIAS] - v,
            p.ax[k] - p.l_s * a - g * s1,
            p.ay[k] - p.l_s * v * v - g * c1,
            -t1,
            self.tau2[k] - t2,
        ];
        if self.extra.m > 0 {
            for (j, c) in self.extra.at(k).iter().enumerate() {
                let th = glob[NG + j];
                for gi in 0..NR {
                    r[gi] -= th * c[gi];
                }
            }
        }
        // Stick band: while a joint's measured velocity (gyro for the pivot, encoder for the knee)
        // is in the band, its friction holds whatever torque it can, up to ±F_c; the row keeps
        // only the excess over that bound (and is free when there is none).
        let mut stuck = [Stuck::default(); 2];
        if self.stick > 0.0 {
            for (j, &(row, col)) in STICK_ROWS.iter().enumerate() {
                let vel = if j == 0 { p.qd1_imu[k] } else { qd2 };
                if vel.abs() >= self.stick {
                    continue;
                }
                let z = if j == 0 { &mut z1 } else { &mut z2 };
                let held = r[row] + z[col] * glob[col];
                let free = held.abs() <= glob[col].max(0.0);
                if free {
                    r[row] = 0.0;
                } else {
                    z[col] = held.signum();
                    r[row] = held - z[col] * glob[col];
                }
                if j == 0 {
                    // The pivot's Coulomb term no longer depends on the latent velocity.
                    cf = [z[col], 0.0, 0.0];
                }
                stuck[j] = Stuck {
                    in_band: true,
                    free,
                    held,
                };
            }
        }
        Local {
            r,
            z: [z1, z2],
            v,
            stuck,
            cf,
            s1,
            c1,
            s2,
            c2,
            s12,
            c12,
        }
    }

    /// The residuals' derivatives with respect to the stencil q_{k−1}, q_k, q_{k+1} at interior
    /// sample k (`l` = [`Self::local`] there), and those of the torque rows' Zβ with respect to
    /// (q1, q̇1, q̈1).
    #[inline(always)]
    fn stencil_jacobian(&self, l: &Local, b: &[f64; G], k: usize) -> Stencil {
        let p = self.p;
        let h = p.ts;
        let (g, ls) = (p.g, p.l_s);
        let cs1 = l.cf[1];
        let qd2 = p.qd2_w[k];
        let d1 = [
            b[3] * g * l.c1 + b[4] * g * l.c12,
            -2.0 * b[2] * l.s2 * qd2 + b[5] + b[7] * cs1,
            b[0] + b[1] + 2.0 * b[2] * l.c2,
        ];
        let d2 = [
            b[4] * g * l.c12,
            2.0 * b[2] * l.s2 * l.v,
            b[1] + b[2] * l.c2,
        ];
        let mut jq = [[0.0; 3]; NR];
        for u in 0..3 {
            let e = if u == 1 { 1.0 } else { 0.0 };
            let (dv, da) = (DV[u] / h, DA[u] / (h * h));
            jq[0][u] = -dv;
            jq[1][u] = -ls * da - g * l.c1 * e;
            jq[2][u] = -2.0 * ls * l.v * dv + g * l.s1 * e;
            jq[3][u] = -(d1[0] * e + d1[1] * dv + d1[2] * da);
            jq[4][u] = -(d2[0] * e + d2[1] * dv + d2[2] * da);
        }
        Stencil { jq, d: [d1, d2] }
    }

    /// [`Self::local`] at interior sample k and the groups' weights there: a torque row whose
    /// friction is free in the stick band weighs nothing.
    #[inline(always)]
    fn weights_at(&self, q: &[f64], glob: &[f64; G], k: usize) -> ([f64; NR], Local) {
        let l = self.local(q, glob, k);
        let mut w = self.w;
        for (st, &(row, _)) in l.stuck.iter().zip(&STICK_ROWS) {
            if st.free {
                w[row] = 0.0;
            }
        }
        (w, l)
    }

    /// Sums of squared raw residuals per group and the weighted cost ½ Σ w r².
    fn sums(&self, q: &[f64], glob: &[f64; G]) -> ([f64; NR], f64) {
        let mut s = [0.0; NR];
        for k in 1..self.p.len() - 1 {
            let r = self.local(q, glob, k).r;
            for g in 0..NR {
                s[g] += r[g] * r[g];
            }
        }
        let c = (0..NR).map(|g| self.w[g] * s[g]).sum::<f64>();
        (s, 0.5 * c)
    }

    /// The stick band's account at (q, glob): samples in the band, those of them whose friction
    /// took an inner value, and what the band adds to ½ Σ w r² to make the negative
    /// log-likelihood (each band sample's [`band_sample_cost`] less its ½ w r²).
    fn stick_account(&self, q: &[f64], glob: &[f64; G]) -> (usize, usize, f64) {
        let (mut band, mut free, mut extra) = (0, 0, 0.0);
        if self.stick <= 0.0 {
            return (band, free, extra);
        }
        for k in 1..self.p.len() - 1 {
            let l = self.local(q, glob, k);
            for (st, &(row, col)) in l.stuck.iter().zip(&STICK_ROWS) {
                if st.in_band {
                    band += 1;
                    free += usize::from(st.free);
                    let w = self.w[row];
                    extra += band_sample_cost(st.held, glob[col], 1.0 / w.sqrt())
                        - 0.5 * w * l.r[row] * l.r[row];
                }
            }
        }
        (band, free, extra)
    }

    fn cost(&self, q: &[f64], glob: &[f64; G]) -> f64 {
        self.sums(q, glob).1
    }

    /// Assemble gradient and Hessian (Gauss–Newton part, plus the second-order part when `full`)
    /// in one pass over the samples. Returns the cost.
    ///
    /// With `blocks`, the globals' gradient is also summed per block of samples (the score the
    /// robust covariance needs).
    fn normal(
        &self,
        q: &[f64],
        glob: &[f64; G],
        full: bool,
        ne: &mut Normal<G>,
        mut blocks: Option<&mut ScoreBlocks<G>>,
    ) -> f64 {
        let p = self.p;
        let n = p.len();
        let h = p.ts;
        let (g, ls) = (p.g, p.l_s);
        ne.clear();
        let dv = [-1.0 / (2.0 * h), 0.0, 1.0 / (2.0 * h)];
        let da = [1.0 / (h * h), -2.0 / (h * h), 1.0 / (h * h)];
        let b = glob;
        let mut cost = 0.0;
        for k in 1..n - 1 {
            // Without `blocks` this pass copies nothing per sample.
            let gg_before = if blocks.is_some() { Some(ne.gg) } else { None };
            let (w, l) = self.weights_at(q, glob, k);
            let r = l.r;
            for gi in 0..NR {
                cost += w[gi] * r[gi] * r[gi];
            }
            let cs1 = l.cf[1];
            let qd2 = p.qd2_w[k];
            let jq = self.stencil_jacobian(&l, glob, k).jq;
            // Local 3×3 q-block, gradient.
            let mut hl = [[0.0; 3]; 3];
            let mut gl = [0.0; 3];
            for gi in 0..NR {
                let wg = w[gi];
                for u in 0..3 {
                    let wj = wg * jq[gi][u];
                    gl[u] += wj * r[gi];
                    for v in 0..=u {
                        hl[u][v] += wj * jq[gi][v];
                    }
                }
            }
            // q–β block and β–β block from the torque rows (residual = −Zβ (+τ2)).
            let mut hqb = [[0.0; G]; 3];
            let (w3, w4) = (w[3], w[4]);
            for u in 0..3 {
                let (a3, a4) = (w3 * jq[3][u], w4 * jq[4][u]);
                for i in 0..N_BETA {
                    hqb[u][i] = -(a3 * l.z[0][i] + a4 * l.z[1][i]);
                }
            }
            if self.active[BIAS] {
                for u in 0..3 {
                    hqb[u][BIAS] = -w[0] * jq[0][u];
                }
                ne.gg[BIAS] -= w[0] * r[0];
                ne.hgg[BIAS][BIAS] += w[0];
            }
            if self.extra.m > 0 {
                // Extra columns: ∂r_g/∂θ_j = −c_j,g; cross terms with q, β, the bias and each other.
                let cols = self.extra.at(k);
                for (j, c) in cols.iter().enumerate() {
                    let gj = NG + j;
                    let wc: [f64; NR] = std::array::from_fn(|gi| w[gi] * c[gi]);
                    for u in 0..3 {
                        hqb[u][gj] = -(0..NR).map(|gi| wc[gi] * jq[gi][u]).sum::<f64>();
                    }
                    ne.gg[gj] -= (0..NR).map(|gi| wc[gi] * r[gi]).sum::<f64>();
                    for i in 0..N_BETA {
                        ne.hgg[gj][i] += wc[3] * l.z[0][i] + wc[4] * l.z[1][i];
                    }
                    ne.hgg[gj][BIAS] += wc[0];
                    for (j2, c2) in cols[..=j].iter().enumerate() {
                        ne.hgg[gj][NG + j2] += (0..NR).map(|gi| wc[gi] * c2[gi]).sum::<f64>();
                    }
                }
            }
            let (wr3, wr4) = (w3 * r[3], w4 * r[4]);
            for i in 0..N_BETA {
                let (z1i, z2i) = (l.z[0][i], l.z[1][i]);
                ne.gg[i] -= wr3 * z1i + wr4 * z2i;
                let (a1, a2) = (w3 * z1i, w4 * z2i);
                for j in 0..=i {
                    ne.hgg[i][j] += a1 * l.z[0][j] + a2 * l.z[1][j];
                }
            }
            if full {
                // Σ w r ∇²r over the stencil: second derivatives in (q1, q̇1, q̈1) mapped by
                // m = (e, dv, da); q̈1 enters every residual linearly.
                let c2v = l.cf[2];
                // Coefficients of e eᵀ and dv dvᵀ.
                let cee = w[1] * r[1] * (g * l.s1)
                    + w[2] * r[2] * (g * l.c1)
                    + wr3 * (b[3] * g * l.s1 + b[4] * g * l.s12)
                    + wr4 * (b[4] * g * l.s12);
                let cvv =
                    w[2] * r[2] * (-2.0 * ls) - wr3 * (b[7] * c2v) - wr4 * (2.0 * b[2] * l.s2);
                for u in 0..3 {
                    let eu = if u == 1 { 1.0 } else { 0.0 };
                    for v in 0..=u {
                        let ev = if v == 1 { 1.0 } else { 0.0 };
                        hl[u][v] += cee * eu * ev + cvv * dv[u] * dv[v];
                    }
                }
                // ∂²r/∂β∂q = −∂Z/∂q for the torque rows.
                // Pivot row: ∂Z1/∂q1 = (.., g c1 [3], g c12 [4]); ∂/∂q̇1 = (−2 s2 q̇2 [2], 1 [5],
                // C' [7]); ∂/∂q̈1 = (1 [0], 1 [1], 2 c2 [2]).
                // Knee row: ∂Z2/∂q1 = g c12 [4]; ∂/∂q̇1 = 2 s2 q̇1 [2]; ∂/∂q̈1 = 1 [1], c2 [2].
                for u in 0..3 {
                    let eu = if u == 1 { 1.0 } else { 0.0 };
                    let (dvu, dau) = (dv[u], da[u]);
                    let hb = &mut hqb[u];
                    hb[0] -= wr3 * dau;
                    hb[1] -= (wr3 + wr4) * dau;
                    hb[2] -= wr3 * (-2.0 * l.s2 * qd2 * dvu + 2.0 * l.c2 * dau)
                        + wr4 * (2.0 * l.s2 * l.v * dvu + l.c2 * dau);
                    hb[3] -= wr3 * g * l.c1 * eu;
                    hb[4] -= (wr3 + wr4) * g * l.c12 * eu;
                    hb[5] -= wr3 * dvu;
                    hb[7] -= wr3 * cs1 * dvu;
                }
            }
            for u in 0..3 {
                let i = k - 1 + u;
                ne.gq[i] += gl[u];
                for v in 0..=u {
                    ne.hqq[i][u - v] += hl[u][v];
                }
                for c in 0..G {
                    ne.hqg[i][c] += hqb[u][c];
                }
            }
            if let (Some(bs), Some(before)) = (blocks.as_deref_mut(), gg_before) {
                bs.add(k, &ne.gg, &before);
            }
        }
        for a in 0..G {
            for c in 0..a {
                ne.hgg[c][a] = ne.hgg[a][c];
            }
        }
        0.5 * cost
    }
}

/// The knee's Coulomb column of the torque row: the law's shape at the wide-band knee velocity,
/// passed through the knee's wide-band filter ([`through_knee_filter`]).
pub(crate) fn knee_coulomb_column(p: &Prepared) -> Vec<f64> {
    p.knee_coulomb_through(p.knee_wide_filter.as_ref())
}

/// A knee torque column `x` passed through the zero-phase filter that formed q̈2_w
/// (`Prepared::knee_wide_filter`; unchanged without one). A friction torque that switches with the
/// knee's direction steps at each reversal, and q̈2 steps with it; the filtered q̈2_w smears that
/// step over the filter's response, so the torque row must balance it with the friction step
/// smeared the same way. Unfiltered, the best Coulomb law is a wider one whose width follows the
/// knee's acceleration at the reversals instead of the joint's friction.
pub(crate) fn through_knee_filter(p: &Prepared, x: Vec<f64>) -> Vec<f64> {
    filtfilt_or_pass(p.knee_wide_filter.as_ref(), x)
}

/// coulomb(v, vs) and its first and second derivatives in v (one tanh; sign() has zero slope).
#[inline(always)]
fn coulomb_all(v: f64, vs: f64) -> [f64; 3] {
    if vs > 0.0 {
        let t = (v / vs).tanh();
        let d = (1.0 - t * t) / vs;
        [t, d, -2.0 * t * d / vs]
    } else {
        [coulomb(v, vs), 0.0, 0.0]
    }
}

/// In-place banded Cholesky of a symmetric band matrix with `W − 1` sub-diagonals
/// (`band[i][d]` = A(i, i−d)); on success `band` holds L with the same layout.
pub(crate) fn band_cholesky<const W: usize>(band: &mut [[f64; W]]) -> Result<(), IdentifyError> {
    for i in 0..band.len() {
        for d in (0..W.min(i + 1)).rev() {
            let j = i - d;
            let mut s = band[i][d];
            // Σ_m L(i, m) L(j, m) for m in [i−W+1, j).
            for m in (i + 1).saturating_sub(W)..j {
                s -= band[i][i - m] * band[j][j - m];
            }
            if d == 0 {
                if !(s > 0.0) || !s.is_finite() {
                    return Err(IdentifyError::Numerical(format!(
                        "band not positive definite at row {i}"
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

/// Solve L Lᵀ X = R in place for every column of the rows `r` (L from [`band_cholesky`]).
pub(crate) fn band_solve<const W: usize, const M: usize>(l: &[[f64; W]], r: &mut [[f64; M]]) {
    let n = l.len();
    for i in 0..n {
        let mut acc = r[i];
        for d in 1..W.min(i + 1) {
            let lij = l[i][d];
            let src = &r[i - d];
            for c in 0..M {
                acc[c] -= lij * src[c];
            }
        }
        let inv = 1.0 / l[i][0];
        for c in 0..M {
            acc[c] *= inv;
        }
        r[i] = acc;
    }
    for i in (0..n).rev() {
        let mut acc = r[i];
        for d in 1..W {
            if i + d < n {
                let lji = l[i + d][d];
                let src = &r[i + d];
                for c in 0..M {
                    acc[c] -= lji * src[c];
                }
            }
        }
        let inv = 1.0 / l[i][0];
        for c in 0..M {
            acc[c] *= inv;
        }
        r[i] = acc;
    }
}

/// Solve a small dense SPD system by Cholesky; returns None if not positive definite.
pub(crate) fn dense_spd_solve<const K: usize>(a: &[[f64; K]; K], b: &[f64; K]) -> Option<[f64; K]> {
    let m = nalgebra::SMatrix::<f64, K, K>::from_fn(|i, j| a[i][j]);
    let v = nalgebra::SVector::<f64, K>::from_column_slice(b);
    let x = m.cholesky()?.solve(&v);
    Some(std::array::from_fn(|i| x[i]))
}

/// Work buffers of the marginal likelihood's Laplace terms (module `marginal`; allocated once per
/// run).
struct MarginalWork {
    /// H_qq's band, then its Cholesky factor.
    band: Vec<[f64; 3]>,
    /// H_qq⁻¹ within the band: Σ(i, i−d) for d = 0, 1, 2.
    inverse: Vec<[f64; 3]>,
}

impl MarginalWork {
    fn new(n: usize) -> Self {
        Self {
            band: vec![[0.0; 3]; n],
            inverse: vec![[0.0; 3]; n],
        }
    }
}

/// Work buffers of the step computation (allocated once per run).
struct Work<const G: usize> {
    band: Vec<[f64; 3]>,
    x: Vec<[f64; G]>,
    xr: Vec<[f64; 1]>,
    dq: Vec<f64>,
    trial: Vec<f64>,
}

impl<const G: usize> Work<G> {
    fn new(n: usize) -> Self {
        Self {
            band: vec![[0.0; 3]; n],
            x: vec![[0.0; G]; n],
            xr: vec![[0.0; 1]; n],
            dq: vec![0.0; n],
            trial: vec![0.0; n],
        }
    }
}

/// Solve the damped bordered-band system for the step; returns the global step and the damped
/// Schur complement (inactive globals: unit rows), the q step in `wk.dq`.
fn solve_step<const G: usize>(
    ne: &Normal<G>,
    lambda: f64,
    active: &[bool; G],
    wk: &mut Work<G>,
) -> Result<([f64; G], [[f64; G]; G]), IdentifyError> {
    let n = ne.hqq.len();
    wk.band.copy_from_slice(&ne.hqq);
    for row in wk.band.iter_mut() {
        row[0] += lambda * row[0].abs().max(1e-12);
    }
    band_cholesky(&mut wk.band)?;
    // X = A⁻¹ Hqg; xr = A⁻¹(−gq).
    for i in 0..n {
        wk.x[i] = ne.hqg[i];
        wk.xr[i][0] = -ne.gq[i];
    }
    band_solve(&wk.band, &mut wk.x);
    band_solve(&wk.band, &mut wk.xr);
    let mut s = ne.hgg;
    let mut rhs = ne.gg.map(|g| -g);
    for i in 0..n {
        let hg = &ne.hqg[i];
        let xi = &wk.x[i];
        let xr = wk.xr[i][0];
        for a in 0..G {
            if !active[a] {
                continue;
            }
            rhs[a] -= hg[a] * xr;
            for b in 0..=a {
                s[a][b] -= hg[a] * xi[b];
            }
        }
    }
    for a in 0..G {
        for b in 0..a {
            s[b][a] = s[a][b];
        }
    }
    for a in 0..G {
        s[a][a] += lambda * ne.hgg[a][a].abs().max(1e-12);
        if a >= NG && active[a] {
            // A whisker of ridge on the extra columns keeps a collinear candidate solvable; its
            // collinearity is reported separately.
            s[a][a] += 1e-9 * ne.hgg[a][a].abs().max(1e-12);
        }
    }
    for a in 0..G {
        if !active[a] {
            for b in 0..G {
                s[a][b] = 0.0;
                s[b][a] = 0.0;
            }
            s[a][a] = 1.0;
            rhs[a] = 0.0;
        }
    }
    let dg = dense_spd_solve(&s, &rhs)
        .ok_or_else(|| IdentifyError::Numerical("ml_latent: Schur complement not SPD".into()))?;
    for i in 0..n {
        let row = &wk.x[i];
        wk.dq[i] = wk.xr[i][0] - (0..G).map(|b| row[b] * dg[b]).sum::<f64>();
    }
    Ok((dg, s))
}

/// Length of the blocks over which the robust covariance sums the score [s].
pub const SCORE_BLOCK_S: f64 = 0.5;

/// The globals' gradient summed per block of [`SCORE_BLOCK_S`].
struct ScoreBlocks<const G: usize> {
    /// Samples per block.
    len: usize,
    /// Σ over the block's samples of each sample's contribution to ∂(½χ²)/∂globals.
    sums: Vec<[f64; G]>,
}

impl<const G: usize> ScoreBlocks<G> {
    fn new(n: usize, ts: f64) -> Self {
        let len = ((SCORE_BLOCK_S / ts).round() as usize).max(1);
        Self {
            len,
            sums: vec![[0.0; G]; n.div_ceil(len).max(1)],
        }
    }

    /// Add sample `k`'s contribution, the change of the gradient from `before` to `after`.
    fn add(&mut self, k: usize, after: &[f64; G], before: &[f64; G]) {
        let b = (k / self.len).min(self.sums.len() - 1);
        for (s, (a, c)) in self.sums[b].iter_mut().zip(after.iter().zip(before)) {
            *s += a - c;
        }
    }
}

/// The robust covariance C B C of the globals: C the covariance from the Fisher matrix (`cov`,
/// rows of fixed globals zero), B the long-run variance of the score estimated from its block
/// sums `blocks` with the Bartlett kernel (Newey–West) over L = ⌊4 (n_b/100)^(2/9)⌋ block lags,
/// scaled by n_b/(n_b − p) for the p estimated globals. `None` when there are no more blocks than
/// estimated globals plus one.
///
/// The Fisher covariance is right when the model and the noise levels are: the score of a block
/// then has the variance of that block's information, and B equals the Fisher matrix. When the
/// residual holds structure the model lacks (another friction law than the one fitted, an effect
/// not in the model), the residuals are larger than the noise levels and correlated over time,
/// and the blocks' scores spread by more than the Fisher matrix says: B measures that spread
/// itself. The lags carry correlation across neighbouring blocks.
pub fn robust_covariance<const G: usize>(
    cov: &nalgebra::DMatrix<f64>,
    blocks: &[[f64; G]],
    active: &[bool; G],
) -> Option<nalgebra::DMatrix<f64>> {
    let nb = blocks.len();
    let p = active.iter().filter(|a| **a).count();
    if nb <= p + 1 || cov.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mean: [f64; G] =
        std::array::from_fn(|c| blocks.iter().map(|b| b[c]).sum::<f64>() / nb as f64);
    let centred: Vec<[f64; G]> = blocks
        .iter()
        .map(|b| std::array::from_fn(|c| if active[c] { b[c] - mean[c] } else { 0.0 }))
        .collect();
    let lags = (4.0 * (nb as f64 / 100.0).powf(2.0 / 9.0)).floor() as usize;
    let mut long_run = nalgebra::DMatrix::<f64>::zeros(G, G);
    for lag in 0..=lags.min(nb - 1) {
        let weight = 1.0 - lag as f64 / (lags as f64 + 1.0);
        for t in lag..nb {
            let (a, b) = (&centred[t], &centred[t - lag]);
            for i in 0..G {
                for j in 0..G {
                    long_run[(i, j)] += if lag == 0 {
                        a[i] * b[j]
                    } else {
                        weight * (a[i] * b[j] + b[i] * a[j])
                    };
                }
            }
        }
    }
    long_run *= nb as f64 / (nb - p) as f64;
    Some(cov * long_run * cov)
}

/// Noise standard deviations of the five residual groups (gyro, a_x, a_y, pivot, knee).
///
/// The sensor groups take the RMS of the raw signal minus its zero-phase low-passed version: above
/// the cut-off (10 Hz of 500 Hz by default) the measured signals are practically pure sensor noise,
/// so this estimates the white-noise level independently of the model. The pivot row has no sensor;
/// its residual is model and preprocessing error in torque units, weighted like the knee row unless
/// `pivot_sigma_nm` fixes it. (Estimating the variances jointly by maximizing the concentrated
/// likelihood is degenerate in this errors-in-variables problem: the latent q1 can absorb the
/// pivot row exactly, and its variance estimate collapses to zero.)
pub fn noise_levels(p: &Prepared, s: &LatentSettings) -> [f64; NR] {
    let rms = |raw: &[f64], f: &dyn Fn(usize) -> f64| {
        let n = raw.len().max(1) as f64;
        (raw.iter()
            .enumerate()
            .map(|(k, x)| (x - f(k)).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    };
    let gz = rms(&p.gz, &|k| p.qd1_imu[k]);
    let ax = rms(&p.ax, &|k| p.g * p.s1_imu[k] + p.l_s * p.qdd1_imu[k]);
    let ay = rms(&p.ay, &|k| p.g * p.c1_imu[k] + p.l_s * p.qd1_imu[k].powi(2));
    let knee = rms(&p.tau2, &|k| p.tau2_f[k]);
    let floor = |v: f64, min: f64| if v.is_finite() { v.max(min) } else { min };
    let knee = floor(knee, 1e-4);
    let pivot = s.pivot_sigma_nm.filter(|v| *v > 0.0).unwrap_or(knee);
    [
        floor(gz, 1e-5),
        floor(ax, 1e-4),
        floor(ay, 1e-4),
        pivot,
        knee,
    ]
}

/// The negative log-likelihood of a torque-row sample in the stick band, relative to the
/// normalization of a Gaussian sample of the same row: `held` is the torque the friction must hold
/// there (the row's residual without the Coulomb term), `fc` the joint's Coulomb level, `sigma`
/// the row's noise.
///
/// In the band the friction is not a function of q̇ but whatever holds the joint, up to ±F_c. The
/// sample's density is taken flat over [−F_c, F_c] with the row's Gaussian fall-off beyond the
/// bounds, exp(−e²/(2σ²)) for an excess e = max(0, |h| − F_c), normalized: its integral is
/// 2F_c + √(2π)σ. Relative to a Gaussian sample's 1/(√(2π)σ) the cost is
///
/// ln(1 + 2F_c/(√(2π)σ)) + e²/(2σ²).
///
/// The second term is what the fit minimizes (the row's squared excess over the bound); the first
/// is what the band pays for spreading the density over the range, so a band that takes in samples
/// the slip law already explains to within the noise does not gain by it. For F_c → 0 the cost is
/// the Gaussian sample's h²/(2σ²). (The fit leaves out the first term's dependence on F_c: F_c is
/// fitted by the slip samples and the excess; the term enters where models are compared.)
pub fn band_sample_cost(held: f64, fc: f64, sigma: f64) -> f64 {
    let f = fc.max(0.0) / sigma;
    let e = (held.abs() / sigma - f).max(0.0);
    (2.0 * f / (2.0 * std::f64::consts::PI).sqrt()).ln_1p() + 0.5 * e * e
}

/// Run the latent-q1 ML estimator.
///
/// This is the fit at the noise levels of `s`; `identify::pivot_noise::ml_latent_at_chosen_pivot`
/// chooses the pivot row's level first (what the `ml_latent` method of `leg identify` runs).
pub fn ml_latent(p: &Prepared, s: &LatentSettings) -> Result<Estimate, IdentifyError> {
    let mut active = [true; NG];
    active[BIAS] = s.gyro_bias;
    let extra = ExtraColumns::none();
    let fit = solve::<NG>(p, s, &extra, active, None, None)?;
    Ok(fit.estimate)
}

/// Starting point and fixed values for [`ml_latent_extended`].
#[derive(Debug, Clone, PartialEq)]
pub struct LatentStart {
    /// Latent q1 on the prepared grid.
    pub q1: Vec<f64>,
    /// Globals (β1…β9, gyro bias, extra θ), any length up to [`NG_EXT`]; missing ones start at 0.
    pub globals: Vec<f64>,
}

/// Result of [`ml_latent_extended`].
#[derive(Debug, Clone, PartialEq)]
pub struct LatentFit {
    /// The β estimate (with σ, cost, iterations).
    pub estimate: Estimate,
    /// Latent q1 at the solution.
    pub q1: Vec<f64>,
    /// Globals at the solution: β1…β9, gyro bias, θ1…θm.
    pub globals: Vec<f64>,
    /// Covariance of the active globals (inverse Schur complement of the Fisher matrix), row-major
    /// `globals.len()`²; rows of fixed globals are zero.
    pub covariance: Vec<f64>,
    /// Robust (block HAC sandwich) covariance of the globals, row-major like
    /// [`covariance`](Self::covariance); see [`robust_covariance`]. Where the session has too few
    /// blocks for it, the Fisher covariance.
    pub robust_covariance: Vec<f64>,
    /// Fisher information of the globals with q1 marginalized (the Schur complement), row-major.
    pub information: Vec<f64>,
    /// Σ r² per residual group (raw units), over the interior samples.
    pub group_sse: [f64; NR],
    /// Inverse noise variances used as weights.
    pub weights: [f64; NR],
    /// Interior samples (residuals per group).
    pub samples: usize,
    /// Torque-row samples (pivot and knee) in the stick band whose friction took an inner value.
    pub stick_free: usize,
    /// Torque-row samples (pivot and knee) in the stick band.
    pub stick_samples: usize,
    /// What the stick band adds to ½ Σ w r² to make the negative log-likelihood (see
    /// [`band_sample_cost`]).
    pub stick_penalty: f64,
    /// With [`LatentSettings::marginal`], the Laplace terms of the marginal likelihood at the
    /// solution (½ ln det H_qq − Σ ln |∂w/∂q1|, module `marginal`); 0 without.
    pub marginal_terms: f64,
}

impl LatentFit {
    /// The negative log-likelihood at the solution, up to a constant common to every model of the
    /// same data: ½ Σ w r², plus the stick band's [`stick_penalty`](Self::stick_penalty) and the
    /// [`marginal_terms`](Self::marginal_terms). What models are compared by.
    pub fn cost(&self) -> f64 {
        self.estimate.cost + self.stick_penalty + self.marginal_terms
    }
}

/// The latent-q1 ML with extra linear columns and a choice of which globals to estimate.
///
/// Globals are ordered β1…β9, gyro bias, θ1…θm (m = `extra.m`). `estimate` flags each of them
/// (length 10 + m); a fixed global keeps its value from `start` (0 without one), so
/// `estimate = [false; …]` only re-fits the latent q1 — the held-out evaluation of a model.
/// `weights` overrides the noise levels of [`noise_levels`].
pub fn ml_latent_extended(
    p: &Prepared,
    s: &LatentSettings,
    extra: &ExtraColumns,
    estimate: &[bool],
    start: Option<&LatentStart>,
    weights: Option<[f64; NR]>,
) -> Result<LatentFit, IdentifyError> {
    let ng = NG + extra.m;
    if estimate.len() != ng {
        return Err(IdentifyError::Settings(format!(
            "ml_latent_extended: {} flags for {ng} globals",
            estimate.len()
        )));
    }
    /// The arguments of [`ml_latent_extended`], handed to [`solve`] at a compiled size.
    struct Call<'a> {
        p: &'a Prepared,
        s: &'a LatentSettings,
        extra: &'a ExtraColumns,
        estimate: &'a [bool],
        start: Option<&'a LatentStart>,
        weights: Option<[f64; NR]>,
    }
    impl Call<'_> {
        fn sized<const G: usize>(&self) -> Result<LatentFit, IdentifyError> {
            let mut active = [false; G];
            active[..self.estimate.len()].copy_from_slice(self.estimate);
            solve::<G>(self.p, self.s, self.extra, active, self.start, self.weights)
        }
    }
    let call = Call {
        p,
        s,
        extra,
        estimate,
        start,
        weights,
    };
    // The smallest compiled size that holds the globals: the work per sample grows with its square.
    match ng {
        0..=14 => call.sized::<14>(),
        15..=18 => call.sized::<18>(),
        19..=24 => call.sized::<24>(),
        _ => call.sized::<NG_EXT>(),
    }
}

/// The marginal likelihood's Laplace terms (module `marginal`) at the solution of `fit`, a fit of
/// `p` with the extra columns `extra`, at its own weights (what [`LatentFit::marginal_terms`]
/// holds for a fit made with [`LatentSettings::marginal`]).
pub fn laplace_terms(
    p: &Prepared,
    extra: &ExtraColumns,
    fit: &LatentFit,
) -> Result<f64, IdentifyError> {
    if fit.q1.len() != p.len()
        || fit.globals.len() > NG_EXT
        || p.len() < 3
        || extra.values.len() != extra.m * p.len()
    {
        return Err(IdentifyError::Settings(
            "laplace_terms: the fit does not match the data".into(),
        ));
    }
    let mut g = [0.0; NG_EXT];
    g[..fit.globals.len()].copy_from_slice(&fit.globals);
    let mut prob = Problem::<NG_EXT>::new(p, [true; NG_EXT], extra);
    prob.w = fit.weights;
    prob.marginal_terms(&fit.q1, &g, &mut MarginalWork::new(p.len()), None)
}

/// Residuals (gyro, a_x, a_y, pivot, knee) at every interior sample of `p` (k = 1…n−2) for a latent
/// trajectory and globals, e.g. those of a [`LatentFit`].
pub fn residuals(
    p: &Prepared,
    extra: &ExtraColumns,
    q1: &[f64],
    globals: &[f64],
) -> Result<Vec<[f64; NR]>, IdentifyError> {
    if q1.len() != p.len() || globals.len() > NG_EXT || p.len() < 3 {
        return Err(IdentifyError::Settings(
            "residuals: trajectory or globals do not match the data".into(),
        ));
    }
    let mut g = [0.0; NG_EXT];
    g[..globals.len()].copy_from_slice(globals);
    let prob = Problem::<NG_EXT>::new(p, [true; NG_EXT], extra);
    Ok((1..p.len() - 1).map(|k| prob.local(q1, &g, k).r).collect())
}

fn solve<const G: usize>(
    p: &Prepared,
    s: &LatentSettings,
    extra: &ExtraColumns,
    active: [bool; G],
    start: Option<&LatentStart>,
    weights: Option<[f64; NR]>,
) -> Result<LatentFit, IdentifyError> {
    let n = p.len();
    if n < 20 {
        return Err(IdentifyError::Settings(
            "ml_latent: session too short".into(),
        ));
    }
    if extra.m > G - NG || extra.values.len() != extra.m * n {
        return Err(IdentifyError::Settings(
            "ml_latent: extra columns do not match the data".into(),
        ));
    }
    let mut glob = [0.0; G];
    let mut q: Vec<f64> = match start {
        Some(st) => {
            if st.q1.len() != n || st.globals.len() > G {
                return Err(IdentifyError::Settings(
                    "ml_latent: start does not match the data".into(),
                ));
            }
            glob[..st.globals.len()].copy_from_slice(&st.globals);
            st.q1.clone()
        }
        None => {
            let init = wls::wls_imu(p)?;
            for i in 0..N_BETA {
                glob[i] = init.beta[i];
            }
            p.s1_imu
                .iter()
                .zip(&p.c1_imu)
                .map(|(s, c)| s.atan2(*c))
                .collect()
        }
    };
    let mut prob = Problem::<G>::new(p, active, extra);
    let sd = noise_levels(p, s);
    prob.w = weights.unwrap_or(sd.map(|v| 1.0 / (v * v).max(1e-18)));
    let mut ne = Normal::<G>::new(n);
    let mut wk = Work::<G>::new(n);
    let mut mw = s.marginal.then(|| MarginalWork::new(n));
    // The objective at (q, glob) and its normal equations: ½χ², plus the marginal likelihood's
    // Laplace terms (their gradient in β only) when they are on.
    let assemble = |q: &[f64],
                    glob: &[f64; G],
                    full: bool,
                    ne: &mut Normal<G>,
                    mw: &mut Option<MarginalWork>|
     -> Result<f64, IdentifyError> {
        let c = prob.normal(q, glob, full, ne, None);
        match mw {
            Some(mw) => Ok(c + prob.marginal_terms(q, glob, mw, Some(&mut ne.gg))?),
            None => Ok(c),
        }
    };
    let mut iterations = 0;
    let mut lambda = 1e-8;
    while iterations < s.max_iterations {
        iterations += 1;
        let mut full = s.full_newton;
        let c0 = assemble(&q, &glob, full, &mut ne, &mut mw)?;
        let mut accepted = None;
        for _ in 0..12 {
            let step = solve_step(&ne, lambda, &active, &mut wk);
            let Ok((dg, _)) = step else {
                // The full Hessian is not positive definite here: fall back to Gauss–Newton for
                // this iteration, then to damping.
                if full {
                    full = false;
                    assemble(&q, &glob, false, &mut ne, &mut mw)?;
                } else {
                    lambda = (lambda * 10.0).max(1e-6);
                }
                continue;
            };
            for i in 0..n {
                wk.trial[i] = q[i] + wk.dq[i];
            }
            let mut tg = glob;
            for (g, d) in tg.iter_mut().zip(&dg) {
                *g += d;
            }
            let mut c1 = prob.cost(&wk.trial, &tg);
            if let Some(mw) = mw.as_mut() {
                // The step follows the Laplace terms in β only (their q1 dependence is left out),
                // so the trial is judged by them at the current q1 and the trial β. A trial where
                // the band is not positive definite is rejected.
                c1 += prob
                    .marginal_terms(&q, &tg, mw, None)
                    .unwrap_or(f64::INFINITY);
            }
            if c1.is_finite() && c1 <= c0 {
                std::mem::swap(&mut q, &mut wk.trial);
                glob = tg;
                lambda = (lambda / 10.0).max(1e-12);
                accepted = Some(c1);
                break;
            }
            lambda = (lambda * 10.0).max(1e-6);
        }
        let Some(c1) = accepted else { break };
        if c0 - c1 <= s.tolerance {
            break;
        }
    }
    // Fisher information (Gauss–Newton matrix) at the solution for σ(β̂), and the score per block
    // for the robust covariance.
    let mut blocks = ScoreBlocks::<G>::new(n, p.ts);
    let final_cost = prob.normal(&q, &glob, false, &mut ne, Some(&mut blocks));
    let marginal_terms = match mw.as_mut() {
        Some(mw) => prob.marginal_terms(&q, &glob, mw, None)?,
        None => 0.0,
    };
    let schur = solve_step(&ne, 0.0, &active, &mut wk)
        .map(|(_, sc)| sc)
        .unwrap_or([[f64::NAN; G]; G]);
    let info = nalgebra::DMatrix::<f64>::from_fn(G, G, |i, j| schur[i][j]);
    let mut cov = info
        .clone()
        .try_inverse()
        .unwrap_or_else(|| nalgebra::DMatrix::<f64>::from_element(G, G, f64::NAN));
    for a in 0..G {
        if !active[a] {
            for b in 0..G {
                cov[(a, b)] = 0.0;
                cov[(b, a)] = 0.0;
            }
        }
    }
    let robust = robust_covariance(&cov, &blocks.sums, &active).unwrap_or_else(|| cov.clone());
    let beta = Beta::from_fn(|i, _| glob[i]);
    if !beta.iter().all(|v| v.is_finite()) {
        return Err(IdentifyError::Numerical("ml_latent: non-finite β".into()));
    }
    let (group_sse, _) = prob.sums(&q, &glob);
    let (stick_samples, stick_free, stick_penalty) = prob.stick_account(&q, &glob);
    let ng = NG + extra.m;
    let take = |m: &nalgebra::DMatrix<f64>| {
        let mut v = Vec::with_capacity(ng * ng);
        for i in 0..ng {
            for j in 0..ng {
                v.push(m[(i, j)]);
            }
        }
        v
    };
    Ok(LatentFit {
        estimate: Estimate {
            method: Method::MlLatent,
            beta,
            sigma: Beta::from_fn(|i, _| robust[(i, i)].max(0.0).sqrt()),
            sigma_model: Some(Beta::from_fn(|i, _| cov[(i, i)].max(0.0).sqrt())),
            sigma_law: None,
            runtime_s: 0.0,
            iterations,
            cost: final_cost,
            gyro_bias_rad_s: active[BIAS].then_some(glob[BIAS]),
            pivot_sigma_nm: None,
            consistency: Consistency::default(),
        },
        covariance: take(&cov),
        robust_covariance: take(&robust),
        information: take(&info),
        globals: glob[..ng].to_vec(),
        q1: q,
        group_sse,
        weights: prob.w,
        samples: n - 2,
        stick_free,
        stick_samples,
        stick_penalty,
        marginal_terms,
    })
}

#[cfg(test)]
mod tests {
    use super::{band_sample_cost, robust_covariance};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Share of `runs` least-squares fits of y = θ0 + θ1 sin(2π k/500) + e whose slope error is within
    /// 1.96 σ, for the Fisher σ and for the robust σ (blocks of 50 samples), with AR(1) noise of
    /// lag-one correlation `rho` and unit variance.
    fn coverage(rho: f64, runs: usize) -> (f64, f64) {
        let n = 6000;
        let x = |k: usize| [1.0, (2.0 * std::f64::consts::PI * k as f64 / 500.0).sin()];
        let mut xtx = nalgebra::Matrix2::<f64>::zeros();
        for k in 0..n {
            let v = nalgebra::Vector2::from(x(k));
            xtx += v * v.transpose();
        }
        let inv = xtx.try_inverse().unwrap();
        let cov = nalgebra::DMatrix::from_fn(2, 2, |i, j| inv[(i, j)]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let (mut fisher, mut robust) = (0, 0);
        for _ in 0..runs {
            let mut e = unit.sample(&mut rng);
            let y: Vec<f64> = (0..n)
                .map(|k| {
                    e = rho * e + (1.0 - rho * rho).sqrt() * unit.sample(&mut rng);
                    0.3 + 2.0 * x(k)[1] + e
                })
                .collect();
            let xty = (0..n).fold(nalgebra::Vector2::zeros(), |a, k| {
                a + nalgebra::Vector2::from(x(k)) * y[k]
            });
            let theta = inv * xty;
            let mut blocks = vec![[0.0; 2]; n / 50];
            for k in 0..n {
                let r = y[k] - theta[0] - theta[1] * x(k)[1];
                for c in 0..2 {
                    blocks[k / 50][c] -= x(k)[c] * r;
                }
            }
            let rc = robust_covariance(&cov, &blocks, &[true; 2]).unwrap();
            let err = (theta[1] - 2.0).abs();
            fisher += usize::from(err <= 1.96 * cov[(1, 1)].sqrt());
            robust += usize::from(err <= 1.96 * rc[(1, 1)].sqrt());
        }
        (fisher as f64 / runs as f64, robust as f64 / runs as f64)
    }

    #[test]
    fn the_robust_sigma_covers_correlated_noise_and_agrees_with_fisher_on_white_noise() {
        let (fisher, robust) = coverage(0.0, 300);
        assert!((0.9..=0.99).contains(&fisher), "white: Fisher {fisher}");
        assert!((0.9..=0.99).contains(&robust), "white: robust {robust}");
        // Correlation over ~20 samples: the Fisher σ is about 6× too small, the robust one is not.
        let (fisher, robust) = coverage(0.95, 300);
        assert!(fisher < 0.5, "AR(1): Fisher {fisher}");
        assert!(robust >= 0.88, "AR(1): robust {robust}");
    }

    #[test]
    fn too_few_blocks_for_the_estimated_globals_give_no_robust_covariance() {
        let cov = nalgebra::DMatrix::<f64>::identity(3, 3);
        assert!(robust_covariance(&cov, &[[1.0; 3]; 4], &[true; 3]).is_none());
        assert!(robust_covariance(&cov, &[[1.0; 3]; 5], &[true; 3]).is_some());
    }

    #[test]
    fn a_band_sample_costs_the_spread_of_its_density_plus_the_squared_excess() {
        let (fc, sigma) = (0.05, 0.01);
        let spread = (1.0 + 2.0 * 5.0 / (2.0 * std::f64::consts::PI).sqrt()).ln();
        // Anywhere within ±F_c: the spread alone.
        for h in [-0.05, -0.02, 0.0, 0.03, 0.05] {
            assert!(
                (band_sample_cost(h, fc, sigma) - spread).abs() < 1e-12,
                "h {h}"
            );
        }
        // Beyond: the Gaussian fall-off of the excess, on both sides.
        for h in [0.07, -0.07] {
            let e: f64 = 2.0;
            assert!((band_sample_cost(h, fc, sigma) - spread - 0.5 * e * e).abs() < 1e-9);
        }
        // No Coulomb level: a Gaussian sample.
        assert!((band_sample_cost(0.03, 0.0, sigma) - 4.5).abs() < 1e-9);
        // The density integrates to one: ∫ exp(−cost) dh·/(√(2π)σ) = 1.
        let n = 200_000;
        let (lo, hi) = (-0.2, 0.2);
        let dh = (hi - lo) / n as f64;
        let mass: f64 = (0..n)
            .map(|i| (-band_sample_cost(lo + (i as f64 + 0.5) * dh, fc, sigma)).exp())
            .sum::<f64>()
            * dh
            / ((2.0 * std::f64::consts::PI).sqrt() * sigma);
        assert!((mass - 1.0).abs() < 1e-6, "mass {mass}");
    }
}
