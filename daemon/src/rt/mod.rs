//! Real-time support for the control thread: the monotonic clock and absolute sleeps
//! ([`clock`]), the deadline grid that never drifts and skips missed cycles ([`grid`]), process
//! set-up for real-time scheduling ([`sched`]), the CPU wake-up latency limit held during a
//! session ([`cpu_latency`], on the session's own CPUs through [`resume_latency`]), cycle-timing statistics ([`timing`]) and the marker of the cycle that
//! the allocation test watches ([`region`]).

pub mod clock;
pub mod cpu_latency;
pub mod grid;
pub mod region;
pub mod resume_latency;
pub mod sched;
pub mod timing;
