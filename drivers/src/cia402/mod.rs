//! CiA 402 drive profile: the power state machine through controlword/statusword, object indices,
//! torque scaling, and an async [`drive::Drive`] on top of the CANopen master.

pub mod device;
pub mod drive;
pub mod objects;
pub mod scaling;
pub mod state;

pub use state::{Command, State};
