//! The walker experiment of thesis section 3.4: a fixed open-loop excitation, the true trajectory it
//! produces, noisy measurements of it, and the simulation error of an identified model.
//!
//! Excitation (documented in `docs/identification-methods.md`, "Table 3.3"): the swing phase starts from
//! q = (−0.15, π + 0.35, 0.1) rad — stance leg 0.15 rad behind the vertical, swing leg hanging behind
//! the hip, torso slightly forward — with q̇ = (0.8, −0.6, 0) rad/s, i.e. the stance leg vaulting
//! forward. The torque sequence u(t_k), k = 0 … N−1, is computed once, before any Monte Carlo run, by
//! a gravity-compensating PD law on the two relative joints of the true model tracking
//! q2ʳ(t) = q2ʳ(0) − 0.7 sin(π t / T) (the swing leg moving forward by 0.7 rad and back) and
//! q3ʳ(t) = q3ʳ(0) + 0.2 sin(2π·0.8 t) (a rocking torso), gains K_p = 40 N·m/rad, K_d = 8 N·m·s/rad on
//! the generalized torques ([`Excitation::default`]). The sequence is then applied open loop (held
//! over each period): every run sees the same true trajectory and differs only in its measurement
//! noise. Over T = 0.68 s the stance leg turns from −0.15 to about +0.5 rad (the walker falls
//! forward, as an open-loop walker does), the torques stay below 40 N·m.

use nalgebra::{SMatrix, Vector2, Vector3};

use crate::integrate::{ChainState, rk4_zoh};
use crate::model::PlanarChain;
use crate::model::walker::{Walker, WalkerBeta, WalkerParams};

/// Initial configuration of the excitation [rad].
pub const Q0: [f64; 3] = [-0.15, std::f64::consts::PI + 0.35, 0.1];
/// Initial velocities of the excitation [rad/s].
pub const QD0: [f64; 3] = [0.8, -0.6, 0.0];
/// RK4 sub-steps per sample period of the "true" plant and of the validation simulation.
pub const SUBSTEPS: u32 = 10;

/// A noise-free experiment: the sampled true trajectory and the inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// Sampling period T_s [s].
    pub ts: f64,
    /// True parameters β of (3.81).
    pub beta: WalkerBeta,
    /// True configuration at t_k (q1ᵃ, q2ʳ, q3ʳ).
    pub q: Vec<[f64; 3]>,
    /// True velocities at t_k.
    pub qd: Vec<[f64; 3]>,
    /// Applied motor torques u(t_k), held over [t_k, t_{k+1}) [N·m].
    pub u: Vec<[f64; 2]>,
}

/// The open-loop excitation: initial state and the PD law that shapes the torque sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excitation {
    /// Initial configuration [rad].
    pub q0: [f64; 3],
    /// Initial velocities [rad/s].
    pub qd0: [f64; 3],
    /// Amplitude of the forward swing of q2ʳ, a half sine over the experiment [rad].
    pub swing_rad: f64,
    /// Amplitude [rad] and frequency [Hz] of the wiggle added to the swing.
    pub wiggle: (f64, f64),
    /// Amplitude [rad] and frequency [Hz] of the torso's rocking about q3ʳ(0).
    pub torso: (f64, f64),
    /// Proportional and derivative gains on the generalized torques [N·m/rad, N·m·s/rad].
    pub gains: (f64, f64),
}

impl Default for Excitation {
    fn default() -> Self {
        Self {
            q0: Q0,
            qd0: QD0,
            swing_rad: 0.7,
            wiggle: (0.0, 1.5),
            torso: (0.2, 0.8),
            gains: (40.0, 8.0),
        }
    }
}

impl Excitation {
    fn reference(&self, t: f64, duration: f64) -> ([f64; 2], [f64; 2]) {
        use std::f64::consts::{PI, TAU};
        let (aw, fw) = self.wiggle;
        let (at, ft) = self.torso;
        let q2 =
            self.q0[1] - self.swing_rad * (PI * t / duration).sin() + aw * (TAU * fw * t).sin();
        let qd2 = -self.swing_rad * PI / duration * (PI * t / duration).cos()
            + aw * TAU * fw * (TAU * fw * t).cos();
        let q3 = self.q0[2] + at * (TAU * ft * t).sin();
        let qd3 = at * TAU * ft * (TAU * ft * t).cos();
        ([q2, q3], [qd2, qd3])
    }
}

/// Motor torques u realizing generalized torques (τ2, τ3) on the relative joints: B u = (0, τ2, τ3)
/// with B of (3.81), i.e. τ2 = −u2 and τ3 = u1 + u2.
fn motor_torques(tau2: f64, tau3: f64) -> [f64; 2] {
    let u2 = -tau2;
    [tau3 - u2, u2]
}

/// Forward dynamics of the walker (no friction); `None` when D is not positive definite.
pub fn accel(
    beta: &WalkerBeta,
    q: &Vector3<f64>,
    qd: &Vector3<f64>,
    u: &[f64; 2],
) -> Option<Vector3<f64>> {
    Walker.forward_dynamics(beta, q, qd, &Vector2::new(u[0], u[1]))
}

impl Experiment {
    /// The default excitation on the thesis walker (3.80): `n` samples of period `ts`.
    pub fn thesis(ts: f64, n: usize) -> Self {
        Self::new(ts, n, &Excitation::default())
    }

    /// `excitation` on the thesis walker (3.80): `n` samples of period `ts`.
    pub fn new(ts: f64, n: usize, excitation: &Excitation) -> Self {
        let beta = WalkerParams::thesis().beta();
        let duration = ts * (n.max(2) - 1) as f64;
        let (kp, kd) = excitation.gains;
        let mut x = ChainState {
            q: Vector3::from(excitation.q0),
            qd: Vector3::from(excitation.qd0),
        };
        let (mut q, mut qd, mut u) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..n {
            let t = k as f64 * ts;
            let (r, rd) = excitation.reference(t, duration);
            let g = Walker.gravity(&beta, &x.q);
            let tau2 = g[1] + kp * (r[0] - x.q[1]) + kd * (rd[0] - x.qd[1]);
            let tau3 = g[2] + kp * (r[1] - x.q[2]) + kd * (rd[1] - x.qd[2]);
            let uk = motor_torques(tau2, tau3);
            q.push([x.q[0], x.q[1], x.q[2]]);
            qd.push([x.qd[0], x.qd[1], x.qd[2]]);
            u.push(uk);
            x = rk4_zoh(&x, ts, SUBSTEPS, |a, b| {
                accel(&beta, a, b, &uk).unwrap_or_else(|| Vector3::repeat(f64::NAN))
            });
        }
        Self { ts, beta, q, qd, u }
    }

    /// Number of samples N.
    pub fn len(&self) -> usize {
        self.q.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }

    /// Simulate `beta` open loop from the true initial state with the true inputs; `None` when the
    /// model fails (D not positive definite, non-finite or exploding state).
    pub fn simulate(&self, beta: &WalkerBeta) -> Option<Vec<[f64; 3]>> {
        let mut x = ChainState {
            q: Vector3::from(self.q[0]),
            qd: Vector3::from(self.qd[0]),
        };
        let mut out = Vec::with_capacity(self.len());
        for uk in &self.u {
            out.push([x.q[0], x.q[1], x.q[2]]);
            let mut ok = true;
            x = rk4_zoh(&x, self.ts, SUBSTEPS, |a, b| {
                accel(beta, a, b, uk).unwrap_or_else(|| {
                    ok = false;
                    Vector3::repeat(f64::NAN)
                })
            });
            if !ok || !x.is_finite() || x.qd.amax() > 1e3 {
                return None;
            }
        }
        Some(out)
    }

    /// Summed squared simulation error Σ_k Σ_j (q_sim,j(t_k) − q_j(t_k))² [rad²] of `beta`, or `None`
    /// when the simulation fails.
    pub fn simulation_sse(&self, beta: &WalkerBeta) -> Option<f64> {
        let sim = self.simulate(beta)?;
        let sse: f64 = sim
            .iter()
            .zip(&self.q)
            .map(|(a, b)| (0..3).map(|j| (a[j] - b[j]).powi(2)).sum::<f64>())
            .sum();
        sse.is_finite().then_some(sse)
    }
}

/// The input matrix B of (3.81).
pub fn input_matrix() -> SMatrix<f64, 3, 2> {
    Walker.input_matrix()
}
