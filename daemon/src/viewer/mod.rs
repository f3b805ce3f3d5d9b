//! The live view: an opt-in Foxglove WebSocket endpoint (the Foxglove SDK's server) that viewers
//! on any machine connect to, publishing a session's channels decimated to 100 Hz plus the leg's
//! frames, scene and log lines (`leg_recorder::viewer`), on the same topics and schemas as the
//! recording, so one layout (`configs/foxglove/leg.json`) serves both.
//!
//! * [`address`] — the `--foxglove` value: a port (loopback) or HOST:PORT; whether it leaves the
//!   machine.
//! * [`endpoint`] — [`FoxgloveEndpoint`]: the server on a runtime thread of its own and the
//!   publisher thread, which turns records into channel messages.
//! * [`tap`] — [`ViewerTap`]: the session's records, decimated, handed to the publisher through a
//!   bounded queue that never blocks (a `leg_recorder::recorder::RecordTap`).
//!
//! Nothing runs on the control thread: the tap sees the records the logger and the session thread
//! queue for the recorder. A slow or vanished viewer fills only its own queue inside the server,
//! whose oldest messages are then dropped.

pub mod address;
pub mod endpoint;
pub mod tap;

pub use address::parse_endpoint;
pub use endpoint::{FoxgloveEndpoint, ViewerError};
pub use tap::{EndpointStats, ViewerTap};
