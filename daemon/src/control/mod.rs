//! The control cycle of an experiment, independent of how the devices are reached.
//!
//! [`links`] defines what the cycle needs from the drive and the sensor board (implemented over the
//! drivers crate for real and simulated devices, and by in-process fakes in tests); [`cycle`] is the
//! loop itself: absolute deadlines, latest feedback, safety layer, command, records.

pub mod cycle;
pub mod links;
