//! Validation by simulation (thesis Table 3.5): the identified model runs open-loop with the measured
//! knee torque and is compared with the Hall benchmark.
//!
//! A double pendulum with an unactuated pivot is chaotic, so long open-loop runs diverge whatever the
//! parameters. The simulation is therefore windowed: every `window_s` seconds the state is reset to
//! the Hall benchmark state (q from the filtered Hall angles, q̇ from their central differences) and
//! the model is integrated (RK4, zero-order-hold torque) to the end of the window. `window_s = ∞`
//! gives a single open-loop run from the first sample. Coulomb friction is simulated as
//! F_c·tanh(q̇/v_s) (the bench's regularization) to keep the integration non-stiff.

use nalgebra::Vector2;
use serde::Serialize;

use super::prepare::Prepared;
use super::regressor::{dot, rows_with_knee_coulomb};
use super::wls::narrow_knee_coulomb_column;
use crate::integrate::{ChainState, rk4_zoh};
use crate::model::PlanarChain;
use crate::model::leg::{Beta, Leg};

/// Settings of the validation.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidateSettings {
    /// Re-initialization period W [s] (`f64::INFINITY` = one open-loop run).
    pub window_s: f64,
    /// Coulomb smoothing velocity v_s [rad/s].
    pub coulomb_smoothing_rad_s: f64,
    /// RK4 sub-steps per sample.
    pub substeps: u32,
}

impl Default for ValidateSettings {
    fn default() -> Self {
        Self {
            window_s: 1.0,
            coulomb_smoothing_rad_s: 0.01,
            substeps: 2,
        }
    }
}

/// Scores of one simulated channel.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct ChannelScore {
    /// Σ e² over the validation samples (at the validation sampling rate).
    pub sse: f64,
    /// RMS error / standard deviation of the reference.
    pub nrmse: f64,
    /// Fit % = 100 (1 − ‖e‖ / ‖ref − mean(ref)‖).
    pub fit_percent: f64,
}

impl ChannelScore {
    fn new(sim: &[f64], reference: &[f64]) -> Self {
        let n = reference.len().max(1) as f64;
        let mean = reference.iter().sum::<f64>() / n;
        let sse: f64 = sim
            .iter()
            .zip(reference)
            .map(|(s, r)| (s - r).powi(2))
            .sum();
        let var: f64 = reference.iter().map(|r| (r - mean).powi(2)).sum();
        let nrmse = (sse / var.max(f64::MIN_POSITIVE)).sqrt();
        Self {
            sse,
            nrmse,
            fit_percent: 100.0 * (1.0 - nrmse),
        }
    }
}

/// Validation result of one parameter set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Validation {
    /// Window W used [s] (∞ serialized as null).
    pub window_s: Option<f64>,
    /// Number of windows simulated.
    pub windows: usize,
    /// Windows whose simulation diverged (non-finite state or singular D); their samples are excluded.
    pub failed_windows: usize,
    /// q1 vs Hall q1.
    pub q1: ChannelScore,
    /// q2 vs Hall q2.
    pub q2: ChannelScore,
    /// q̇1 vs Hall q̇1.
    pub qd1: ChannelScore,
    /// q̇2 vs Hall q̇2.
    pub qd2: ChannelScore,
    /// RMS of the predicted pivot torque Z_pivot β on Hall kinematics (should be 0) [N·m].
    pub tau1_rms_nm: f64,
    /// RMS of predicted − measured (filtered) knee torque [N·m].
    pub tau2_rms_error_nm: f64,
    /// Fit % of the predicted knee torque.
    pub tau2_fit_percent: f64,
    /// Simulated trajectories (q1, q2, q̇1, q̇2) per sample; NaN where a window failed.
    #[serde(skip)]
    pub simulated: Vec<[f64; 4]>,
}

/// Model terms beyond (3.86)–(3.90) for the validation simulation (the discrepancy workflow's
/// fitted effects).
#[derive(Clone, Copy, Default)]
pub struct SimExtras<'a> {
    /// Extra knee torque as a function of the state (q2, q̇2), added to the applied torque [N·m].
    pub knee_torque: Option<&'a dyn Fn(f64, f64) -> f64>,
    /// Inertia added to D22 (reflected rotor inertia) [kg·m²].
    pub knee_inertia: f64,
}

/// Simulate `beta` on the validation data `p` and score it against the Hall benchmark.
pub fn validate(beta: &Beta, p: &Prepared, s: &ValidateSettings) -> Validation {
    validate_with(beta, p, s, SimExtras::default())
}

/// [`validate`] with extra model terms.
pub fn validate_with(
    beta: &Beta,
    p: &Prepared,
    s: &ValidateSettings,
    extras: SimExtras<'_>,
) -> Validation {
    let n = p.len();
    let leg = Leg::new(p.g);
    let win = if s.window_s.is_finite() && s.window_s > 0.0 {
        ((s.window_s / p.ts).round() as usize).max(1)
    } else {
        n.max(1)
    };
    let vs = s.coulomb_smoothing_rad_s.max(1e-9);
    let accel = |q: &Vector2<f64>, qd: &Vector2<f64>, u: f64| {
        sim_accel_with(&leg, beta, vs, q, qd, u, extras)
    };
    let mut sim = vec![[f64::NAN; 4]; n];
    let (mut windows, mut failed) = (0, 0);
    let mut start = 0;
    while start < n {
        windows += 1;
        let end = (start + win).min(n);
        let mut x = ChainState {
            q: Vector2::new(p.q1_hall[start], p.q2_hall[start]),
            qd: Vector2::new(p.qd1_hall[start], p.qd2_hall[start]),
        };
        let mut ok = true;
        let mut buf = Vec::with_capacity(end - start);
        for k in start..end {
            buf.push([x.q[0], x.q[1], x.qd[0], x.qd[1]]);
            let u = p.tau2[k];
            x = rk4_zoh(&x, p.ts, s.substeps, |q, qd| accel(q, qd, u));
            if !x.is_finite() || x.qd.amax() > 1e3 {
                ok = false;
                break;
            }
        }
        if ok {
            sim[start..end].copy_from_slice(&buf);
        } else {
            failed += 1;
        }
        start = end;
    }
    let idx: Vec<usize> = (0..n).filter(|&k| sim[k][0].is_finite()).collect();
    let pick = |f: &dyn Fn(usize) -> f64| idx.iter().map(|&k| f(k)).collect::<Vec<_>>();
    let score = |c: usize, r: &[f64]| ChannelScore::new(&pick(&|k| sim[k][c]), &pick(&|k| r[k]));
    let (t1_pred, t2_pred) = predicted_torques(beta, p);
    let t1: f64 = t1_pred.iter().map(|a| a * a).sum();
    let t2e: f64 = t2_pred
        .iter()
        .zip(&p.tau2_f)
        .map(|(b, m)| (b - m).powi(2))
        .sum();
    let nn = n.max(1) as f64;
    Validation {
        window_s: s.window_s.is_finite().then_some(s.window_s),
        windows,
        failed_windows: failed,
        q1: score(0, &p.q1_hall),
        q2: score(1, &p.q2_hall),
        qd1: score(2, &p.qd1_hall),
        qd2: score(3, &p.qd2_hall),
        tau1_rms_nm: (t1 / nn).sqrt(),
        tau2_rms_error_nm: (t2e / nn).sqrt(),
        tau2_fit_percent: ChannelScore::new(&t2_pred, &p.tau2_f).fit_percent,
        simulated: sim,
    }
}

/// [`sim_accel`] with extra model terms (extra knee torque, added knee inertia).
fn sim_accel_with(
    leg: &Leg,
    beta: &Beta,
    vs: f64,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
    u: f64,
    extras: SimExtras<'_>,
) -> Vector2<f64> {
    let fr = Vector2::new(
        beta[5] * qd[0] + beta[7] * (qd[0] / vs).tanh(),
        beta[6] * qd[1] + beta[8] * (qd[1] / vs).tanh(),
    );
    let extra = extras.knee_torque.map_or(0.0, |f| f(q[1], qd[1]));
    let tau = Vector2::new(0.0, u + extra) - fr;
    let rhs = tau - leg.coriolis(beta, q, qd) - leg.gravity(beta, q);
    let mut d = leg.mass_matrix(beta, q);
    d[(1, 1)] += extras.knee_inertia;
    d.cholesky()
        .map(|c| c.solve(&rhs))
        .unwrap_or_else(|| Vector2::repeat(f64::NAN))
}

/// Accelerations of the validation model: the leg under the knee torque `u` with viscous friction and
/// Coulomb friction smoothed as F_c·tanh(q̇/v_s); NaN where D is not positive definite.
fn sim_accel(
    leg: &Leg,
    beta: &Beta,
    vs: f64,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
    u: f64,
) -> Vector2<f64> {
    sim_accel_with(leg, beta, vs, q, qd, u, SimExtras::default())
}

/// Torques `beta` predicts on the Hall kinematics of `p` (inverse dynamics Z β): the pivot row
/// (ideally 0, the pivot is unactuated) and the knee row (compare with `p.tau2_f`) [N·m].
pub fn predicted_torques(beta: &Beta, p: &Prepared) -> (Vec<f64>, Vec<f64>) {
    let bt: [f64; 9] = std::array::from_fn(|i| beta[i]);
    // The knee's Coulomb column filtered like the torque it is compared with, as WLS-Hall fits it.
    let ck2 = narrow_knee_coulomb_column(p);
    (0..p.len())
        .map(|k| {
            let (z1, z2) = rows_with_knee_coulomb(&p.hall_sample(k), p.g, p.coulomb_vs, ck2[k]);
            (dot(&z1, &bt), dot(&z2, &bt))
        })
        .unzip()
}

/// Per-sample signals of one validated parameter set, for plots (`leg identify --report`).
#[derive(Debug, Clone, PartialEq)]
pub struct Traces {
    /// Time of the validation samples [s].
    pub t: Vec<f64>,
    /// Simulated q1 (windowed open loop; NaN in diverged windows) [rad].
    pub q1_sim: Vec<f64>,
    /// Simulated q2 [rad].
    pub q2_sim: Vec<f64>,
    /// Predicted pivot torque on the Hall kinematics (ideal: 0) [N·m].
    pub tau1_pred: Vec<f64>,
    /// Predicted knee torque on the Hall kinematics [N·m].
    pub tau2_pred: Vec<f64>,
    /// Accelerometer x_s the IMU model predicts on the simulated trajectory, l_s q̈1 + g sin q1 [m/s²].
    pub ax_pred: Vec<f64>,
    /// Accelerometer y_s predicted on the simulated trajectory, l_s q̇1² + g cos q1 [m/s²].
    pub ay_pred: Vec<f64>,
    /// Gyroscope z_s predicted on the simulated trajectory, q̇1 + gyro bias [rad/s].
    pub gz_pred: Vec<f64>,
}

/// The signals behind a [`Validation`] of `beta` on `p` (as returned by [`validate`] with the same
/// settings `s`): simulated angles, predicted torques, and the IMU readings the measurement model
/// predicts on the simulated trajectory (q̈1 from the model's forward dynamics at each simulated
/// state, `gyro_bias` added to the gyroscope).
pub fn traces(
    beta: &Beta,
    p: &Prepared,
    s: &ValidateSettings,
    v: &Validation,
    gyro_bias: f64,
) -> Traces {
    let leg = Leg::new(p.g);
    let vs = s.coulomb_smoothing_rad_s.max(1e-9);
    let (tau1_pred, tau2_pred) = predicted_torques(beta, p);
    let n = p.len().min(v.simulated.len());
    let mut out = Traces {
        t: p.t[..n].to_vec(),
        q1_sim: Vec::with_capacity(n),
        q2_sim: Vec::with_capacity(n),
        tau1_pred: tau1_pred[..n].to_vec(),
        tau2_pred: tau2_pred[..n].to_vec(),
        ax_pred: Vec::with_capacity(n),
        ay_pred: Vec::with_capacity(n),
        gz_pred: Vec::with_capacity(n),
    };
    for (k, x) in v.simulated[..n].iter().enumerate() {
        let (q, qd) = (Vector2::new(x[0], x[1]), Vector2::new(x[2], x[3]));
        let qdd1 = if x[0].is_finite() {
            sim_accel(&leg, beta, vs, &q, &qd, p.tau2[k])[0]
        } else {
            f64::NAN
        };
        out.q1_sim.push(x[0]);
        out.q2_sim.push(x[1]);
        out.ax_pred.push(p.l_s * qdd1 + p.g * x[0].sin());
        out.ay_pred.push(p.l_s * x[2] * x[2] + p.g * x[0].cos());
        out.gz_pred.push(x[2] + gyro_bias);
    }
    out
}
