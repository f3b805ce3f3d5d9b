//! The process and measurement model shared by the UKF and the EKF.
//!
//! Chain state `[q1, q2, q̇1, q̇2]`; the filters may append a gyro bias b_g (state index 4). The forward
//! dynamics are those of [`Leg`] in β form, q̈ = D⁻¹(B u − C q̇ − G − F), with the Coulomb term of
//! (3.89) smoothed to F_c·tanh(q̇/v_s) so that the EKF has a Jacobian (v_s = 0 keeps sign()). The
//! measurement vector is `[q2_opt, a_x, a_y, ω_z]` (the accelerometer and gyroscope of
//! [`crate::sensors::imu_kinematics`]).

use nalgebra::{Matrix2, SMatrix, Vector2, Vector4};

use crate::integrate::{ChainState, rk4_zoh};
use crate::model::PlanarChain;
use crate::model::leg::{Beta, Leg};

use super::params::FilterParams;

/// Number of measurement channels: optical q2, accelerometer x_s and y_s, gyroscope z_s.
pub const N_MEAS: usize = 4;

/// Index of each measurement channel in the measurement vector.
pub mod channel {
    /// Optical encoder q2 [rad].
    pub const Q2: usize = 0;
    /// Accelerometer x_s [m/s²].
    pub const AX: usize = 1;
    /// Accelerometer y_s [m/s²].
    pub const AY: usize = 2;
    /// Gyroscope z_s [rad/s].
    pub const GZ: usize = 3;
}

/// The filters' model of the leg: β, geometry, sample period and friction shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterModel {
    /// The leg (gravity).
    pub leg: Leg,
    /// β1…β9 the filter believes.
    pub beta: Beta,
    /// IMU distance from the pivot l_s [m].
    pub l_s: f64,
    /// Sample period [s].
    pub dt: f64,
    /// Coulomb smoothing velocity v_s [rad/s] (0 = sign()).
    pub coulomb_smoothing_rad_s: f64,
    /// RK4 sub-steps per sample period in the prediction.
    pub substeps: u32,
}

impl FilterModel {
    /// The model of `params` with Coulomb smoothing `v_s` and `substeps` RK4 steps per period.
    pub fn new(params: &FilterParams, v_s: f64, substeps: u32) -> Self {
        Self {
            leg: Leg::new(params.g),
            beta: params.beta,
            l_s: params.l_s,
            dt: params.dt,
            coulomb_smoothing_rad_s: v_s.max(0.0),
            substeps: substeps.max(1),
        }
    }

    /// Coulomb shape s(v) ∈ [−1, 1] and its derivative ds/dv.
    fn coulomb(&self, v: f64) -> (f64, f64) {
        let vs = self.coulomb_smoothing_rad_s;
        if vs > 0.0 {
            let t = (v / vs).tanh();
            (t, (1.0 - t * t) / vs)
        } else {
            (crate::model::sign(v), 0.0)
        }
    }

    /// Friction torques with the smoothed Coulomb term.
    pub fn friction(&self, qd: &Vector2<f64>) -> Vector2<f64> {
        let b = &self.beta;
        Vector2::new(
            b[5] * qd[0] + b[7] * self.coulomb(qd[0]).0,
            b[6] * qd[1] + b[8] * self.coulomb(qd[1]).0,
        )
    }

    /// Right-hand side B u − C q̇ − G − F.
    fn rhs(&self, q: &Vector2<f64>, qd: &Vector2<f64>, u: f64) -> Vector2<f64> {
        Vector2::new(0.0, u)
            - self.leg.coriolis(&self.beta, q, qd)
            - self.leg.gravity(&self.beta, q)
            - self.friction(qd)
    }

    /// Inverse of the inertia matrix D(q), or `None` if D is not positive definite.
    pub fn mass_matrix_inverse(&self, q: &Vector2<f64>) -> Option<Matrix2<f64>> {
        inverse_pd2(&self.leg.mass_matrix(&self.beta, q))
    }

    /// Accelerations q̈ under knee torque `u`; NaN when D(q) is not positive definite.
    pub fn accel(&self, q: &Vector2<f64>, qd: &Vector2<f64>, u: f64) -> Vector2<f64> {
        match self.mass_matrix_inverse(q) {
            Some(di) => di * self.rhs(q, qd, u),
            None => Vector2::repeat(f64::NAN),
        }
    }

    /// Accelerations and their Jacobian ∂q̈/∂[q1, q2, q̇1, q̇2].
    pub fn accel_jacobian(
        &self,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        u: f64,
    ) -> (Vector2<f64>, SMatrix<f64, 2, 4>) {
        let Some(di) = self.mass_matrix_inverse(q) else {
            return (
                Vector2::repeat(f64::NAN),
                SMatrix::<f64, 2, 4>::repeat(f64::NAN),
            );
        };
        let qdd = di * self.rhs(q, qd, u);
        let b = &self.beta;
        let g = self.leg.g;
        let (s2, c2) = q[1].sin_cos();
        let c1 = q[0].cos();
        let c12 = (q[0] + q[1]).cos();
        let (qd1, qd2) = (qd[0], qd[1]);
        // ∂q̈/∂z = D⁻¹ (∂r/∂z − (∂D/∂z) q̈) with r the right-hand side.
        let dr_q1 = -Vector2::new(g * (b[3] * c1 + b[4] * c12), g * b[4] * c12);
        let dd_q2 = Matrix2::new(-2.0 * b[2] * s2, -b[2] * s2, -b[2] * s2, 0.0);
        let dr_q2 = -Vector2::new(
            -b[2] * c2 * (2.0 * qd1 * qd2 + qd2 * qd2),
            b[2] * c2 * qd1 * qd1,
        ) - Vector2::new(g * b[4] * c12, g * b[4] * c12);
        let f1 = b[5] + b[7] * self.coulomb(qd1).1;
        let f2 = b[6] + b[8] * self.coulomb(qd2).1;
        let dr_qd1 =
            -Vector2::new(-2.0 * b[2] * s2 * qd2, 2.0 * b[2] * s2 * qd1) - Vector2::new(f1, 0.0);
        let dr_qd2 = -Vector2::new(-2.0 * b[2] * s2 * (qd1 + qd2), 0.0) - Vector2::new(0.0, f2);
        let mut j = SMatrix::<f64, 2, 4>::zeros();
        j.set_column(0, &(di * dr_q1));
        j.set_column(1, &(di * (dr_q2 - dd_q2 * qdd)));
        j.set_column(2, &(di * dr_qd1));
        j.set_column(3, &(di * dr_qd2));
        (qdd, j)
    }

    /// One sample period of the chain state under knee torque `u` (RK4, zero-order hold).
    pub fn propagate(&self, x: &Vector4<f64>, u: f64) -> Vector4<f64> {
        let s = ChainState {
            q: Vector2::new(x[0], x[1]),
            qd: Vector2::new(x[2], x[3]),
        };
        let n = rk4_zoh(&s, self.dt, self.substeps, |q, qd| self.accel(q, qd, u));
        Vector4::new(n.q[0], n.q[1], n.qd[0], n.qd[1])
    }

    /// Predicted measurement `[q2, a_x, a_y, ω_z]` of the chain state `x` with gyro bias `bias`, the
    /// IMU sampling q̈1 under knee torque `u_imu`.
    pub fn measure(&self, x: &Vector4<f64>, bias: f64, u_imu: f64) -> Vector4<f64> {
        let q = Vector2::new(x[0], x[1]);
        let qd = Vector2::new(x[2], x[3]);
        let qdd1 = self.accel(&q, &qd, u_imu)[0];
        let (s1, c1) = x[0].sin_cos();
        let g = self.leg.g;
        Vector4::new(
            x[1],
            self.l_s * qdd1 + g * s1,
            self.l_s * x[2] * x[2] + g * c1,
            x[2] + bias,
        )
    }

    /// Process-noise covariance of the chain state for one period: a white generalized-torque error
    /// with standard deviations `sigma_tau` (pivot, knee) held over the period enters as
    /// Δq = ½dt² D⁻¹ w, Δq̇ = dt D⁻¹ w.
    pub fn torque_noise(&self, q: &Vector2<f64>, sigma_tau: [f64; 2]) -> SMatrix<f64, 4, 4> {
        let di = self
            .mass_matrix_inverse(q)
            .unwrap_or_else(Matrix2::identity);
        let dt = self.dt;
        let mut gm = SMatrix::<f64, 4, 2>::zeros();
        for c in 0..2 {
            for r in 0..2 {
                gm[(r, c)] = 0.5 * dt * dt * di[(r, c)] * sigma_tau[c];
                gm[(r + 2, c)] = dt * di[(r, c)] * sigma_tau[c];
            }
        }
        gm * gm.transpose()
    }
}

/// Inverse of a symmetric 2 × 2 matrix if it is positive definite.
fn inverse_pd2(d: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let det = d[(0, 0)] * d[(1, 1)] - d[(0, 1)] * d[(1, 0)];
    if !(d[(0, 0)] > 0.0 && det > 0.0 && det.is_finite()) {
        return None;
    }
    let inv = 1.0 / det;
    Some(Matrix2::new(
        d[(1, 1)] * inv,
        -d[(0, 1)] * inv,
        -d[(1, 0)] * inv,
        d[(0, 0)] * inv,
    ))
}
