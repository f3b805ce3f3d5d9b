//! Mocked devices driven by the simulated bench ([`leg_estimator::bench::Bench`]), reached through the
//! same transports and driver code as the real devices.

pub mod drive;
pub mod sensor_board;
