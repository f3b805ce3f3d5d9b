//! Offline analysis of leg sessions: what `leg identify`, `leg discrepancy`, `leg estimate` and
//! `leg study` do, as a library the `leg` binary dispatches to.
//!
//! * [`identify`] — identification of β by every method, validation against the Hall benchmark,
//!   the table, the `leg-identify/1` JSON, the HTML report and the URDF.
//! * [`discrepancy`] — the discrepancy workflow's command: find the missing effect, add it,
//!   re-identify, report the held-out gap.
//! * [`estimate`] — the online filters replayed on a recording and scored against Hall.
//! * [`study`] — the known-truth and hidden-effect studies.
//! * [`input`] — the session, rig and validation-source arguments the commands share.
//! * [`html`] — the page head, escaping and SVG plots of the HTML reports.
//!
//! Sessions are opened by [`leg_recorder::load`]; the science is in [`leg_estimator`]. The crate
//! has no real-time or I/O-runtime dependencies (no tokio, no iceoryx2).

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod discrepancy;
pub mod estimate;
pub mod families;
pub mod html;
pub mod identify;
pub mod input;
pub mod study;

pub use discrepancy::DiscrepancyArgs;
pub use estimate::{EstimateArgs, EstimateReport};
pub use identify::IdentifyArgs;
pub use input::SessionInput;
pub use study::StudyArgs;
