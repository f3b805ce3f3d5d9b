//! CAN transports behind one trait: SLCAN over a serial port, an in-process virtual bus and SocketCAN.
//!
//! A transport is chosen by a spec string ([`CanSpec`]): `socketcan:can0`, `slcan:/dev/ttyACM0[@baud]`
//! or `virtual:NAME`, and opened with [`open`]. Every transport implements [`CanTransport`], whose
//! `send` and `recv` take `&self` so one task can receive while others send.

pub mod fd_stream;
pub mod frame;
pub mod slcan;
pub mod slcan_codec;
pub mod socketcan;
pub mod spec;
pub mod virtual_bus;

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;

pub use frame::{CanFrame, FrameError, ReceivedFrame};
pub use spec::CanSpec;

/// A boxed, sendable future (keeps [`CanTransport`] object-safe).
pub type BoxFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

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

/// A CAN interface: sends and receives classic frames. Both methods take `&self`; implementations
/// serialise senders among themselves and receivers among themselves, so sending never waits for a
/// pending receive.
pub trait CanTransport: Send + Sync {
    /// Queue one frame for transmission; resolves when it has been handed to the interface.
    fn send(&self, frame: CanFrame) -> BoxFuture<'_, Result<(), CanError>>;
    /// Queue several frames in order. Transports that can hand them to the interface in one
    /// operation (SLCAN: one write) override this; the default sends them one by one.
    fn send_batch<'a>(&'a self, frames: &'a [CanFrame]) -> BoxFuture<'a, Result<(), CanError>> {
        Box::pin(async move {
            for &f in frames {
                self.send(f).await?;
            }
            Ok(())
        })
    }
    /// The next received frame (cancel-safe: a cancelled call loses no frame).
    fn recv(&self) -> BoxFuture<'_, Result<ReceivedFrame, CanError>>;
    /// Human-readable description (the spec it was opened from).
    fn describe(&self) -> String;
}

/// Default CAN bit rate used when opening adapters (1 Mbit/s, the usual CANopen drive setting).
pub const DEFAULT_BITRATE: u32 = 1_000_000;

/// Open the transport a spec names.
pub async fn open(spec: &CanSpec) -> Result<Arc<dyn CanTransport>, CanError> {
    Ok(match spec {
        CanSpec::SocketCan { interface } => {
            Arc::new(socketcan::SocketCanTransport::open(interface)?)
        }
        CanSpec::Slcan { port, baud } => {
            Arc::new(slcan::SlcanTransport::open_serial(port, *baud, DEFAULT_BITRATE).await?)
        }
        CanSpec::Virtual { name } => Arc::new(virtual_bus::VirtualBus::join(name)),
    })
}
