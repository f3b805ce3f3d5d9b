//! `leg discrepancy`: the discrepancy workflow of [`leg_estimator::discrepancy`] as a command.
//!
//! * [`command`] — the arguments, the run, the printed summary and the `leg-discrepancy/1` JSON
//!   ([`DiscrepancyDocument`], written and read through the one type).
//! * [`describe`] — how candidates, verdicts and models are worded (summary and report).
//! * [`report`] — the HTML report.

pub mod command;
pub mod describe;
pub mod report;

pub use command::{DiscrepancyArgs, DiscrepancyDocument, run};
