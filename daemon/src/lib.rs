//! The `leg` command-line tool and the `legd` daemon. Each `leg` subcommand lives in its own module under
//! [`cli`]; the binaries in `src/bin/` only parse arguments and dispatch.

#![warn(missing_docs)]

pub mod board_check;
pub mod cli;
pub mod control;
pub mod devices;
pub mod experiment;
pub mod live;
pub mod logging;
pub mod rt;
pub mod safety;
pub mod server;
pub mod session;
pub mod viewer;

pub use safety::{SafetyConfig, SafetyLayer};
pub use server::protocol::{Request, Response, SessionSummary};
pub use session::{SessionControl, SessionError, SessionOptions, SessionReport, run_session};
