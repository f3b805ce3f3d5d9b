//! Device drivers of the bench: CAN transports with a CANopen CiA 402 master for the knee drive, the
//! sensor-board serial link, and pseudo-terminal helpers. The mocked devices driven by the simulated
//! bench are the `leg-mock-devices` crate (`drivers/mock`), so that this crate needs no physics.
//!
//! Protocols are sans-IO state machines (pure functions of bytes/frames and time); the async drivers
//! around them are thin.

#![warn(missing_docs)]

pub mod can;
pub mod canopen;
pub mod cia402;
pub mod pty;
pub mod sensor_board;
