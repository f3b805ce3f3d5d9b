//! SLCAN transport: the Lawicel ASCII protocol over a serial port (`fd_stream::open_serial`) or any byte stream.
//!
//! Opening sends `C` (close), `S<n>` (bit rate) and `O` (open) and waits briefly for each reply.
//! Acknowledging adapters answer CR (BEL on error); peers such as python-can's `slcan` interface
//! answer nothing, which is accepted after a short wait. Received acknowledgements and BEL replies
//! are counted in [`SlcanStats`], never waited for during operation, so sending is never blocked on
//! a silent peer.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt, ReadHalf, WriteHalf};
use tokio::sync::Mutex;

use super::error::CanError;
use super::fd_stream::FdStream;
use super::frame::{CanFrame, ReceivedFrame};
use super::slcan_codec::{SlcanDecoder, SlcanEvent, bitrate_code, encode_frame};
use super::transport::{BoxFuture, CanTransport};

/// How long to wait for an adapter's reply to a set-up command before assuming a silent peer.
pub const SETUP_REPLY_WAIT: Duration = Duration::from_millis(100);

/// A byte stream the transport can run on.
pub trait SlcanStream: AsyncRead + AsyncWrite + Send + 'static {}
impl<T: AsyncRead + AsyncWrite + Send + 'static> SlcanStream for T {}

/// Counters of what the SLCAN link saw besides frames.
#[derive(Debug, Default)]
pub struct SlcanStats {
    /// Bare-CR acknowledgements.
    pub acks: AtomicU64,
    /// `z`/`Z` transmit acknowledgements.
    pub transmit_acks: AtomicU64,
    /// BEL error replies.
    pub errors: AtomicU64,
    /// Undecodable lines.
    pub invalid_lines: AtomicU64,
    /// Other command lines from the peer (ignored).
    pub other_lines: AtomicU64,
    /// Frames received.
    pub frames_rx: AtomicU64,
    /// Frames sent.
    pub frames_tx: AtomicU64,
}

/// What the set-up handshake learned about the other end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerKind {
    /// It acknowledged the open command.
    Acknowledging,
    /// It sent nothing back (e.g. python-can's `slcan`).
    Silent,
}

struct RxState<S> {
    reader: ReadHalf<S>,
    decoder: SlcanDecoder,
    queue: VecDeque<ReceivedFrame>,
    buf: Box<[u8; 256]>,
}

/// An SLCAN link on a byte stream.
pub struct SlcanTransport<S: SlcanStream> {
    name: String,
    tx: Mutex<(WriteHalf<S>, Vec<u8>)>,
    rx: Mutex<RxState<S>>,
    stats: Arc<SlcanStats>,
    peer: PeerKind,
}

impl SlcanTransport<FdStream> {
    /// Open a serial port at `baud` and bring the channel up at CAN `bitrate`.
    pub async fn open_serial(port: &str, baud: u32, bitrate: u32) -> Result<Self, CanError> {
        let stream = super::fd_stream::open_serial(tokio_serial::new(port, baud)).map_err(|e| {
            CanError::io(
                format!("opening serial port {port}"),
                std::io::Error::other(e),
            )
        })?;
        Self::open_stream(stream, format!("slcan:{port}@{baud}"), bitrate).await
    }
}

impl<S: SlcanStream> SlcanTransport<S> {
    /// Run SLCAN on an already open byte stream, performing the set-up handshake.
    pub async fn open_stream(stream: S, name: String, bitrate: u32) -> Result<Self, CanError> {
        let t = Self::without_setup(stream, name);
        let _ = t.command("C", true).await?; // closing an already closed channel may be refused
        match bitrate_code(bitrate) {
            Some(code) => {
                t.command(&format!("S{code}"), false).await?;
            }
            None => {
                return Err(CanError::Spec {
                    spec: t.name.clone(),
                    reason: format!("CAN bit rate {bitrate} has no SLCAN code"),
                });
            }
        }
        let peer = t.command("O", false).await?;
        Ok(Self { peer, ..t })
    }

    /// Run SLCAN on a stream without sending any set-up command (the device side of a link, e.g. a
    /// mocked node behind a pty, which receives the commands rather than sending them).
    pub fn without_setup(stream: S, name: String) -> Self {
        let (reader, writer) = tokio::io::split(stream);
        Self {
            name,
            tx: Mutex::new((writer, Vec::with_capacity(32))),
            rx: Mutex::new(RxState {
                reader,
                decoder: SlcanDecoder::new(),
                queue: VecDeque::new(),
                buf: Box::new([0; 256]),
            }),
            stats: Arc::new(SlcanStats::default()),
            peer: PeerKind::Silent,
        }
    }

    /// Counters of acknowledgements, errors and frames.
    pub fn stats(&self) -> Arc<SlcanStats> {
        self.stats.clone()
    }

    /// What the handshake learned about the peer.
    pub fn peer(&self) -> PeerKind {
        self.peer
    }

    /// Send a command line and wait up to [`SETUP_REPLY_WAIT`] for CR or BEL. A BEL is an error
    /// unless `refusal_ok`; no reply means a silent peer.
    async fn command(&self, cmd: &str, refusal_ok: bool) -> Result<PeerKind, CanError> {
        {
            let mut tx = self.tx.lock().await;
            let w = &mut tx.0;
            w.write_all(cmd.as_bytes())
                .await
                .map_err(|e| CanError::io(format!("{}: writing {cmd:?}", self.name), e))?;
            w.write_all(b"\r")
                .await
                .map_err(|e| CanError::io(format!("{}: writing {cmd:?}", self.name), e))?;
            w.flush()
                .await
                .map_err(|e| CanError::io(format!("{}: flushing", self.name), e))?;
        }
        let deadline = Instant::now() + SETUP_REPLY_WAIT;
        let mut rx = self.rx.lock().await;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(PeerKind::Silent);
            }
            let n = match tokio::time::timeout(left, read_some(&mut rx, &self.name)).await {
                Err(_) => return Ok(PeerKind::Silent),
                Ok(r) => r?,
            };
            let mut reply = None;
            for i in 0..n {
                let b = rx.buf[i];
                match rx.decoder.push(b) {
                    Some(SlcanEvent::Ack) => {
                        self.stats.acks.fetch_add(1, Ordering::Relaxed);
                        reply.get_or_insert(true);
                    }
                    Some(SlcanEvent::Error) => {
                        self.stats.errors.fetch_add(1, Ordering::Relaxed);
                        reply.get_or_insert(false);
                    }
                    Some(ev) => self.note(ev, &mut rx.queue),
                    None => {}
                }
            }
            match reply {
                Some(true) => return Ok(PeerKind::Acknowledging),
                Some(false) if refusal_ok => return Ok(PeerKind::Acknowledging),
                Some(false) => {
                    return Err(CanError::AdapterRefused {
                        port: self.name.clone(),
                        command: cmd.to_string(),
                    });
                }
                None => {}
            }
        }
    }

    fn note(&self, ev: SlcanEvent, queue: &mut VecDeque<ReceivedFrame>) {
        let s = &self.stats;
        match ev {
            SlcanEvent::Frame {
                frame,
                timestamp_ms,
            } => {
                s.frames_rx.fetch_add(1, Ordering::Relaxed);
                queue.push_back(ReceivedFrame {
                    frame,
                    host_time: Instant::now(),
                    device_time_ms: timestamp_ms,
                });
            }
            SlcanEvent::Ack => {
                s.acks.fetch_add(1, Ordering::Relaxed);
            }
            SlcanEvent::TransmitAck => {
                s.transmit_acks.fetch_add(1, Ordering::Relaxed);
            }
            SlcanEvent::Error => {
                s.errors.fetch_add(1, Ordering::Relaxed);
                tracing::debug!(link = %self.name, "SLCAN peer replied BEL");
            }
            SlcanEvent::Other(line) => {
                s.other_lines.fetch_add(1, Ordering::Relaxed);
                tracing::trace!(link = %self.name, %line, "SLCAN command line from peer ignored");
            }
            SlcanEvent::Invalid(why) => {
                s.invalid_lines.fetch_add(1, Ordering::Relaxed);
                tracing::debug!(link = %self.name, ?why, "undecodable SLCAN line");
            }
        }
    }

    async fn send_frame(&self, frame: CanFrame) -> Result<(), CanError> {
        self.send_frames(std::slice::from_ref(&frame)).await
    }

    /// Encode `frames` into one buffer and write it at once (one system call for a batch).
    async fn send_frames(&self, frames: &[CanFrame]) -> Result<(), CanError> {
        let mut tx = self.tx.lock().await;
        let (w, buf) = &mut *tx;
        buf.clear();
        for f in frames {
            encode_frame(f, buf);
        }
        w.write_all(buf)
            .await
            .map_err(|e| CanError::io(format!("{}: sending frame", self.name), e))?;
        // For a stream that buffers. The serial ports are `FdStream`s, whose flush does nothing
        // (tokio-serial's was `tcdrain`, which blocked the runtime until the UART was empty).
        w.flush()
            .await
            .map_err(|e| CanError::io(format!("{}: flushing", self.name), e))?;
        self.stats
            .frames_tx
            .fetch_add(frames.len() as u64, Ordering::Relaxed);
        Ok(())
    }

    async fn recv_frame(&self) -> Result<ReceivedFrame, CanError> {
        let mut rx = self.rx.lock().await;
        loop {
            if let Some(f) = rx.queue.pop_front() {
                return Ok(f);
            }
            let n = read_some(&mut rx, &self.name).await?;
            let st = &mut *rx;
            for &b in &st.buf[..n] {
                if let Some(ev) = st.decoder.push(b) {
                    self.note(ev, &mut st.queue);
                }
            }
        }
    }
}

async fn read_some<S: SlcanStream>(rx: &mut RxState<S>, name: &str) -> Result<usize, CanError> {
    let st = &mut *rx;
    let n = st
        .reader
        .read(&mut st.buf[..])
        .await
        .map_err(|e| CanError::io(format!("{name}: reading"), e))?;
    if n == 0 {
        return Err(CanError::Closed(name.to_string()));
    }
    Ok(n)
}

impl<S: SlcanStream> CanTransport for SlcanTransport<S> {
    fn send(&self, frame: CanFrame) -> BoxFuture<'_, Result<(), CanError>> {
        Box::pin(self.send_frame(frame))
    }

    fn send_batch<'a>(&'a self, frames: &'a [CanFrame]) -> BoxFuture<'a, Result<(), CanError>> {
        Box::pin(self.send_frames(frames))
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
    use tokio::io::{AsyncReadExt, AsyncWriteExt, duplex};

    use super::*;

    #[tokio::test]
    async fn handshake_with_an_acknowledging_adapter() {
        let (a, mut b) = duplex(1024);
        let adapter = tokio::spawn(async move {
            let mut seen = Vec::new();
            let mut buf = [0u8; 64];
            while seen.iter().filter(|&&c| c == b'\r').count() < 3 {
                let n = b.read(&mut buf).await.unwrap();
                for &c in &buf[..n] {
                    seen.push(c);
                    if c == b'\r' {
                        b.write_all(b"\r").await.unwrap();
                    }
                }
            }
            b.write_all(b"z\rt1232BEEF\r").await.unwrap();
            (seen, b)
        });
        let t = SlcanTransport::open_stream(a, "test".into(), 500_000)
            .await
            .unwrap();
        assert_eq!(t.peer(), PeerKind::Acknowledging);
        let (seen, _b) = adapter.await.unwrap();
        assert_eq!(seen, b"C\rS6\rO\r");
        let f = t.recv().await.unwrap();
        assert_eq!(f.frame, CanFrame::new(0x123, &[0xBE, 0xEF]).unwrap());
        assert!(t.stats().transmit_acks.load(Ordering::Relaxed) >= 1);
    }

    #[tokio::test]
    async fn handshake_with_a_silent_peer_and_frames_both_ways() {
        let (a, mut b) = duplex(1024);
        let t = SlcanTransport::open_stream(a, "test".into(), 1_000_000)
            .await
            .unwrap();
        assert_eq!(t.peer(), PeerKind::Silent);
        t.send(CanFrame::new(0x80, &[]).unwrap()).await.unwrap();
        let mut buf = vec![0u8; 64];
        let mut got = Vec::new();
        while !got.ends_with(b"t0800\r") {
            let n = b.read(&mut buf).await.unwrap();
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, b"C\rS8\rO\rt0800\r");
        b.write_all(b"t7051").await.unwrap();
        b.write_all(b"05\r").await.unwrap();
        let f = t.recv().await.unwrap();
        assert_eq!(f.frame, CanFrame::new(0x705, &[0x05]).unwrap());
    }

    #[tokio::test]
    async fn a_refused_open_is_an_error_naming_the_command() {
        let (a, mut b) = duplex(1024);
        tokio::spawn(async move {
            let mut buf = [0u8; 64];
            while let Ok(n) = b.read(&mut buf).await {
                if n == 0 {
                    break;
                }
                for &c in &buf[..n] {
                    if c == b'\r' && b.write_all(b"\x07").await.is_err() {
                        return;
                    }
                }
            }
        });
        let e = SlcanTransport::open_stream(a, "test".into(), 1_000_000)
            .await
            .err()
            .unwrap();
        assert!(e.to_string().contains("\"S8\""), "{e}");
    }

    /// A stream that counts the writes and the flushes made to it.
    struct CountingWrites {
        inner: tokio::io::DuplexStream,
        writes: Arc<AtomicU64>,
        flushes: Arc<AtomicU64>,
    }

    impl AsyncRead for CountingWrites {
        fn poll_read(
            mut self: std::pin::Pin<&mut Self>,
            cx: &mut std::task::Context<'_>,
            buf: &mut tokio::io::ReadBuf<'_>,
        ) -> std::task::Poll<std::io::Result<()>> {
            std::pin::Pin::new(&mut self.inner).poll_read(cx, buf)
        }
    }

    impl AsyncWrite for CountingWrites {
        fn poll_write(
            mut self: std::pin::Pin<&mut Self>,
            cx: &mut std::task::Context<'_>,
            buf: &[u8],
        ) -> std::task::Poll<std::io::Result<usize>> {
            self.writes.fetch_add(1, Ordering::Relaxed);
            std::pin::Pin::new(&mut self.inner).poll_write(cx, buf)
        }
        fn poll_flush(
            mut self: std::pin::Pin<&mut Self>,
            cx: &mut std::task::Context<'_>,
        ) -> std::task::Poll<std::io::Result<()>> {
            self.flushes.fetch_add(1, Ordering::Relaxed);
            std::pin::Pin::new(&mut self.inner).poll_flush(cx)
        }
        fn poll_shutdown(
            mut self: std::pin::Pin<&mut Self>,
            cx: &mut std::task::Context<'_>,
        ) -> std::task::Poll<std::io::Result<()>> {
            std::pin::Pin::new(&mut self.inner).poll_shutdown(cx)
        }
    }

    #[tokio::test]
    async fn a_batch_is_one_write_with_the_frames_in_order() {
        let (a, mut b) = duplex(1024);
        let writes = Arc::new(AtomicU64::new(0));
        let flushes = Arc::new(AtomicU64::new(0));
        let t = SlcanTransport::without_setup(
            CountingWrites {
                inner: a,
                writes: writes.clone(),
                flushes: flushes.clone(),
            },
            "x".into(),
        );
        let frames = [
            CanFrame::new(0x201, &[0x0F, 0x00, 0x34, 0x12]).unwrap(),
            CanFrame::new(0x80, &[]).unwrap(),
        ];
        t.send_batch(&frames).await.unwrap();
        assert_eq!(writes.load(Ordering::Relaxed), 1);
        // Flushed once, for streams that buffer (a serial port's `FdStream` flush does nothing).
        assert_eq!(flushes.load(Ordering::Relaxed), 1);
        assert_eq!(t.stats().frames_tx.load(Ordering::Relaxed), 2);
        let want = b"t20140F003412\rt0800\r";
        let mut got = vec![0u8; want.len()];
        b.read_exact(&mut got).await.unwrap();
        assert_eq!(&got[..], &want[..]);
    }

    #[tokio::test]
    async fn closed_stream_is_reported() {
        let (a, b) = duplex(64);
        let t = SlcanTransport::without_setup(a, "x".into());
        drop(b);
        assert!(matches!(t.recv().await, Err(CanError::Closed(_))));
    }
}
