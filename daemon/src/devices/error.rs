//! Why the devices could not be brought up.

/// Errors bringing the devices up.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// A device choice is invalid.
    #[error("device configuration: {0}")]
    Config(String),
    /// The simulated bench could not start.
    #[error("simulated bench: {0}")]
    Sim(String),
    /// The CAN link could not be opened.
    #[error("opening the drive's CAN link {spec}: {cause}")]
    Can {
        /// The spec.
        spec: String,
        /// Cause (part of the message).
        cause: leg_drivers::can::CanError,
    },
    /// The sensor board could not be opened.
    #[error(transparent)]
    Board(#[from] leg_drivers::sensor_board::link::LinkError),
    /// The drive did not come up.
    #[error("drive start-up: {0}")]
    Drive(leg_drivers::cia402::drive::DriveError),
}

impl From<leg_drivers::cia402::drive::DriveError> for DeviceError {
    fn from(e: leg_drivers::cia402::drive::DriveError) -> Self {
        Self::Drive(e)
    }
}
