//! CAN transports behind one trait: SLCAN over a serial port, an in-process virtual bus and SocketCAN.
//!
//! A transport is chosen by a spec string ([`CanSpec`]): `socketcan:can0`, `slcan:/dev/ttyACM0[@baud]`
//! or `virtual:NAME`, and opened with [`open`]. Every transport implements [`CanTransport`], whose
//! `send` and `recv` take `&self` so one task can receive while others send.

pub mod bus_error;
mod error;
pub mod fd_stream;
pub mod frame;
pub mod slcan;
pub mod slcan_codec;
pub mod socketcan;
pub mod spec;
mod transport;
pub mod virtual_bus;

use std::sync::Arc;

pub use error::CanError;
pub use frame::{CanFrame, FrameError, ReceivedFrame};
pub use spec::CanSpec;
pub use transport::{BoxFuture, CanTransport};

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
