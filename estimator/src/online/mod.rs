//! Online estimation of the pivot angle q1 (thesis chapter 4 on the laboratory leg): an unscented
//! and an extended Kalman filter on the leg model in β form.
//!
//! * State `[q1, q2, q̇1, q̇2]`, optionally with a gyro bias b_g as a random walk (the usual IMU model,
//!   Rajendran 2013 ch. 4): `ḃ_g = w_b`.
//! * Input: the knee torque from the current shunt, held over the sample period.
//! * Measurements `[q2_opt, a_x, a_y, ω_z]`; the sensor set ([`SensorSet`]) selects the four setups
//!   of thesis Tables 4.2/4.3 (encoder only, + gyroscope, + accelerometer, all).
//! * Each [`OnlineFilter::step`] first corrects the prediction for t_k with the measurement of t_k,
//!   returns that estimate, then predicts t_{k+1} with the torque applied from t_k (RK4, ZOH) — the
//!   order of the thesis's algorithms.
//! * Everything is fixed-size (nalgebra `SMatrix`/`SVector`): a step allocates nothing, so the filters
//!   fit the 1 kHz control cycle (`estimator/examples/perf_online.rs` measures the cost).
//!
//! [`replay`] runs a filter over a recorded session and scores it against the Hall benchmark.
//! Details and results: `docs/estimation.md`.

pub mod ekf;
pub mod model;
pub mod params;
pub mod replay;
pub mod ukf;

use nalgebra::{Matrix4, SMatrix, SVector, Vector2, Vector4};

use crate::config::RigConfig;
use crate::interchange::InterchangeRow;
use crate::sensors::calibration::Calibration;

pub use ekf::Ekf;
pub use model::FilterModel;
pub use params::{FilterParams, ParamSource, Perturbation};
pub use ukf::Ukf;

/// Errors of the online estimators.
#[derive(Debug, thiserror::Error)]
pub enum OnlineError {
    /// Parameters could not be loaded or are unusable.
    #[error("filter parameters: {0}")]
    Params(String),
    /// Invalid settings.
    #[error("filter settings: {0}")]
    Settings(String),
}

/// The filter algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FilterKind {
    /// Unscented Kalman filter (2n sigma points, equal weights, as in thesis section 4.2).
    Ukf,
    /// Extended Kalman filter (analytic Jacobians, thesis section 4.1).
    Ekf,
}

impl FilterKind {
    /// Both, in report order.
    pub const ALL: [FilterKind; 2] = [FilterKind::Ukf, FilterKind::Ekf];

    /// Stable id: `ukf`, `ekf`.
    pub fn id(self) -> &'static str {
        match self {
            FilterKind::Ukf => "ukf",
            FilterKind::Ekf => "ekf",
        }
    }

    /// Parse an id.
    pub fn from_id(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == s)
    }
}

/// Which sensors feed the filter (the optical knee encoder always does).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SensorSet {
    /// Optical encoder q2 only (q1 observable only through the dynamics).
    Encoder,
    /// Encoder and gyroscope ω_z.
    EncoderGyro,
    /// Encoder and accelerometer (a_x, a_y).
    EncoderAccel,
    /// Encoder, accelerometer and gyroscope.
    All,
}

impl SensorSet {
    /// The four setups, in the order of Tables 4.2/4.3.
    pub const ALL: [SensorSet; 4] = [
        SensorSet::Encoder,
        SensorSet::EncoderGyro,
        SensorSet::EncoderAccel,
        SensorSet::All,
    ];

    /// Stable id: `enc`, `enc+gyro`, `enc+accel`, `all`.
    pub fn id(self) -> &'static str {
        match self {
            SensorSet::Encoder => "enc",
            SensorSet::EncoderGyro => "enc+gyro",
            SensorSet::EncoderAccel => "enc+accel",
            SensorSet::All => "all",
        }
    }

    /// Parse an id.
    pub fn from_id(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == s)
    }

    /// Whether the gyroscope is used.
    pub fn gyro(self) -> bool {
        matches!(self, SensorSet::EncoderGyro | SensorSet::All)
    }

    /// Whether the accelerometer is used.
    pub fn accel(self) -> bool {
        matches!(self, SensorSet::EncoderAccel | SensorSet::All)
    }
}

/// One sample of the sensors (SI units, project conventions). `None` = no reading this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Knee angle from the optical encoder [rad].
    pub q2_opt: Option<f64>,
    /// Accelerometer (x_s, y_s) [m/s²].
    pub accel: Option<[f64; 2]>,
    /// Gyroscope z_s [rad/s].
    pub gyro_z: Option<f64>,
}

impl Measurement {
    /// All channels of an interchange row.
    pub fn from_row(r: &InterchangeRow) -> Self {
        Self {
            q2_opt: Some(r.q2_opt),
            accel: Some([r.ax, r.ay]),
            gyro_z: Some(r.gz),
        }
    }
}

/// Default generalized-torque process noise per sample [N·m] (tuned in `docs/estimation.md`).
pub const DEFAULT_SIGMA_TAU_NM: f64 = 0.2;

/// Noise model of the filters: measurement standard deviations and the process noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSettings {
    /// Optical encoder q2 [rad].
    pub sigma_q2_rad: f64,
    /// Accelerometer, per axis [m/s²].
    pub sigma_accel_m_s2: f64,
    /// Gyroscope [rad/s].
    pub sigma_gyro_rad_s: f64,
    /// Generalized-torque process noise per sample (pivot, knee) [N·m]: shunt noise and model error.
    pub sigma_tau_nm: [f64; 2],
    /// Floor added to the position variance per step [rad].
    pub floor_q_rad: f64,
    /// Floor added to the velocity variance per step [rad/s].
    pub floor_qd_rad_s: f64,
    /// Gyro bias random walk [rad/s/√s].
    pub bias_random_walk: f64,
}

impl NoiseSettings {
    /// From the rig's sensor specification: encoder quantization, IMU noise densities at the IMU rate
    /// plus quantization; the generalized-torque process noise ([`DEFAULT_SIGMA_TAU_NM`], at least
    /// the shunt noise as knee torque) and the floors are tuning values (see `docs/estimation.md`).
    pub fn from_rig(rig: &RigConfig) -> Self {
        let cal = Calibration::from_config(rig);
        let imu = &rig.sensors.imu;
        let q2_step = 1.0 / cal.optical_counts_per_rad;
        let fs = imu.rate_hz;
        let accel = ((imu.accel_noise_density_m_s2_rthz.powi(2) * fs)
            + cal.accel_lsb.powi(2) / 12.0)
            .sqrt();
        let gyro =
            ((imu.gyro_noise_density_rad_s_rthz.powi(2) * fs) + cal.gyro_lsb.powi(2) / 12.0).sqrt();
        let shunt_tau = rig.sensors.shunt.noise_a * cal.knee_torque_per_amp;
        Self {
            sigma_q2_rad: (q2_step / 12f64.sqrt()).max(1e-6),
            sigma_accel_m_s2: accel.max(1e-4),
            sigma_gyro_rad_s: gyro.max(1e-5),
            // Model error dominates the shunt noise (≈ 0.006 N·m on the default rig); 0.2 N·m keeps
            // the filters consistent with 10 %-wrong β at little cost with the correct β.
            sigma_tau_nm: [DEFAULT_SIGMA_TAU_NM, DEFAULT_SIGMA_TAU_NM.max(shunt_tau)],
            floor_q_rad: 1e-7,
            floor_qd_rad_s: 1e-5,
            bias_random_walk: imu.gyro_bias_random_walk_rad_s2_rthz.max(1e-6),
        }
    }
}

/// Initial state and covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialSettings {
    /// Initial guess of q1 [rad] when the accelerometer is not used (0 = hanging).
    pub q1_rad: f64,
    /// Take the initial q1 from the first accelerometer sample (atan2(a_x, a_y), leg assumed at rest)
    /// when the sensor set uses the accelerometer.
    pub q1_from_accel: bool,
    /// Initial standard deviation of q1 [rad].
    pub sigma_q1_rad: f64,
    /// Initial standard deviation of q2 [rad].
    pub sigma_q2_rad: f64,
    /// Initial standard deviation of q̇1, q̇2 [rad/s].
    pub sigma_qd_rad_s: f64,
    /// Initial standard deviation of the gyro bias [rad/s].
    pub sigma_bias_rad_s: f64,
}

impl Default for InitialSettings {
    fn default() -> Self {
        Self {
            q1_rad: 0.0,
            q1_from_accel: true,
            sigma_q1_rad: 0.1,
            sigma_q2_rad: 1e-3,
            sigma_qd_rad_s: 0.1,
            sigma_bias_rad_s: 0.02,
        }
    }
}

/// Everything that configures a filter besides the parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// UKF or EKF.
    pub kind: FilterKind,
    /// Sensor set.
    pub sensors: SensorSet,
    /// Estimate a gyro bias (5th state). Only meaningful when the gyroscope is used.
    pub gyro_bias: bool,
    /// Noise model.
    pub noise: NoiseSettings,
    /// Initial state.
    pub initial: InitialSettings,
    /// Coulomb smoothing v_s of the filter's friction model [rad/s] (0 = sign(), unusable by the EKF).
    pub coulomb_smoothing_rad_s: f64,
    /// RK4 sub-steps of the prediction per sample period.
    pub substeps: u32,
}

impl FilterSettings {
    /// Defaults for `rig`: noise from the sensor specification, the rig's Coulomb smoothing, one RK4
    /// step per period, gyro bias estimated when the gyroscope is used.
    pub fn new(kind: FilterKind, sensors: SensorSet, rig: &RigConfig) -> Self {
        Self {
            kind,
            sensors,
            gyro_bias: sensors.gyro(),
            noise: NoiseSettings::from_rig(rig),
            initial: InitialSettings::default(),
            coulomb_smoothing_rad_s: rig.simulation.coulomb_smoothing_rad_s.max(1e-3),
            substeps: 1,
        }
    }
}

/// The filter's output at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// q1, q2 [rad].
    pub q: [f64; 2],
    /// q̇1, q̇2 [rad/s].
    pub qd: [f64; 2],
    /// Estimated gyro bias [rad/s] (0 when not estimated).
    pub gyro_bias_rad_s: f64,
    /// Standard deviation of q1 [rad] from the filter's covariance.
    pub sigma_q1_rad: f64,
    /// Standard deviation of q̇1 [rad/s].
    pub sigma_qd1_rad_s: f64,
    /// How many times the filter has re-initialized itself after a numerical failure.
    pub resets: u32,
}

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

/// A UKF or EKF with or without the gyro-bias state, behind one interface.
#[derive(Debug, Clone)]
pub enum OnlineFilter {
    /// UKF, chain state only.
    Ukf4(Ukf<4>),
    /// UKF with gyro bias.
    Ukf5(Ukf<5>),
    /// EKF, chain state only.
    Ekf4(Ekf<4>),
    /// EKF with gyro bias.
    Ekf5(Ekf<5>),
}

impl OnlineFilter {
    /// A filter for `params` and `settings`. The bias state is used only if the gyroscope is.
    pub fn new(params: &FilterParams, settings: &FilterSettings) -> Result<Self, OnlineError> {
        let bias = settings.gyro_bias && settings.sensors.gyro();
        Ok(match (settings.kind, bias) {
            (FilterKind::Ukf, false) => Self::Ukf4(Ukf::new(params, settings)?),
            (FilterKind::Ukf, true) => Self::Ukf5(Ukf::new(params, settings)?),
            (FilterKind::Ekf, false) => Self::Ekf4(Ekf::new(params, settings)?),
            (FilterKind::Ekf, true) => Self::Ekf5(Ekf::new(params, settings)?),
        })
    }

    /// Correct with the measurement of t_k, return the estimate at t_k, predict t_{k+1} under the knee
    /// torque `u_tau` [N·m] applied from t_k on. Allocation-free.
    pub fn step(&mut self, u_tau: f64, meas: &Measurement) -> Estimate {
        match self {
            Self::Ukf4(f) => f.step(u_tau, meas),
            Self::Ukf5(f) => f.step(u_tau, meas),
            Self::Ekf4(f) => f.step(u_tau, meas),
            Self::Ekf5(f) => f.step(u_tau, meas),
        }
    }

    /// Number of states (4, or 5 with the gyro bias).
    pub fn state_dim(&self) -> usize {
        match self {
            Self::Ukf4(_) | Self::Ekf4(_) => 4,
            Self::Ukf5(_) | Self::Ekf5(_) => 5,
        }
    }
}
