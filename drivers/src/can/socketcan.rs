//! SocketCAN transport (Linux `AF_CAN`) over the `socketcan` crate's tokio socket.
//!
//! The socket is reached through [`RawCanSocket`], so the frame conversions and the transport are
//! unit-tested with a fake socket on machines without CAN interfaces.
//!
//! The transport asks the kernel for the controller's error frames ([`ERROR_FILTER`]): bus-off and
//! error-passive end the link with [`CanError::Bus`] (the CANopen master then reports the link
//! down, which a session treats as a fault); other reports are counted and logged (the first, then
//! every hundredth).

use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use socketcan::{EmbeddedFrame, ExtendedId, Frame as _, Id, StandardId};

use super::bus_error::{BusCondition, ERROR_FILTER, judge};
use super::error::CanError;
use super::frame::{CanFrame, ReceivedFrame};
use super::transport::{BoxFuture, CanTransport};

/// The operations the transport needs from a CAN socket.
pub trait RawCanSocket: Send + Sync + 'static {
    /// Write one frame.
    fn write(&self, frame: socketcan::CanFrame) -> BoxFuture<'_, io::Result<()>>;
    /// Read one frame.
    fn read(&self) -> BoxFuture<'_, io::Result<socketcan::CanFrame>>;
    /// Ask for the controller's error frames of the classes in `mask` (`CAN_ERR_*`).
    fn set_error_filter(&self, mask: u32) -> io::Result<()>;
}

impl RawCanSocket for socketcan::tokio::CanSocket {
    fn set_error_filter(&self, mask: u32) -> io::Result<()> {
        socketcan::SocketOptions::set_error_filter(self, mask)
    }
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
    /// Error frames received that did not end the link.
    degraded: AtomicU64,
}

impl SocketCanTransport {
    /// Open interface `iface` (e.g. `can0`), with the error filter set.
    pub fn open(iface: &str) -> Result<Self, CanError> {
        let sock = socketcan::tokio::CanSocket::open(iface)
            .map_err(|e| CanError::io(format!("opening SocketCAN interface {iface}"), e))?;
        Self::with_socket(format!("socketcan:{iface}"), sock)
    }
}

impl<S: RawCanSocket> SocketCanTransport<S> {
    /// A transport on an arbitrary socket implementation; sets its error filter.
    pub fn with_socket(name: String, sock: S) -> Result<Self, CanError> {
        sock.set_error_filter(ERROR_FILTER)
            .map_err(|e| CanError::io(format!("{name}: setting the error filter"), e))?;
        Ok(Self {
            name,
            sock,
            degraded: AtomicU64::new(0),
        })
    }

    /// Error frames received so far that did not end the link.
    pub fn degraded_reports(&self) -> u64 {
        self.degraded.load(Ordering::Relaxed)
    }

    async fn recv_frame(&self) -> Result<ReceivedFrame, CanError> {
        loop {
            let raw = self
                .sock
                .read()
                .await
                .map_err(|e| CanError::io(format!("{}: reading", self.name), e))?;
            if let socketcan::CanFrame::Error(e) = raw {
                match judge(&e.into_error()) {
                    BusCondition::Fatal(condition) => {
                        return Err(CanError::Bus {
                            link: self.name.clone(),
                            condition,
                        });
                    }
                    BusCondition::Degraded(what) => {
                        let n = self.degraded.fetch_add(1, Ordering::Relaxed);
                        if n.is_multiple_of(100) {
                            tracing::warn!(link = %self.name, "CAN controller reports {what} ({} so far)", n + 1);
                        }
                    }
                }
                continue;
            }
            if let Some(frame) = from_socketcan(&raw) {
                return Ok(ReceivedFrame {
                    frame,
                    host_time: Instant::now(),
                    device_time_ms: None,
                });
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
        filter: Mutex<Option<u32>>,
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
        fn set_error_filter(&self, mask: u32) -> io::Result<()> {
            *self.filter.lock().unwrap() = Some(mask);
            Ok(())
        }
    }

    fn error_frame(class: u32, data1: u8) -> socketcan::CanFrame {
        socketcan::CanFrame::Error(
            socketcan::CanErrorFrame::new_error(class, &[0, data1, 0, 0, 0, 0, 0, 0]).unwrap(),
        )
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
        // A controller at warning level: counted, not the end of the link.
        let err = error_frame(
            libc::CAN_ERR_CRTL,
            (libc::CAN_ERR_CRTL_RX_WARNING | libc::CAN_ERR_CRTL_TX_WARNING) as u8,
        );
        let data = to_socketcan(&CanFrame::new(0x181, &[7]).unwrap()).unwrap();
        let fake = Fake {
            to_read: Mutex::new(vec![data, err]),
            ..Default::default()
        };
        let t = SocketCanTransport::with_socket("fake".into(), fake).unwrap();
        assert_eq!(*t.sock.filter.lock().unwrap(), Some(ERROR_FILTER));
        t.send(CanFrame::new(0x201, &[1, 2]).unwrap())
            .await
            .unwrap();
        let got = t.recv().await.unwrap();
        assert_eq!(got.frame, CanFrame::new(0x181, &[7]).unwrap());
        assert_eq!(t.degraded_reports(), 1);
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

    #[tokio::test]
    async fn bus_off_and_error_passive_end_the_link_with_the_condition() {
        for (frame, what) in [
            (error_frame(libc::CAN_ERR_BUSOFF, 0), "bus-off"),
            (
                error_frame(libc::CAN_ERR_CRTL, libc::CAN_ERR_CRTL_TX_PASSIVE as u8),
                "error-passive",
            ),
        ] {
            let data = to_socketcan(&CanFrame::new(0x181, &[7]).unwrap()).unwrap();
            // Read order: the data frame, then the error frame (the script pops from its end).
            let fake = Fake {
                to_read: Mutex::new(vec![frame, data]),
                ..Default::default()
            };
            let t = SocketCanTransport::with_socket("can0".into(), fake).unwrap();
            assert!(t.recv().await.is_ok());
            match t.recv().await {
                Err(CanError::Bus { link, condition }) => {
                    assert_eq!(link, "can0");
                    assert!(condition.starts_with(what), "{condition}");
                }
                other => panic!("{what}: {other:?}"),
            }
        }
    }
}
