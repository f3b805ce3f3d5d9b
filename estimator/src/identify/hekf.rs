//! Hybrid extended Kalman filter for joint state and parameter estimation (thesis 2.5.3), one of the
//! thesis's comparison methods.
//!
//! The state is augmented with the parameters, x̄ = (q1, q2, q̇1, q̇2, β1…β9) (2.66). Between samples
//! the state follows the continuous model (2.67) — q̈ = D⁻¹(B u − C q̇ − G − F) with the measured knee
//! torque held over the period, β constant — integrated by RK4; the covariance follows
//! Ṗ = A P + P Aᵀ + L Σ_Q Lᵀ (2.69) with A = ∂f̄/∂x̄ frozen over the period, solved as
//! P ← Φ P Φᵀ + L Σ_Q Lᵀ T_s with Φ = 1 + A T_s + (A T_s)²/2. At every sample the measurement update
//! (2.70)–(2.72) uses the Joseph form.
//!
//! Measurements: the (filtered) optical q2 and the raw IMU: a_x = l_s q̈1 + g sin q1,
//! a_y = l_s q̇1² + g cos q1, g_z = q̇1 (`docs/conventions.md`), with q̈1 from the model, so the
//! accelerometer carries information on β directly. Their noise variances are estimated from the
//! data (variance of raw − low-passed signal, with a floor); the encoder gets a fixed small variance. Process
//! noise: generalized-torque disturbances on both joints (the knee's includes the torque-measurement
//! noise, since the measured torque is the filter's input) and an optional random walk on β.
//! Jacobians are central finite differences of the model. σ(β̂) is the square root of the diagonal
//! of the parameter block of the final covariance.
//!
//! Coulomb friction is F_c tanh(q̇/v_s) (the model's shape when v_s > 0, else the
//! `coulomb_smoothing_rad_s` setting): sign() would make A undefined at velocity reversals.

use nalgebra::{SMatrix, SVector, Vector2};

use super::consistency::Consistency;
use super::error::IdentifyError;
use super::estimate::Estimate;
use super::method::Method;
use super::prepare::Prepared;
use super::regressor::coulomb;
use super::{rls, wls};
use crate::integrate::{ChainState, rk4_zoh};
use crate::model::PlanarChain;
use crate::model::leg::{Beta, Leg, N_BETA};

/// Dimension of the augmented state.
const NX: usize = 4 + N_BETA;
/// Number of measurements per sample (q2, a_x, a_y, g_z).
const NY: usize = 4;

type Mx = SMatrix<f64, NX, NX>;
type Vx = SVector<f64, NX>;

/// Settings of the HEKF.
#[derive(Debug, Clone, PartialEq)]
pub struct HekfSettings {
    /// Initial β; `None` starts from the WLS-IMU estimate.
    pub initial_beta: Option<Beta>,
    /// Initial standard deviation of β relative to |β0| (P_ββ(0) = diag((r |β0,i| + floor)²)).
    /// The filter is fragile, as the thesis observes: with 0.5 it diverged (D(β̂) indefinite or the
    /// state exploding) within the first 2.5 s on four of four noisy 30 s sessions of the default
    /// rig; with 0.2 it ran on all four.
    pub initial_beta_rel_std: f64,
    /// Absolute floor of the initial β standard deviation [β units].
    pub initial_beta_std_floor: f64,
    /// Standard deviation of the generalized-torque disturbance on each joint (beyond the measured
    /// torque's noise) [N·m].
    pub torque_disturbance_nm: f64,
    /// Random walk of β relative to |β0| [1/√s] (0 = constant parameters).
    pub beta_random_walk_rel: f64,
    /// Standard deviation of the (filtered) optical knee angle [rad].
    pub q2_std_rad: f64,
    /// Lower bound of the accelerometer noise standard deviation [m/s²]: the data-driven estimate is
    /// ~0 on ideal sensors, which would make the filter trust the model's q̈ blindly.
    pub accel_std_floor: f64,
    /// Lower bound of the gyroscope noise standard deviation [rad/s].
    pub gyro_std_floor: f64,
    /// Coulomb smoothing v_s used when the model's own shape is sign() [rad/s].
    pub coulomb_smoothing_rad_s: f64,
    /// RK4 sub-steps per sample for the state prediction.
    pub substeps: u32,
}

impl Default for HekfSettings {
    fn default() -> Self {
        Self {
            initial_beta: None,
            initial_beta_rel_std: 0.2,
            initial_beta_std_floor: 1e-3,
            torque_disturbance_nm: 0.01,
            beta_random_walk_rel: 0.0,
            q2_std_rad: 1e-4,
            accel_std_floor: 0.01,
            gyro_std_floor: 1e-3,
            coulomb_smoothing_rad_s: 0.01,
            substeps: 1,
        }
    }
}

/// The leg's augmented model.
struct Model {
    leg: Leg,
    vs: f64,
    l_s: f64,
}

impl Model {
    /// q̈ for state `x` and knee torque `u`; `None` when D(β) is not positive definite.
    fn accel(&self, x: &Vx, u: f64) -> Option<Vector2<f64>> {
        let beta = Beta::from_fn(|i, _| x[4 + i]);
        let q = Vector2::new(x[0], x[1]);
        let qd = Vector2::new(x[2], x[3]);
        self.accel_parts(&beta, &q, &qd, u)
    }

    fn accel_parts(
        &self,
        beta: &Beta,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        u: f64,
    ) -> Option<Vector2<f64>> {
        let fr = Vector2::new(
            beta[5] * qd[0] + beta[7] * coulomb(qd[0], self.vs),
            beta[6] * qd[1] + beta[8] * coulomb(qd[1], self.vs),
        );
        self.leg
            .acceleration(beta, q, qd, &(Vector2::new(0.0, u) - fr))
    }

    /// ∂q̈/∂x̄ by central differences (2 × NX).
    fn accel_jacobian(&self, x: &Vx, u: f64) -> Option<SMatrix<f64, 2, NX>> {
        let mut j = SMatrix::<f64, 2, NX>::zeros();
        for i in 0..NX {
            let h = 1e-6 * (1.0 + x[i].abs());
            let mut xp = *x;
            let mut xm = *x;
            xp[i] += h;
            xm[i] -= h;
            let d = (self.accel(&xp, u)? - self.accel(&xm, u)?) / (2.0 * h);
            j.set_column(i, &d);
        }
        Some(j)
    }

    /// Predicted measurements (q2, a_x, a_y, g_z).
    fn measure(&self, x: &Vx, qdd1: f64) -> SVector<f64, NY> {
        let g = self.leg.g;
        SVector::<f64, NY>::new(
            x[1],
            self.l_s * qdd1 + g * x[0].sin(),
            self.l_s * x[2] * x[2] + g * x[0].cos(),
            x[2],
        )
    }
}

fn variance_of_difference(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().max(1) as f64;
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n
}

/// Run the HEKF over the prepared session.
pub fn hekf(p: &Prepared, s: &HekfSettings) -> Result<Estimate, IdentifyError> {
    let n = p.len();
    if n < 2 {
        return Err(IdentifyError::Settings("hekf: session too short".into()));
    }
    let vs = if p.coulomb_vs > 0.0 {
        p.coulomb_vs
    } else {
        s.coulomb_smoothing_rad_s.max(1e-6)
    };
    let model = Model {
        leg: Leg::new(p.g),
        vs,
        l_s: p.l_s,
    };
    let beta0 = match s.initial_beta {
        Some(b) => b,
        None => wls::wls_imu(p)?.beta,
    };
    // Measurement noise from the data: raw minus the low-passed signal the preprocessing formed.
    let ax_f: Vec<f64> = (0..n)
        .map(|k| p.g * p.s1_imu[k] + p.l_s * p.qdd1_imu[k])
        .collect();
    let ay_f: Vec<f64> = (0..n)
        .map(|k| p.g * p.c1_imu[k] + p.l_s * p.qd1_imu[k] * p.qd1_imu[k])
        .collect();
    let (fa, fg) = (s.accel_std_floor.powi(2), s.gyro_std_floor.powi(2));
    let r_diag = SVector::<f64, NY>::new(
        s.q2_std_rad.powi(2).max(1e-12),
        variance_of_difference(&p.ax, &ax_f).max(fa),
        variance_of_difference(&p.ay, &ay_f).max(fa),
        variance_of_difference(&p.gz, &p.qd1_imu).max(fg),
    );
    let r = SMatrix::<f64, NY, NY>::from_diagonal(&r_diag);
    let var_u = rls::torque_noise_variance(p);
    let q_tau = SMatrix::<f64, 2, 2>::from_diagonal(&Vector2::new(
        s.torque_disturbance_nm.powi(2),
        s.torque_disturbance_nm.powi(2) + var_u,
    ));
    let q_beta = Vx::from_fn(|i, _| {
        if i < 4 {
            0.0
        } else {
            (s.beta_random_walk_rel * beta0[i - 4].abs()).powi(2)
        }
    });

    // Initial state from the IMU and the encoder; velocities from the filtered signals.
    let mut x = Vx::zeros();
    x[0] = p.s1_imu[0].atan2(p.c1_imu[0]);
    x[1] = p.q2[0];
    x[2] = p.qd1_imu[0];
    x[3] = p.qd2[0];
    for i in 0..N_BETA {
        x[4 + i] = beta0[i];
    }
    let mut cov = Mx::zeros();
    let q1_var = (r_diag[1].max(r_diag[2]) / (p.g * p.g)).max(1e-8);
    cov[(0, 0)] = q1_var;
    cov[(1, 1)] = r_diag[0];
    cov[(2, 2)] = r_diag[3];
    cov[(3, 3)] = 1e-4;
    for i in 0..N_BETA {
        cov[(4 + i, 4 + i)] =
            (s.initial_beta_rel_std * beta0[i].abs() + s.initial_beta_std_floor).powi(2);
    }

    let eye = Mx::identity();
    let ts = p.ts;
    let diverged = |k: usize, what: &str| {
        IdentifyError::Numerical(format!("hekf: filter diverged at sample {k} ({what})"))
    };
    let mut cost = 0.0;
    for k in 0..n {
        let u = p.tau2[k];
        // Measurement update at t_k.
        let qdd = model.accel(&x, u).ok_or_else(|| diverged(k, "D not PD"))?;
        let ja = model
            .accel_jacobian(&x, u)
            .ok_or_else(|| diverged(k, "D not PD"))?;
        let mut h = SMatrix::<f64, NY, NX>::zeros();
        h[(0, 1)] = 1.0;
        for j in 0..NX {
            h[(1, j)] = model.l_s * ja[(0, j)];
        }
        h[(1, 0)] += p.g * x[0].cos();
        h[(2, 0)] = -p.g * x[0].sin();
        h[(2, 2)] = 2.0 * model.l_s * x[2];
        h[(3, 2)] = 1.0;
        let y = SVector::<f64, NY>::new(p.q2[k], p.ax[k], p.ay[k], p.gz[k]);
        let innov = y - model.measure(&x, qdd[0]);
        let ph = cov * h.transpose();
        let sm = h * ph + r;
        let s_inv = sm
            .try_inverse()
            .ok_or_else(|| diverged(k, "singular innovation covariance"))?;
        cost += 0.5 * (innov.transpose() * s_inv * innov)[(0, 0)];
        let gain = ph * s_inv;
        x += gain * innov;
        let ikh = eye - gain * h;
        cov = ikh * cov * ikh.transpose() + gain * r * gain.transpose();
        if k + 1 == n {
            break;
        }
        // Time update to t_{k+1}.
        let ja = model
            .accel_jacobian(&x, u)
            .ok_or_else(|| diverged(k, "D not PD"))?;
        let mut a = Mx::zeros();
        a[(0, 2)] = 1.0;
        a[(1, 3)] = 1.0;
        for j in 0..NX {
            a[(2, j)] = ja[(0, j)];
            a[(3, j)] = ja[(1, j)];
        }
        let beta = Beta::from_fn(|i, _| x[4 + i]);
        let d_inv = model
            .leg
            .mass_matrix(&beta, &Vector2::new(x[0], x[1]))
            .try_inverse()
            .ok_or_else(|| diverged(k, "singular D"))?;
        let mut l = SMatrix::<f64, NX, 2>::zeros();
        for i in 0..2 {
            for j in 0..2 {
                l[(2 + i, j)] = d_inv[(i, j)];
            }
        }
        let at = a * ts;
        let phi = eye + at + at * at * 0.5;
        let qd = (l * q_tau * l.transpose() + Mx::from_diagonal(&q_beta)) * ts;
        cov = phi * cov * phi.transpose() + qd;
        cov = (cov + cov.transpose()) * 0.5;
        let st = ChainState {
            q: Vector2::new(x[0], x[1]),
            qd: Vector2::new(x[2], x[3]),
        };
        let mut ok = true;
        let next = rk4_zoh(&st, ts, s.substeps, |q, qd| {
            model.accel_parts(&beta, q, qd, u).unwrap_or_else(|| {
                ok = false;
                Vector2::repeat(f64::NAN)
            })
        });
        if !ok || !next.is_finite() || next.qd.amax() > 1e3 {
            return Err(diverged(k, "state integration"));
        }
        x[0] = next.q[0];
        x[1] = next.q[1];
        x[2] = next.qd[0];
        x[3] = next.qd[1];
        if !x.iter().chain(cov.iter()).all(|v| v.is_finite()) {
            return Err(diverged(k, "non-finite state"));
        }
    }
    let beta = Beta::from_fn(|i, _| x[4 + i]);
    let sigma = Beta::from_fn(|i, _| cov[(4 + i, 4 + i)].max(0.0).sqrt());
    Ok(Estimate {
        method: Method::Hekf,
        beta,
        sigma,
        sigma_model: None,
        sigma_law: None,
        runtime_s: 0.0,
        iterations: 1,
        cost,
        gyro_bias_rad_s: None,
        pivot_sigma_nm: None,
        consistency: Consistency::default(),
    })
}
