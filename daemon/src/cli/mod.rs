//! One module per `leg` subcommand.

pub mod board;
pub mod drive;
pub mod excite;
pub mod export;
pub mod import;
pub mod inspect;
pub mod live_demo;
pub mod perf_daemon;
pub mod perf_live;
pub mod perf_recorder;
pub mod perf_viewer;
pub mod recover;
pub mod run;
pub mod sim;
pub mod watch;
