//! Errors of the CAN transports.

use super::frame::FrameError;

/// Errors of the CAN transports.
#[derive(Debug, thiserror::Error)]
pub enum CanError {
    /// An I/O error on the underlying device, with what was being done.
    #[error("{context}: {cause}")]
    Io {
        /// What the transport was doing.
        context: String,
        /// The I/O error (part of the message, so not also reported as a source).
        cause: std::io::Error,
    },
    /// The other end closed the link (serial port hung up, bus dropped).
    #[error("CAN link {0} closed")]
    Closed(String),
    /// A malformed spec string.
    #[error("invalid CAN spec {spec:?}: {reason}")]
    Spec {
        /// The spec string.
        spec: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The SLCAN adapter refused a set-up command (replied BEL).
    #[error("SLCAN adapter on {port} refused command {command:?}")]
    AdapterRefused {
        /// Serial port.
        port: String,
        /// The refused command.
        command: String,
    },
    /// A frame that cannot be represented on this transport.
    #[error("frame not representable: {0}")]
    Frame(#[from] FrameError),
    /// The CAN controller reported a condition that ends the link (bus-off, error-passive).
    #[error("{link}: CAN controller {condition}")]
    Bus {
        /// The link.
        link: String,
        /// What the controller reported.
        condition: String,
    },
}

impl CanError {
    /// An [`CanError::Io`] with context.
    pub fn io(context: impl Into<String>, cause: std::io::Error) -> Self {
        Self::Io {
            context: context.into(),
            cause,
        }
    }
}
