//! Extended Kalman filter (thesis section 4.1, without the impact map).
//!
//! The mean is predicted with the same RK4 step as the UKF; the covariance with the transition matrix
//! F = I + A·dt + (A·dt)²/2 of the analytic continuous-time Jacobian A at the corrected estimate (the
//! thesis found the Jacobian of the RK4 map itself unwieldy and linearized an Euler step instead; the
//! second-order term costs little and keeps F accurate at 1 kHz). The measurement Jacobian H includes
//! ∂q̈1/∂x in the accelerometer's a_x row. The covariance update uses the Joseph form.

use nalgebra::{SMatrix, SVector, Vector2};

use super::error::OnlineError;
use super::estimate::Estimate;
use super::measurement::Measurement;
use super::model::channel;
use super::params::FilterParams;
use super::settings::FilterSettings;
use super::shared::{Core, bias, chain, mask_channels, symmetrize};

/// The EKF with `N` states: 4 (q1, q2, q̇1, q̇2) or 5 (plus the gyro bias).
#[derive(Debug, Clone)]
pub struct Ekf<const N: usize> {
    core: Core<N>,
}

impl<const N: usize> Ekf<N> {
    /// An EKF for `params` and `settings` (the settings' kind is ignored, but a Coulomb smoothing
    /// v_s > 0 is required).
    pub fn new(params: &FilterParams, settings: &FilterSettings) -> Result<Self, OnlineError> {
        let mut s = *settings;
        s.kind = super::settings::FilterKind::Ekf;
        Ok(Self {
            core: Core::new(params, &s)?,
        })
    }

    /// Current state estimate (after the last prediction).
    pub fn state(&self) -> SVector<f64, N> {
        self.core.x
    }

    /// Current covariance.
    pub fn covariance(&self) -> SMatrix<f64, N, N> {
        self.core.p
    }

    /// One filter cycle; see [`super::filter::OnlineFilter::step`].
    pub fn step(&mut self, u: f64, meas: &Measurement) -> Estimate {
        self.core.begin_step(meas);
        self.update(u, meas);
        let est = self.core.estimate();
        self.predict(u);
        self.core.end_step(u);
        est
    }

    /// Measurement Jacobian H = ∂h/∂x at `x` (IMU q̈1 under `u_imu`).
    pub fn measurement_jacobian(&self, x: &SVector<f64, N>, u_imu: f64) -> SMatrix<f64, 4, N> {
        let m = &self.core.model;
        let q = Vector2::new(x[0], x[1]);
        let qd = Vector2::new(x[2], x[3]);
        let (_, j) = m.accel_jacobian(&q, &qd, u_imu);
        let (s1, c1) = x[0].sin_cos();
        let g = m.leg.g;
        let mut h = SMatrix::<f64, 4, N>::zeros();
        h[(channel::Q2, 1)] = 1.0;
        for c in 0..4 {
            h[(channel::AX, c)] = m.l_s * j[(0, c)];
        }
        h[(channel::AX, 0)] += g * c1;
        h[(channel::AY, 0)] = -g * s1;
        h[(channel::AY, 2)] = 2.0 * m.l_s * x[2];
        h[(channel::GZ, 2)] = 1.0;
        if N > 4 {
            h[(channel::GZ, 4)] = 1.0;
        }
        h
    }

    /// Transition matrix F of one period at `x` under `u`.
    pub fn transition_matrix(&self, x: &SVector<f64, N>, u: f64) -> SMatrix<f64, N, N> {
        let m = &self.core.model;
        let (_, j) = m.accel_jacobian(&Vector2::new(x[0], x[1]), &Vector2::new(x[2], x[3]), u);
        let mut a = SMatrix::<f64, N, N>::zeros();
        a[(0, 2)] = 1.0;
        a[(1, 3)] = 1.0;
        for r in 0..2 {
            for c in 0..4 {
                a[(r + 2, c)] = j[(r, c)];
            }
        }
        let ad = a * m.dt;
        SMatrix::<f64, N, N>::identity() + ad + ad * ad * 0.5
    }

    fn update(&mut self, u: f64, meas: &Measurement) {
        let (y, used) = self.core.measurement(meas);
        if !used.iter().any(|&b| b) {
            return;
        }
        let u_imu = self.core.u_imu(u);
        let h = self.measurement_jacobian(&self.core.x, u_imu);
        let c = &mut self.core;
        let y_hat = c.model.measure(&chain(&c.x), bias(&c.x), u_imu);
        let r = c.r_matrix();
        let mut pht: SMatrix<f64, N, 4> = c.p * h.transpose();
        let mut s = h * pht + r;
        let mut innov = y - y_hat;
        mask_channels(&used, &mut innov, &mut s, &mut pht);
        let Some(chol) = s.cholesky() else {
            return;
        };
        let kt: SMatrix<f64, 4, N> = chol.solve(&pht.transpose());
        let k = kt.transpose();
        c.x += k * innov;
        // Joseph form (I − K H) P (I − K H)ᵀ + K R Kᵀ; the masked channels have K columns of zero.
        let ikh = SMatrix::<f64, N, N>::identity() - k * h;
        c.p = ikh * c.p * ikh.transpose() + k * r * kt;
        symmetrize(&mut c.p);
    }

    fn predict(&mut self, u: f64) {
        let f = self.transition_matrix(&self.core.x, u);
        let c = &mut self.core;
        let q = c.q_matrix();
        let n4 = c.model.propagate(&chain(&c.x), u);
        for r in 0..4 {
            c.x[r] = n4[r];
        }
        c.p = f * c.p * f.transpose() + q;
        symmetrize(&mut c.p);
    }
}
