//! Session recording for the leg test bench: one MCAP file per session, protobuf-encoded, readable by
//! Foxglove and by Python's `mcap` + `mcap-protobuf-support` with no project code.
//!
//! * [`schema`] — the protobuf messages (generated from `proto/` by `prost-build`, compiled with the
//!   pure-Rust `protox`), their FileDescriptorSet, and the channel ([`schema::Topic`]) of each source.
//! * [`record`] — [`record::Record`], one message for one channel.
//! * [`info`] — [`info::SessionInfo`]: metadata records and attachments written at the start.
//! * [`writer`] — [`writer::SessionWriter`], the synchronous MCAP writer (temporary name, chunked
//!   zstd/lz4, periodic chunk close, rename on a clean finish).
//! * [`output`] — outputs never replaced unless asked: the up-front check, the exclusive `.tmp`, the
//!   rename that does not replace (used by every writer of the workspace).
//! * [`recorder`] — [`recorder::Recorder`], the writer on its own thread behind a bounded queue whose
//!   producer side never blocks; overflow is counted and recorded.
//! * [`scan`] — a lenient linear scan of an MCAP file that stops at the first damage.
//! * [`recover`] — rewrites a truncated recording into a valid file.
//! * [`reader`] — [`reader::Session`], a whole recording decoded channel by channel.
//! * [`align`] — the aligned dataset for identification (uniform grid on host time, gap report).
//! * [`load`] — the one session loader of the analysis commands: MCAP or interchange CSV → rows.
//! * [`memory`] — refusing, from its length, a session file too large for the memory available.
//! * [`convert`] — simulated bench samples and interchange CSV rows to records, and back.
//! * [`inspect`] — the summary printed by `leg inspect`.
//! * [`perf`] — the recorder throughput benchmark and a paced synthetic recording.
//! * [`viewer`] — the channels a viewer draws without project code (the leg's frames and scene,
//!   events and faults as log lines, Foxglove schemas), derived from the records.

#![warn(missing_docs)]

pub mod align;
pub mod convert;
pub mod error;
pub mod info;
pub mod inspect;
pub mod load;
pub mod memory;
pub mod output;
pub mod perf;
pub mod reader;
pub mod record;
pub mod recorder;
pub mod recover;
pub mod scan;
pub mod schema;
pub mod viewer;
pub mod writer;

pub use error::RecorderError;
pub use info::SessionInfo;
pub use load::{LoadedSession, load_session};
pub use output::OutputError;
pub use reader::Session;
pub use record::Record;
pub use recorder::Recorder;
pub use writer::{SessionWriter, WriterOptions};
