//! Physics, sensors and the simulated bench for the underactuated two-link leg.
//!
//! * [`model`] — planar chains linear in their parameters: the laboratory leg of thesis section 3.5 and
//!   the 3-link walker of section 3.4, with inverse/forward dynamics and regressors.
//! * [`integrate`] — fixed-step RK4 with sub-steps and zero-order-hold input.
//! * [`config`] — the rig configuration (TOML), with errors that name the file and key.
//! * [`sensors`] — optical encoder, Hall encoders, current shunt and IMU models.
//! * [`bench`] — the simulated bench: plant, optional unmodelled effects and sensors stepped at a fixed rate.
//! * [`excitation`] — knee excitation signals (multisine).
//! * [`identify`] — identification of β from sessions: preprocessing, WLS, latent-q1 ML, validation.
//! * [`interchange`] — the interchange CSV format shared by `leg sim`, `leg import` and `leg export`.
//! * [`walker_study`] — the thesis's Table 3.3 Monte Carlo study on the 3-link walker.
//! * [`online`] — online estimation of q1, q̇1 (UKF, EKF) from the encoder, IMU and knee torque.
//!
//! Sign conventions are those of `docs/conventions.md`.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod bench;
pub mod config;
pub mod discrepancy;
pub mod excitation;
pub mod identify;
pub mod integrate;
pub mod interchange;
pub mod model;
pub mod online;
pub mod sensors;
pub mod walker_study;

pub use bench::{Bench, BenchSample};
pub use config::RigConfig;
pub use identify::report::IdentifyReport;
pub use identify::{Dataset, Estimate, Method, Prepared};
pub use interchange::InterchangeRow;
pub use model::leg::{Beta, Leg, LegParams};
