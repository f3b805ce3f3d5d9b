//! Real-time support for the control thread: the monotonic clock and absolute sleeps
//! ([`clock`]), the deadline grid that never drifts and skips missed cycles ([`grid`]), process
//! set-up for real-time scheduling ([`sched`]) and cycle-timing statistics ([`timing`]).

pub mod clock;
pub mod grid;
pub mod sched;
pub mod timing;
