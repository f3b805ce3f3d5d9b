//! State, bookkeeping and covariance helpers shared by the UKF and the EKF.

use nalgebra::{Matrix4, SMatrix, SVector, Vector2, Vector4};

use super::error::OnlineError;
use super::estimate::Estimate;
use super::measurement::Measurement;
use super::model::FilterModel;
use super::params::FilterParams;
use super::settings::{FilterKind, FilterSettings};
use super::{model, params};

/// State and bookkeeping shared by the UKF and the EKF with `N` = 4 (no bias) or 5 (gyro bias) states.
#[derive(Debug, Clone)]
pub(crate) struct Core<const N: usize> {
    pub(crate) model: FilterModel,
    pub(crate) settings: FilterSettings,
    pub(crate) x: SVector<f64, N>,
    pub(crate) p: SMatrix<f64, N, N>,
    prev_u: Option<f64>,
    initialized: bool,
    resets: u32,
}

impl<const N: usize> Core<N> {
    pub(crate) fn new(
        params: &FilterParams,
        settings: &FilterSettings,
    ) -> Result<Self, OnlineError> {
        if N != 4 && N != 5 {
            return Err(OnlineError::Settings(format!(
                "state dimension {N} (4 or 5 supported)"
            )));
        }
        params::check_beta(&params.beta).map_err(OnlineError::Params)?;
        if !(params.dt > 0.0 && params.l_s >= 0.0 && params.g > 0.0) {
            return Err(OnlineError::Params(format!(
                "dt = {}, l_s = {}, g = {} must be positive",
                params.dt, params.l_s, params.g
            )));
        }
        if settings.kind == FilterKind::Ekf && !(settings.coulomb_smoothing_rad_s > 0.0) {
            return Err(OnlineError::Settings(
                "the EKF needs a smoothed Coulomb friction (coulomb_smoothing_rad_s > 0)".into(),
            ));
        }
        let mut c = Self {
            model: FilterModel::new(params, settings.coulomb_smoothing_rad_s, settings.substeps),
            settings: *settings,
            x: SVector::zeros(),
            p: SMatrix::zeros(),
            prev_u: None,
            initialized: false,
            resets: 0,
        };
        c.set_initial(&Measurement::default());
        Ok(c)
    }

    /// Initial state from the first measurement (q2 from the encoder, q1 from the accelerometer when
    /// allowed), at rest, with the initial covariance.
    fn set_initial(&mut self, meas: &Measurement) {
        let ini = self.settings.initial;
        let mut x = SVector::<f64, N>::zeros();
        x[0] = ini.q1_rad;
        if ini.q1_from_accel
            && self.settings.sensors.accel()
            && let Some([ax, ay]) = meas.accel
            && (ax.is_finite() && ay.is_finite() && (ax != 0.0 || ay != 0.0))
        {
            x[0] = ax.atan2(ay);
        }
        x[1] = meas.q2_opt.filter(|v| v.is_finite()).unwrap_or(0.0);
        let mut p = SMatrix::<f64, N, N>::zeros();
        p[(0, 0)] = ini.sigma_q1_rad.powi(2);
        p[(1, 1)] = ini.sigma_q2_rad.powi(2);
        p[(2, 2)] = ini.sigma_qd_rad_s.powi(2);
        p[(3, 3)] = ini.sigma_qd_rad_s.powi(2);
        if N > 4 {
            p[(4, 4)] = ini.sigma_bias_rad_s.powi(2);
        }
        self.x = x;
        self.p = p;
    }

    /// Initialize on the first call; re-initialize after a numerical failure.
    pub(crate) fn begin_step(&mut self, meas: &Measurement) {
        if !self.initialized {
            self.set_initial(meas);
            self.initialized = true;
        } else if !self.healthy() {
            self.set_initial(meas);
            self.resets += 1;
        }
    }

    fn healthy(&self) -> bool {
        self.x.iter().all(|v| v.is_finite())
            && self.p.iter().all(|v| v.is_finite())
            && (0..N).all(|i| self.p[(i, i)] >= 0.0)
            && self.x[0].abs() < 10.0 * std::f64::consts::PI
            && self.x[2].abs() < 1e3
            && self.x[3].abs() < 1e3
    }

    /// Torque the IMU's q̈1 is sampled under: the mean of the previous and the current torque (the
    /// torque steps at t_k; a symmetric sampling window sees the mean of both one-sided values).
    pub(crate) fn u_imu(&self, u: f64) -> f64 {
        self.prev_u.map_or(u, |p| 0.5 * (p + u))
    }

    pub(crate) fn end_step(&mut self, u: f64) {
        self.prev_u = Some(u);
    }

    /// Measurement vector and the channels in use this step.
    pub(crate) fn measurement(&self, m: &Measurement) -> (Vector4<f64>, [bool; 4]) {
        let s = self.settings.sensors;
        let mut y = Vector4::zeros();
        let mut used = [false; 4];
        if let Some(q2) = m.q2_opt.filter(|v| v.is_finite()) {
            y[model::channel::Q2] = q2;
            used[model::channel::Q2] = true;
        }
        if s.accel()
            && let Some([ax, ay]) = m.accel
            && ax.is_finite()
            && ay.is_finite()
        {
            y[model::channel::AX] = ax;
            y[model::channel::AY] = ay;
            used[model::channel::AX] = true;
            used[model::channel::AY] = true;
        }
        if s.gyro()
            && let Some(gz) = m.gyro_z.filter(|v| v.is_finite())
        {
            y[model::channel::GZ] = gz;
            used[model::channel::GZ] = true;
        }
        (y, used)
    }

    /// Measurement-noise covariance (diagonal). The a_x channel predicts l_s q̈1 from the model, so
    /// the generalized-torque error of the process noise enters it too: its variance gets
    /// l_s² (D⁻¹ Σ_τ D⁻ᵀ)₁₁ on top of the sensor noise.
    pub(crate) fn r_matrix(&self) -> Matrix4<f64> {
        let n = &self.settings.noise;
        let q = Vector2::new(self.x[0], self.x[1]);
        let model_var = self.model.mass_matrix_inverse(&q).map_or(0.0, |di| {
            let a = di[(0, 0)] * n.sigma_tau_nm[0];
            let b = di[(0, 1)] * n.sigma_tau_nm[1];
            self.model.l_s.powi(2) * (a * a + b * b)
        });
        Matrix4::from_diagonal(&Vector4::new(
            n.sigma_q2_rad.powi(2),
            n.sigma_accel_m_s2.powi(2) + model_var,
            n.sigma_accel_m_s2.powi(2),
            n.sigma_gyro_rad_s.powi(2),
        ))
    }

    /// Process-noise covariance for one period at the current estimate.
    pub(crate) fn q_matrix(&self) -> SMatrix<f64, N, N> {
        let n = &self.settings.noise;
        let q4 = self
            .model
            .torque_noise(&Vector2::new(self.x[0], self.x[1]), n.sigma_tau_nm);
        let mut q = SMatrix::<f64, N, N>::zeros();
        for r in 0..4 {
            for c in 0..4 {
                q[(r, c)] = q4[(r, c)];
            }
        }
        for i in 0..2 {
            q[(i, i)] += n.floor_q_rad.powi(2);
            q[(i + 2, i + 2)] += n.floor_qd_rad_s.powi(2);
        }
        if N > 4 {
            q[(4, 4)] = n.bias_random_walk.powi(2) * self.model.dt;
        }
        q
    }

    /// The estimate of the current (corrected) state.
    pub(crate) fn estimate(&self) -> Estimate {
        Estimate {
            q: [self.x[0], self.x[1]],
            qd: [self.x[2], self.x[3]],
            gyro_bias_rad_s: if N > 4 { self.x[4] } else { 0.0 },
            sigma_q1_rad: self.p[(0, 0)].max(0.0).sqrt(),
            sigma_qd1_rad_s: self.p[(2, 2)].max(0.0).sqrt(),
            resets: self.resets,
        }
    }
}

/// The chain part `[q1, q2, q̇1, q̇2]` of a filter state.
pub(crate) fn chain<const N: usize>(x: &SVector<f64, N>) -> Vector4<f64> {
    Vector4::new(x[0], x[1], x[2], x[3])
}

/// The gyro bias of a filter state (0 without a bias state).
pub(crate) fn bias<const N: usize>(x: &SVector<f64, N>) -> f64 {
    if N > 4 { x[4] } else { 0.0 }
}

/// Remove unused measurement channels from an update: their innovation is zeroed, their rows and
/// columns of the innovation covariance become the identity and their cross-covariance columns zero,
/// so the gain for them is exactly zero and the other channels are updated as if they were absent.
pub(crate) fn mask_channels<const N: usize>(
    used: &[bool; 4],
    innov: &mut Vector4<f64>,
    s: &mut Matrix4<f64>,
    pxy: &mut SMatrix<f64, N, 4>,
) {
    for j in 0..4 {
        if !used[j] {
            innov[j] = 0.0;
            for k in 0..4 {
                s[(j, k)] = 0.0;
                s[(k, j)] = 0.0;
            }
            s[(j, j)] = 1.0;
            for r in 0..N {
                pxy[(r, j)] = 0.0;
            }
        }
    }
}

/// Symmetrize a covariance in place.
pub(crate) fn symmetrize<const N: usize>(p: &mut SMatrix<f64, N, N>) {
    for r in 0..N {
        for c in (r + 1)..N {
            let m = 0.5 * (p[(r, c)] + p[(c, r)]);
            p[(r, c)] = m;
            p[(c, r)] = m;
        }
    }
}
