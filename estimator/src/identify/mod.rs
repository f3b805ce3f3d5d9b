//! Identification of the leg's parameters β1…β9 (thesis (3.85)) from a recorded or simulated session.
//!
//! Data flow: a session (`Vec<InterchangeRow>` + [`RigConfig`]) becomes a [`dataset::Dataset`]
//! (column vectors, sampling period, l_s, g); [`prepare::Prepared`] low-pass filters it with the
//! zero-phase Butterworth of [`filter`] and forms filtered central differences ([`diff`]); every
//! estimator ([`wls`], [`latent`]) maps the prepared data to an [`Estimate`] (β̂, σ(β̂), runtime,
//! iterations, physical consistency from [`consistency`]); [`validate`] simulates the identified model
//! open-loop on a validation session and scores it against the Hall benchmark.
//!
//! Methods (stable ids, used by the CLI and the JSON report):
//! * `wls_hall` — weighted least squares with q1 from the Hall encoder (the benchmark of Table 3.5);
//! * `wls_imu` — WLS-FCD with the q1 terms from the IMU measurement model;
//! * `mle_imu` — the MLE of thesis 3.3 over the IMU signals η and β, solved with its band structure;
//! * `ml_latent` — maximum likelihood over β and the latent pivot trajectory q1(t) (beyond the thesis);
//! * `rls` — recursive least squares (thesis 2.5.4), a comparison method;
//! * `hekf` — hybrid EKF on the state augmented with β (thesis 2.5.3), a comparison method.

pub mod consistency;
pub mod constrain;
pub mod dataset;
pub mod dense;
pub mod diff;
mod error;
mod estimate;
pub mod filter;
pub mod hekf;
pub mod knee_cutoff;
pub mod latent;
mod method;
pub mod mle_imu;
pub mod physical;
pub mod pivot_noise;
pub mod prepare;
pub mod regressor;
pub mod report;
pub mod rls;
mod run;
mod settings;
pub mod study;
pub mod validate;
pub mod wls;

pub use consistency::Consistency;
pub use dataset::Dataset;
pub use error::IdentifyError;
pub use estimate::Estimate;
pub use method::Method;
pub use prepare::{PrepSettings, Prepared};
pub use run::{relative_errors, run_method};
pub use settings::IdentifySettings;
