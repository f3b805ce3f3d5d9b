//! The sensor-board serial link (IMU, both Hall encoders, current shunt).
//!
//! Layers, bottom up:
//! - [`cobs`]: byte stuffing so that 0x00 delimits frames and the receiver resynchronizes at the
//!   next delimiter after any damage;
//! - [`frame`]: the frame layout (version, sequence, board timestamp, payload, CRC-32C) and its
//!   encoder;
//! - [`decoder`]: the sans-IO streaming decoder with error, gap and resync counters;
//! - [`time_map`]: board time → host monotonic time (offset + drift, lower-envelope fit);
//! - [`link`]: the thin tokio(-serial) layer and the [`SensorBoardLink`] handle for the daemon.
//!
//! The protocol is specified in `docs/protocol-sensor-board.md`.

pub mod cobs;
pub mod decoder;
pub mod frame;
pub mod link;
pub mod time_map;

pub use decoder::{Decoder, DecoderStats};
pub use frame::{SensorFrame, SensorPayload, StatusFlags, encode_frame, encode_frame_vec};
pub use link::{
    LineState, LinkError, LinkStats, ReceivedSample, SensorBoardLink, SensorBoardReader,
};
pub use time_map::{TimeMapper, TimeMapperConfig};
