//! Mocked devices driven by the simulated bench ([`leg_estimator::bench::Bench`]), reached through the
//! same transports and driver code as the real devices: a CiA 402 drive node on any
//! [`leg_drivers::can::CanTransport`] ([`drive`]) and the sensor board on a pseudo-terminal
//! ([`sensor_board`]).
//!
//! They live in their own crate so that `leg-drivers` does not depend on the physics crate: only what
//! puts a simulated plant behind the drivers (the daemon's simulated bench, the tests) needs both.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod drive;
pub mod sensor_board;

pub use drive::MockDrive;
pub use sensor_board::MockSensorBoard;
