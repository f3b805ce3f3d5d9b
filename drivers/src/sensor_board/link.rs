//! Thin async layer: a reader that runs the sans-IO [`Decoder`] and [`TimeMapper`] over any
//! `AsyncRead` (a serial port opened by `can::fd_stream::open_serial` in practice), and [`SensorBoardLink`], the handle the daemon
//! uses: open from a path and baud rate, take the latest sample without blocking, stream every
//! sample, read statistics for a watchdog.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use tokio::io::{AsyncRead, AsyncReadExt};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use super::decoder::{Decoder, DecoderStats};
use super::frame::SensorFrame;
use super::time_map::TimeMapper;

/// Default baud rate: a 1 kHz stream of 49-byte frames needs ≥ 490 kbit/s with 8N1.
pub const DEFAULT_BAUD: u32 = 921_600;

/// Capacity of the sample stream of a [`SensorBoardLink`] (samples beyond it are counted, dropped).
pub const STREAM_CAPACITY: usize = 4096;

/// A decoded frame with its host timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReceivedSample {
    /// The frame as sent by the board.
    pub frame: SensorFrame,
    /// When the bytes completing the frame were returned by the read (host monotonic clock).
    pub rx_time: Instant,
    /// The board timestamp mapped to host time by the [`TimeMapper`] (estimate of the sample
    /// instant plus the minimum link delay).
    pub sample_time: Instant,
}

/// Errors of the sensor-board link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The serial port could not be opened.
    #[error("opening sensor-board port {path} at {baud} baud: {source}")]
    Open {
        /// Port path.
        path: PathBuf,
        /// Requested baud rate.
        baud: u32,
        /// Cause.
        #[source]
        source: tokio_serial::Error,
    },
    /// Reading failed.
    #[error("reading from the sensor board: {0}")]
    Io(#[from] std::io::Error),
}

/// Async reader of sensor-board samples over any byte stream.
#[derive(Debug)]
pub struct SensorBoardReader<R> {
    io: R,
    decoder: Decoder,
    mapper: TimeMapper,
    epoch: Instant,
    pending: VecDeque<(SensorFrame, Instant)>,
    buf: Box<[u8; 4096]>,
    last_rx: Option<Instant>,
}

fn at_offset(epoch: Instant, s: f64) -> Instant {
    if s >= 0.0 {
        epoch
            .checked_add(Duration::from_secs_f64(s))
            .unwrap_or(epoch)
    } else {
        epoch
            .checked_sub(Duration::from_secs_f64(-s))
            .unwrap_or(epoch)
    }
}

impl<R: AsyncRead + Unpin> SensorBoardReader<R> {
    /// A reader over `io` with a default [`TimeMapper`].
    pub fn new(io: R) -> Self {
        Self::with_mapper(io, TimeMapper::default())
    }

    /// A reader over `io` with a given time mapper.
    pub fn with_mapper(io: R, mapper: TimeMapper) -> Self {
        Self {
            io,
            decoder: Decoder::new(),
            mapper,
            epoch: Instant::now(),
            pending: VecDeque::new(),
            buf: Box::new([0u8; 4096]),
            last_rx: None,
        }
    }

    /// Decoder counters.
    pub fn stats(&self) -> DecoderStats {
        self.decoder.stats()
    }

    /// The time mapper.
    pub fn mapper(&self) -> &TimeMapper {
        &self.mapper
    }

    /// When bytes were last received.
    pub fn last_rx(&self) -> Option<Instant> {
        self.last_rx
    }

    /// The next valid sample; `Ok(None)` at end of stream. Cancel-safe: no decoded sample is lost
    /// when the future is dropped.
    pub async fn next(&mut self) -> Result<Option<ReceivedSample>, LinkError> {
        loop {
            if let Some(s) = self.pop() {
                return Ok(Some(s));
            }
            if !self.read_chunk().await? {
                return Ok(None);
            }
        }
    }

    /// A sample already decoded, if any (never reads).
    pub fn pop(&mut self) -> Option<ReceivedSample> {
        let (frame, rx_time) = self.pending.pop_front()?;
        let host = self.mapper.map(frame.board_time_us);
        let sample_time = host.map_or(rx_time, |s| at_offset(self.epoch, s));
        Some(ReceivedSample {
            frame,
            rx_time,
            sample_time,
        })
    }

    /// Read one chunk of bytes and decode it (samples go to [`Self::pop`]); `Ok(false)` at end
    /// of stream. Cancel-safe.
    pub async fn read_chunk(&mut self) -> Result<bool, LinkError> {
        let n = self.io.read(&mut self.buf[..]).await?;
        if n == 0 {
            return Ok(false);
        }
        let rx_time = Instant::now();
        self.last_rx = Some(rx_time);
        let host_s = rx_time.duration_since(self.epoch).as_secs_f64();
        let (decoder, mapper, pending) = (&mut self.decoder, &mut self.mapper, &mut self.pending);
        decoder.feed(&self.buf[..n], |f| {
            mapper.observe(f.board_time_us, host_s);
            pending.push_back((f, rx_time));
        });
        Ok(true)
    }
}

/// State of the serial line as seen by the link.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum LineState {
    /// Reading.
    #[default]
    Open,
    /// The peer closed the line (end of file, or EIO on a pty whose other side closed).
    Closed,
    /// A read failed; the message says why.
    Failed(String),
}

/// Statistics of a [`SensorBoardLink`], for a watchdog.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinkStats {
    /// Decoder counters (frames, CRC errors, sequence gaps, resyncs, …).
    pub decoder: DecoderStats,
    /// When bytes were last received.
    pub last_rx: Option<Instant>,
    /// When the last valid frame was received.
    pub last_frame_rx: Option<Instant>,
    /// Line state.
    pub line: LineState,
    /// Board clock rate error estimated by the time mapper [ppm].
    pub board_drift_ppm: Option<f64>,
    /// Samples dropped because nobody consumed the stream ([`STREAM_CAPACITY`]).
    pub stream_overflows: u64,
}

#[derive(Debug, Default)]
struct Shared {
    latest: Option<ReceivedSample>,
    stats: LinkStats,
}

fn lock(m: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The consumer side of the link's latest sample for a real-time thread; `read()` returns the newest.
pub type RtLatest = triple_buffer::Output<Option<ReceivedSample>>;

/// A running sensor-board link: a background task reads and decodes; this handle gives the
/// latest sample, the stream of all samples and the statistics. Dropping it stops the task.
#[derive(Debug)]
pub struct SensorBoardLink {
    shared: Arc<Mutex<Shared>>,
    rt_latest: Option<RtLatest>,
    rx: mpsc::Receiver<ReceivedSample>,
    task: JoinHandle<()>,
}

impl SensorBoardLink {
    /// Open the serial port at `path` (8N1, no flow control) and start reading. Must be called
    /// within a tokio runtime.
    pub fn open(path: impl AsRef<Path>, baud: u32) -> Result<Self, LinkError> {
        let path = path.as_ref();
        let builder = tokio_serial::new(path.to_string_lossy(), baud)
            .data_bits(tokio_serial::DataBits::Eight)
            .parity(tokio_serial::Parity::None)
            .stop_bits(tokio_serial::StopBits::One)
            .flow_control(tokio_serial::FlowControl::None);
        let port =
            crate::can::fd_stream::open_serial(builder).map_err(|source| LinkError::Open {
                path: path.to_owned(),
                baud,
                source,
            })?;
        Ok(Self::from_reader(port))
    }

    /// Start a link over any byte stream (tests, other transports). Must be called within a
    /// tokio runtime.
    pub fn from_reader<R: AsyncRead + Unpin + Send + 'static>(io: R) -> Self {
        let shared = Arc::new(Mutex::new(Shared::default()));
        let (rt_in, rt_out) = triple_buffer::triple_buffer(&None);
        let (tx, rx) = mpsc::channel(STREAM_CAPACITY);
        let task = tokio::spawn(run(
            SensorBoardReader::new(io),
            Arc::clone(&shared),
            rt_in,
            tx,
        ));
        Self {
            shared,
            rt_latest: Some(rt_out),
            rx,
            task,
        }
    }

    /// The wait-free reader of the latest sample for a real-time thread (a triple buffer: neither
    /// side ever waits for the other, so a preempted reader task cannot hold up the control cycle).
    /// Available once.
    pub fn take_rt_latest(&mut self) -> Option<RtLatest> {
        self.rt_latest.take()
    }

    /// The most recent sample, without blocking.
    pub fn latest(&self) -> Option<ReceivedSample> {
        lock(&self.shared).latest
    }

    /// Current statistics.
    pub fn stats(&self) -> LinkStats {
        lock(&self.shared).stats.clone()
    }

    /// The next sample of the stream; `None` once the line is closed or failed and every
    /// received sample was taken.
    pub async fn recv(&mut self) -> Option<ReceivedSample> {
        self.rx.recv().await
    }

    /// The next sample of the stream if one is waiting.
    pub fn try_recv(&mut self) -> Option<ReceivedSample> {
        self.rx.try_recv().ok()
    }
}

impl Drop for SensorBoardLink {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn run<R: AsyncRead + Unpin>(
    mut reader: SensorBoardReader<R>,
    shared: Arc<Mutex<Shared>>,
    mut rt_latest: triple_buffer::Input<Option<ReceivedSample>>,
    tx: mpsc::Sender<ReceivedSample>,
) {
    loop {
        let r = reader.read_chunk().await;
        let mut sh = lock(&shared);
        sh.stats.decoder = reader.stats();
        sh.stats.last_rx = reader.last_rx();
        sh.stats.board_drift_ppm = reader.mapper().board_drift_ppm();
        while let Some(s) = reader.pop() {
            sh.latest = Some(s);
            rt_latest.write(Some(s));
            sh.stats.last_frame_rx = Some(s.rx_time);
            if tx.try_send(s).is_err() {
                sh.stats.stream_overflows += 1;
            }
        }
        match r {
            Ok(true) => {}
            Ok(false) => {
                sh.stats.line = LineState::Closed;
                return;
            }
            Err(LinkError::Io(e)) if e.raw_os_error() == Some(libc::EIO) => {
                sh.stats.line = LineState::Closed;
                return;
            }
            Err(e) => {
                tracing::warn!("sensor-board link stopped: {e}");
                sh.stats.line = LineState::Failed(e.to_string());
                return;
            }
        }
    }
}
