//! Unscented Kalman filter (thesis section 4.2, without the impact map: the leg never touches ground).
//!
//! 2n sigma points x̂ ± columns of the Cholesky factor of n·P, equal weights 1/(2n) and no central
//! point, as in (4.23)–(4.38). The process noise and the measurement noise are additive. The sigma
//! points are regenerated for the measurement update from P(t_k|t_{k−1}) and for the time update from
//! P(t_k|t_k).

use nalgebra::{SMatrix, SVector, Vector4};

use super::error::OnlineError;
use super::estimate::Estimate;
use super::measurement::Measurement;
use super::params::FilterParams;
use super::settings::FilterSettings;
use super::shared::{Core, bias, chain, mask_channels, symmetrize};

/// The UKF with `N` states: 4 (q1, q2, q̇1, q̇2) or 5 (plus the gyro bias).
#[derive(Debug, Clone)]
pub struct Ukf<const N: usize> {
    core: Core<N>,
}

/// Lower Cholesky factor of `n·P`, with a diagonal jitter if P has lost positive definiteness.
fn sqrt_scaled<const N: usize>(p: &SMatrix<f64, N, N>) -> Option<SMatrix<f64, N, N>> {
    let mut a = *p * (N as f64);
    if let Some(c) = a.cholesky() {
        return Some(c.l());
    }
    let scale = (a.trace() / N as f64).abs().max(1e-12);
    for k in [1e-9, 1e-6, 1e-3] {
        for i in 0..N {
            a[(i, i)] += k * scale;
        }
        if let Some(c) = a.cholesky() {
            return Some(c.l());
        }
    }
    None
}

impl<const N: usize> Ukf<N> {
    /// A UKF for `params` and `settings` (the settings' kind is ignored).
    pub fn new(params: &FilterParams, settings: &FilterSettings) -> Result<Self, OnlineError> {
        Ok(Self {
            core: Core::new(params, settings)?,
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

    fn update(&mut self, u: f64, meas: &Measurement) {
        let c = &mut self.core;
        let (y, used) = c.measurement(meas);
        if !used.iter().any(|&b| b) {
            return;
        }
        let Some(l) = sqrt_scaled(&c.p) else {
            c.p = SMatrix::repeat(f64::NAN);
            return;
        };
        let u_imu = c.u_imu(u);
        let w = 1.0 / (2 * N) as f64;
        // Per column i of the factor: the offset d_i and the measurements of x̂ + d_i and x̂ − d_i.
        let mut pts = [(SVector::<f64, N>::zeros(), [Vector4::<f64>::zeros(); 2]); N];
        let mut y_mean = Vector4::zeros();
        for (i, (d, ys)) in pts.iter_mut().enumerate() {
            *d = l.column(i).into_owned();
            for (yk, sgn) in ys.iter_mut().zip([1.0, -1.0]) {
                let xi = c.x + *d * sgn;
                *yk = c.model.measure(&chain(&xi), bias(&xi), u_imu);
                y_mean += *yk * w;
            }
        }
        let mut s = c.r_matrix();
        let mut pxy = SMatrix::<f64, N, 4>::zeros();
        for (d, ys) in &pts {
            for (yk, sgn) in ys.iter().zip([1.0, -1.0]) {
                let dy = yk - y_mean;
                s += dy * dy.transpose() * w;
                // The sigma point minus the mean is ±d exactly (symmetric points, equal weights).
                pxy += d * (dy.transpose() * (sgn * w));
            }
        }
        let mut innov = y - y_mean;
        mask_channels(&used, &mut innov, &mut s, &mut pxy);
        let Some(chol) = s.cholesky() else {
            return;
        };
        // K = Pxy S⁻¹ (S symmetric): solve S Kᵀ = Pxyᵀ.
        let kt: SMatrix<f64, 4, N> = chol.solve(&pxy.transpose());
        let k = kt.transpose();
        c.x += k * innov;
        let ks: SMatrix<f64, N, 4> = k * s;
        c.p -= ks * kt;
        symmetrize(&mut c.p);
    }

    fn predict(&mut self, u: f64) {
        let c = &mut self.core;
        let Some(l) = sqrt_scaled(&c.p) else {
            c.p = SMatrix::repeat(f64::NAN);
            return;
        };
        let w = 1.0 / (2 * N) as f64;
        let mut pts = [[SVector::<f64, N>::zeros(); 2]; N];
        let mut mean = SVector::<f64, N>::zeros();
        for (i, pair) in pts.iter_mut().enumerate() {
            let d = l.column(i).into_owned();
            for (xn, sgn) in pair.iter_mut().zip([1.0, -1.0]) {
                let xi = c.x + d * sgn;
                let n4 = c.model.propagate(&chain(&xi), u);
                *xn = xi;
                xn.fixed_rows_mut::<4>(0).copy_from(&n4);
                mean += *xn * w;
            }
        }
        let mut p = c.q_matrix();
        for pair in &pts {
            for xn in pair {
                let dx = xn - mean;
                p += dx * dx.transpose() * w;
            }
        }
        symmetrize(&mut p);
        c.x = mean;
        c.p = p;
    }
}
