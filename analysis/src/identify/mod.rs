//! `leg identify`: β1…β9 from a session by every selected method, each validated by windowed
//! open-loop simulation against the Hall benchmark; a Table-3.5-style comparison, and optionally
//! the JSON report ([`leg_estimator::identify::report`]), an HTML report and a URDF.
//!
//! * [`command`] — the arguments and the run.
//! * [`results`] — what one run produced, read by the table, the JSON and the report.
//! * [`report`] — the HTML report.

pub mod command;
pub mod report;
pub mod results;

pub use command::{IdentifyArgs, run};
