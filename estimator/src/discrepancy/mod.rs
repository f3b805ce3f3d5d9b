//! The discrepancy workflow: find where the identified model and the measurements disagree, name
//! the missing physical effect, add it to the model, re-identify, and show the gap shrink.
//!
//! Data flow ([`workflow::run`]): the baseline model — the textbook leg (3.86)–(3.90) identified by
//! the latent-q1 ML without gyro bias, its Coulomb transition width chosen by the fit
//! ([`friction`], `leg discrepancy`'s default) — is fitted on the identification data ([`fit`]). Every
//! candidate of the [`library`] is added to it in turn and re-fitted jointly with β and the latent
//! q1 (grid-searched shape parameters included); [`evidence`] scores each against the model
//! (ΔBIC/ΔAICc, held-out χ², block bootstrap, σ, plausibility, collinearity) with thresholds from
//! [`calibration`]; [`decide`] turns the scores into a statement. A named effect is added and the
//! loop repeats. [`locate`] computes the residual diagnostics of the report ([`diagnostics`] holds
//! the statistics), [`simulate`] the simulation-space gaps. [`study`] runs the hidden-effect
//! study of docs/discrepancy.md. The report is `Serialize + Deserialize` (schema
//! [`workflow::SCHEMA`]); [`json`] says how it carries non-finite numbers.

pub mod ambiguity;
pub mod calibration;
pub mod decide;
pub mod diagnostics;
pub mod evidence;
pub mod fit;
pub mod friction;
pub mod json;
pub mod library;
pub mod locate;
pub mod residual_band;
pub mod simulate;
pub mod study;
pub mod workflow;

pub use decide::Verdict;
pub use library::EffectId;
pub use workflow::{DiscrepancyReport, DiscrepancySettings, Traces, run, run_with_traces};
