//! SocketCAN transport (Linux `AF_CAN`) over the `socketcan` crate's tokio socket.
//!
//! The socket is reached through [`RawCanSocket`], so the frame conversions and the transport are
//! unit-tested with a fake socket on machines without CAN interfaces.

use std::io;
use std::time::Instant;

use socketcan::{EmbeddedFrame, ExtendedId, Frame as _, Id, StandardId};

use super::error::CanError;
use super::frame::{CanFrame, ReceivedFrame};
use super::transport::{BoxFuture, CanTransport};

/// The operations the transport needs from a CAN socket.
pub trait RawCanSocket: Send + Sync + 'static {
    /// Write one frame.
    fn write(&self, frame: socketcan::CanFrame) -> BoxFuture<'_, io::Result<()>>;
    /// Read one frame.
    fn read(&self) -> BoxFuture<'_, io::Result<socketcan::CanFrame>>;
}

impl RawCanSocket for socketcan::tokio::CanSocket {
    fn write(&self, frame: socketcan::CanFrame) -> BoxFuture<'_, io::Result<()>> {
        Box::pin(self.write_frame(frame))
    }
    fn read(&self) -> BoxFuture<'_, io::Result<socketcan::CanFrame>> {
        Box::pin(self.read_frame())
    }
}

/// Convert a project frame to a `socketcan` frame.
pub fn to_socketcan(frame: &CanFrame) -> Result<socketcan::CanFrame, CanError> {
    let id: Id = if frame.is_extended() {
        ExtendedId::new(frame.id()).map(Id::Extended)
    } else {
        u16::try_from(frame.id())
            .ok()
            .and_then(StandardId::new)
            .map(Id::Standard)
    }
    .ok_or(CanError::Frame(super::frame::FrameError::IdOutOfRange {
        id: frame.id(),
        extended: frame.is_extended(),
    }))?;
    let out = if frame.is_remote() {
        socketcan::CanFrame::new_remote(id, usize::from(frame.dlc()))
    } else {
        socketcan::CanFrame::new(id, frame.data())
    };
    out.ok_or(CanError::Frame(super::frame::FrameError::TooLong(
        usize::from(frame.dlc()),
    )))
}

/// Convert a received `socketcan` frame; error frames (bus errors reported by the controller) give
/// `None`.
pub fn from_socketcan(frame: &socketcan::CanFrame) -> Option<CanFrame> {
    match frame {
        socketcan::CanFrame::Error(_) => None,
        socketcan::CanFrame::Remote(_) => {
            CanFrame::remote(frame.raw_id(), frame.is_extended(), frame.dlc() as u8).ok()
        }
        socketcan::CanFrame::Data(_) => {
            CanFrame::with_id(frame.raw_id(), frame.is_extended(), frame.data()).ok()
        }
    }
}

/// A CAN transport on a SocketCAN interface (or any [`RawCanSocket`]).
pub struct SocketCanTransport<S: RawCanSocket = socketcan::tokio::CanSocket> {
    name: String,
    sock: S,
}

impl SocketCanTransport {
    /// Open interface `iface` (e.g. `can0`).
    pub fn open(iface: &str) -> Result<Self, CanError> {
        let sock = socketcan::tokio::CanSocket::open(iface)
            .map_err(|e| CanError::io(format!("opening SocketCAN interface {iface}"), e))?;
        Ok(Self {
            name: format!("socketcan:{iface}"),
            sock,
        })
    }
}

impl<S: RawCanSocket> SocketCanTransport<S> {
    /// A transport on an arbitrary socket implementation.
    pub fn with_socket(name: String, sock: S) -> Self {
        Self { name, sock }
    }

    async fn recv_frame(&self) -> Result<ReceivedFrame, CanError> {
        loop {
            let raw = self
                .sock
                .read()
                .await
                .map_err(|e| CanError::io(format!("{}: reading", self.name), e))?;
            match from_socketcan(&raw) {
                Some(frame) => {
                    return Ok(ReceivedFrame {
                        frame,
                        host_time: Instant::now(),
                        device_time_ms: None,
                    });
                }
                None => tracing::warn!(link = %self.name, "CAN error frame received"),
            }
        }
    }
}

impl<S: RawCanSocket> CanTransport for SocketCanTransport<S> {
    fn send(&self, frame: CanFrame) -> BoxFuture<'_, Result<(), CanError>> {
        Box::pin(async move {
            let f = to_socketcan(&frame)?;
            self.sock
                .write(f)
                .await
                .map_err(|e| CanError::io(format!("{}: sending", self.name), e))
        })
    }

    fn recv(&self) -> BoxFuture<'_, Result<ReceivedFrame, CanError>> {
        Box::pin(self.recv_frame())
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use super::*;

    /// A fake socket: written frames are recorded; reads come from a script.
    #[derive(Default)]
    struct Fake {
        written: Mutex<Vec<socketcan::CanFrame>>,
        to_read: Mutex<Vec<socketcan::CanFrame>>,
    }

    impl RawCanSocket for Fake {
        fn write(&self, frame: socketcan::CanFrame) -> BoxFuture<'_, io::Result<()>> {
            self.written.lock().unwrap().push(frame);
            Box::pin(async { Ok(()) })
        }
        fn read(&self) -> BoxFuture<'_, io::Result<socketcan::CanFrame>> {
            let next = self.to_read.lock().unwrap().pop();
            Box::pin(async move {
                next.ok_or_else(|| io::Error::new(io::ErrorKind::UnexpectedEof, "script done"))
            })
        }
    }

    #[test]
    fn conversions_round_trip() {
        for f in [
            CanFrame::new(0x7FF, &[1, 2, 3]).unwrap(),
            CanFrame::with_id(0x1234_5678, true, &[9; 8]).unwrap(),
            CanFrame::remote(0x700, false, 1).unwrap(),
            CanFrame::remote(0x1F00_0000, true, 0).unwrap(),
        ] {
            let s = to_socketcan(&f).unwrap();
            assert_eq!(from_socketcan(&s), Some(f));
        }
    }

    #[tokio::test]
    async fn transport_sends_and_skips_error_frames() {
        let err = socketcan::CanFrame::Error(
            socketcan::CanErrorFrame::new_error(0x004, &[0; 8]).unwrap(),
        );
        let data = to_socketcan(&CanFrame::new(0x181, &[7]).unwrap()).unwrap();
        let fake = Fake {
            to_read: Mutex::new(vec![data, err]),
            ..Default::default()
        };
        let t = SocketCanTransport::with_socket("fake".into(), fake);
        t.send(CanFrame::new(0x201, &[1, 2]).unwrap())
            .await
            .unwrap();
        let got = t.recv().await.unwrap();
        assert_eq!(got.frame, CanFrame::new(0x181, &[7]).unwrap());
        assert!(
            t.recv().await.is_err(),
            "end of script surfaces as an I/O error"
        );
        let w = t.sock.written.lock().unwrap();
        assert_eq!(w.len(), 1);
        assert_eq!(
            from_socketcan(&w[0]),
            Some(CanFrame::new(0x201, &[1, 2]).unwrap())
        );
    }
}
