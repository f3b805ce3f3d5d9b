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
mod error;
mod estimate;
mod filter;
mod measurement;
pub mod model;
pub mod params;
pub mod replay;
mod settings;
mod shared;
pub mod ukf;

pub use ekf::Ekf;
pub use error::OnlineError;
pub use estimate::Estimate;
pub use filter::OnlineFilter;
pub use measurement::Measurement;
pub use model::FilterModel;
pub use params::{FilterParams, ParamSource, Perturbation};
pub use settings::{
    DEFAULT_SIGMA_TAU_NM, FilterKind, FilterSettings, InitialSettings, NoiseSettings, SensorSet,
};
pub use ukf::Ukf;
