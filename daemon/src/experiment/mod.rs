//! Excitation experiments: the TOML specification ([`spec`]), reference signals with analytic
//! derivatives ([`signal`]), the knee controller that turns a reference into a torque request
//! ([`control`]) and the pre-flight simulation that refuses experiments which would break the rig's
//! limits ([`preflight`]).

pub mod control;
pub mod design;
pub mod preflight;
pub mod signal;
pub mod spec;

pub use spec::ExperimentSpec;
