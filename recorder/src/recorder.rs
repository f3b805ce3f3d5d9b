//! [`Recorder`]: the [`SessionWriter`] on its own thread, fed by a bounded queue.
//!
//! [`Recorder::try_record`] never blocks: when the queue is full the record is dropped and counted.
//! The writer thread writes a `/recorder/stats` message (cumulative drop count, queue high-water mark)
//! at every flush, i.e. about every [`WriterOptions::flush_interval`], and the final counts into the
//! `recorder` metadata record, so overflow is always visible in the file.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Instant;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError, bounded};

use crate::error::RecorderError;
use crate::info::SessionInfo;
use crate::record::Record;
use crate::writer::{SessionWriter, WriteSummary, WriterOptions};

/// Default queue capacity (records).
pub const DEFAULT_QUEUE_CAPACITY: usize = 8192;

#[derive(Debug, Default)]
struct Counters {
    dropped: AtomicU64,
    high_water: AtomicU64,
}

/// A session recorder running its writer on a dedicated thread.
#[derive(Debug)]
pub struct Recorder {
    tx: Option<Sender<Record>>,
    counters: Arc<Counters>,
    capacity: usize,
    handle: Option<JoinHandle<Result<WriteSummary, RecorderError>>>,
}

impl Recorder {
    /// Create the file (as `path.tmp`) and start the writer thread with a queue of `capacity` records.
    pub fn start(
        path: &Path,
        info: &SessionInfo,
        opts: &WriterOptions,
        capacity: usize,
    ) -> Result<Self, RecorderError> {
        let writer = SessionWriter::create(path, info, opts)?;
        let capacity = capacity.max(1);
        let (tx, rx) = bounded(capacity);
        let counters = Arc::new(Counters::default());
        let c = Arc::clone(&counters);
        let opts = opts.clone();
        let handle = std::thread::Builder::new()
            .name("leg-recorder".into())
            .spawn(move || writer_loop(writer, rx, c, capacity as u64, opts))
            .map_err(|e| RecorderError::io(path, e))?;
        Ok(Self {
            tx: Some(tx),
            counters,
            capacity,
            handle: Some(handle),
        })
    }

    /// Queue a record without ever blocking. Returns false (and counts the drop) if the queue is full
    /// or the writer thread has stopped.
    pub fn try_record(&self, record: Record) -> bool {
        let Some(tx) = &self.tx else {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        };
        match tx.try_send(record) {
            Ok(()) => {
                let len = tx.len() as u64;
                if len > self.counters.high_water.load(Ordering::Relaxed) {
                    self.counters.high_water.fetch_max(len, Ordering::Relaxed);
                }
                true
            }
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }

    /// Queue a record, waiting for room (offline use: imports and benchmarks, never the control loop).
    pub fn record_blocking(&self, record: Record) -> Result<(), RecorderError> {
        let tx = self
            .tx
            .as_ref()
            .ok_or_else(|| RecorderError::WriterThread("already finished".into()))?;
        tx.send(record)
            .map_err(|_| RecorderError::WriterThread("writer thread stopped".into()))
    }

    /// Records dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(Ordering::Relaxed)
    }

    /// Capacity of the queue.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Close the queue, let the writer drain it, finish the file and rename it.
    pub fn finish(mut self) -> Result<WriteSummary, RecorderError> {
        self.tx = None;
        let handle = self
            .handle
            .take()
            .ok_or_else(|| RecorderError::WriterThread("already finished".into()))?;
        handle
            .join()
            .map_err(|_| RecorderError::WriterThread("panicked".into()))?
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            match h.join() {
                Ok(Ok(_)) => {}
                Ok(Err(e)) => tracing::error!("recorder: {e}"),
                Err(_) => tracing::error!("recorder writer thread panicked"),
            }
        }
    }
}

fn writer_loop(
    mut w: SessionWriter,
    rx: Receiver<Record>,
    counters: Arc<Counters>,
    capacity: u64,
    opts: WriterOptions,
) -> Result<WriteSummary, RecorderError> {
    let mut next_flush = Instant::now() + opts.flush_interval;
    let stats = |w: &SessionWriter| {
        w.stats_record(
            counters.dropped.load(Ordering::Relaxed),
            counters.high_water.load(Ordering::Relaxed),
            capacity,
        )
    };
    loop {
        let timeout = next_flush.saturating_duration_since(Instant::now());
        match rx.recv_timeout(timeout) {
            Ok(r) => {
                w.write(&r)?;
                // Drain what is queued without re-arming the timer for every record.
                let mut n = 0u32;
                while let Ok(r) = rx.try_recv() {
                    w.write(&r)?;
                    n += 1;
                    if n.is_multiple_of(1024) && Instant::now() >= next_flush {
                        break;
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if !opts.batch_interval.is_zero() {
            std::thread::sleep(
                opts.batch_interval
                    .min(next_flush.saturating_duration_since(Instant::now())),
            );
        }
        if Instant::now() >= next_flush {
            let s = stats(&w);
            w.write(&s)?;
            w.flush()?;
            next_flush = Instant::now() + opts.flush_interval;
        }
    }
    let s = stats(&w);
    w.write(&s)?;
    w.finish(counters.dropped.load(Ordering::Relaxed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::{Topic, pb};

    #[test]
    fn full_queue_drops_and_counts_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("q.mcap");
        let rec = Recorder::start(
            &path,
            &SessionInfo::new("test"),
            &WriterOptions::default(),
            4,
        )
        .unwrap();
        let t0 = Instant::now();
        let mut accepted = 0u64;
        for i in 0..200_000u64 {
            if rec.try_record(Record::Sensor(pb::SensorSample {
                seq: i,
                host_time_ns: i,
                ..Default::default()
            })) {
                accepted += 1;
            }
        }
        let dropped = rec.dropped();
        assert_eq!(accepted + dropped, 200_000);
        assert!(t0.elapsed().as_secs() < 30);
        let summary = rec.finish().unwrap();
        assert_eq!(summary.per_topic[Topic::SensorBoard.index()], accepted);
        assert_eq!(summary.dropped, dropped);
        assert!(path.exists());
        assert!(!crate::writer::temp_path(&path).exists());
        let s = crate::Session::load(&path).unwrap();
        assert_eq!(s.sensors.len() as u64, accepted);
        assert_eq!(s.recorder_dropped(), Some(dropped));
    }
}
