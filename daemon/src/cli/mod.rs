//! One module per `leg` subcommand.

pub mod bench_daemon;
pub mod bench_live;
pub mod bench_recorder;
pub mod drive;
pub mod excite;
pub mod export;
pub mod import;
pub mod inspect;
pub mod live_demo;
pub mod recover;
pub mod run;
pub mod sim;
pub mod watch;
