//! One module per `leg` subcommand.

pub mod bench_daemon;
pub mod bench_live;
pub mod bench_recorder;
pub mod discrepancy;
pub mod discrepancy_report;
pub mod drive;
pub mod estimate;
pub mod excite;
pub mod export;
pub mod identify;
pub mod identify_report;
pub mod import;
pub mod inspect;
pub mod live_demo;
pub mod recover;
pub mod run;
pub mod session_input;
pub mod sim;
pub mod study;
pub mod watch;
