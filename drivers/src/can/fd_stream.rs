//! A non-blocking tokio stream over a raw file descriptor: the host side of a serial port (an SLCAN
//! adapter, the sensor board; opened by [`open_serial`]) and the controller side of a pty pair (the
//! mocked devices), so both speak through the same stream-based code.
//!
//! Why not `tokio_serial::SerialStream` for the host's ports: its `flush` is `tcdrain`, a system
//! call that blocks the whole I/O runtime until the UART has sent everything, and its reads cost one
//! extra `read` per wake-up (the one that returns `EAGAIN`). [`FdStream`] has a no-op flush (nothing
//! is buffered in user space: a write returns once the kernel holds the bytes) and, as tokio's own
//! sockets do, takes a short read as "drained" and clears the readiness without asking again.
//!
//! **Registered for reading only.** A terminal signals "writable" again every time the other side
//! reads from it, and tokio's epoll is edge-triggered: registered for writing too, the I/O thread
//! was woken once per frame the device read, with nothing to do (seen in a scheduler trace of the
//! simulated bench, 2026-12-13). A write is tried directly instead; if the kernel's buffer is full
//! (the device has stopped reading) it is retried every [`WRITE_RETRY`].

use std::future::Future;
use std::io;
use std::os::fd::{AsRawFd, OwnedFd};
use std::pin::Pin;
use std::task::{Context, Poll, ready};
use std::time::Duration;

use tokio::io::Interest;
use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// How long a write waits before trying again when the kernel's output buffer is full.
pub const WRITE_RETRY: Duration = Duration::from_millis(1);

/// An async byte stream over a file descriptor (set to non-blocking mode on creation).
#[derive(Debug)]
pub struct FdStream {
    fd: AsyncFd<OwnedFd>,
    /// Set while a write waits for room in a full output buffer (rare: the device stopped
    /// reading), so allocated per wait rather than kept.
    retry: Option<Pin<Box<tokio::time::Sleep>>>,
    /// A serial port opened with exclusive access: released when the stream is dropped.
    exclusive: bool,
}

impl FdStream {
    /// Wrap `fd`; must be called within a tokio runtime.
    pub fn new(fd: OwnedFd) -> io::Result<Self> {
        use nix::fcntl::{FcntlArg, OFlag, fcntl};
        let flags = fcntl(&fd, FcntlArg::F_GETFL).map_err(io::Error::from)?;
        let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
        fcntl(&fd, FcntlArg::F_SETFL(flags)).map_err(io::Error::from)?;
        // SAFETY: an `OwnedFd` is a valid open descriptor that stays open, referring to the same file,
        // for as long as the `AsyncFd` owns it, and `as_raw_fd` always returns that descriptor.
        let fd = unsafe { AsyncFd::register_with_interest(fd, Interest::READABLE) }
            .map_err(io::Error::from)?;
        Ok(Self {
            fd,
            retry: None,
            exclusive: false,
        })
    }
}

/// Open the serial port `port` as `builder` configures it (baud rate, framing; `serialport`, through
/// tokio-serial's re-export, sets the terminal attributes and takes exclusive access) and drive it
/// with an [`FdStream`]. Must be called within a tokio runtime.
pub fn open_serial(
    builder: tokio_serial::SerialPortBuilder,
) -> Result<FdStream, tokio_serial::Error> {
    use std::os::fd::{FromRawFd, IntoRawFd};
    let tty = builder.open_native()?;
    // SAFETY: `into_raw_fd` hands over the open descriptor of the port without closing it; nothing
    // else owns it afterwards.
    let fd = unsafe { OwnedFd::from_raw_fd(tty.into_raw_fd()) };
    let mut s = FdStream::new(fd)?;
    // `serialport` took exclusive access (TIOCEXCL); its own close would release it, ours must.
    s.exclusive = true;
    Ok(s)
}

impl Drop for FdStream {
    fn drop(&mut self) {
        if self.exclusive {
            // SAFETY: an ioctl without arguments on the open descriptor the stream owns.
            unsafe { libc::ioctl(self.fd.as_raw_fd(), libc::TIOCNXCL) };
        }
    }
}

impl AsyncRead for FdStream {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        loop {
            let mut guard = ready!(self.fd.poll_read_ready(cx))?;
            let unfilled = buf.initialize_unfilled();
            match guard.try_io(|inner| {
                nix::unistd::read(inner.get_ref(), unfilled).map_err(io::Error::from)
            }) {
                Ok(Ok(n)) => {
                    // Fewer bytes than asked for: the kernel's buffer is empty now. Clear the
                    // readiness instead of finding that out with a read that fails with EAGAIN
                    // (the reactor sets it again on the next edge, which a later arrival makes).
                    if n > 0 && n < unfilled.len() {
                        guard.clear_ready();
                    }
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                // A pty whose other side is closed reports EIO: that is end of stream.
                Ok(Err(e)) if e.raw_os_error() == Some(libc::EIO) => return Poll::Ready(Ok(())),
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => continue,
            }
        }
    }
}

impl AsyncWrite for FdStream {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        loop {
            if let Some(wait) = this.retry.as_mut() {
                ready!(wait.as_mut().poll(cx));
                this.retry = None;
            }
            match nix::unistd::write(this.fd.get_ref(), buf).map_err(io::Error::from) {
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    this.retry = Some(Box::pin(tokio::time::sleep(WRITE_RETRY)));
                }
                r => return Poll::Ready(r),
            }
        }
    }

    /// Nothing to flush: [`poll_write`](AsyncWrite::poll_write) hands the bytes to the kernel.
    /// (No `tcdrain`: waiting for the UART would block the runtime.)
    fn poll_flush(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }

    fn poll_shutdown(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}
