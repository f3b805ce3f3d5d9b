//! [`Recorder`]: the [`SessionWriter`] on its own thread, fed by a bounded queue.
//!
//! [`Recorder::try_record`] never blocks: when the queue is full the record is dropped and counted.
//! The writer thread writes a `/recorder/stats` message (cumulative drop count, queue high-water mark)
//! at every flush, i.e. about every [`WriterOptions::flush_interval`], and the final counts into the
//! `recorder` metadata record, so overflow is always visible in the file.
//!
//! A write that fails (disk full, a file-size limit, an I/O error) ends the writing at once. The
//! failure is published in the recorder's [`WriterHealth`] the moment the writer sees it, so that a
//! producer — the control cycle — can act on it without waiting for [`Recorder::finish`], which
//! returns the same error. From then on the writer thread keeps only the events and faults it is
//! sent (at most [`MAX_TAIL`]: the fault, the stop) and, at the finish, salvages the file with them
//! ([`SessionWriter::salvage`]): cut back to its last flush, those records appended, closed and
//! given its final name; [`WriterHealth::salvage`] then says so. When even that cannot be written
//! the file stays at its temporary name, whole records only, for `leg recover`.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::Instant;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender, TrySendError, bounded};

use crate::error::RecorderError;
use crate::info::SessionInfo;
use crate::record::Record;
use crate::schema::Topic;
use crate::writer::{Salvage, SessionWriter, WriteErrorSwitch, WriteSummary, WriterOptions};

/// Default queue capacity (records).
pub const DEFAULT_QUEUE_CAPACITY: usize = 8192;

/// Events and faults kept after a write failure for the salvaged file; later ones are discarded.
pub const MAX_TAIL: usize = 1024;

#[derive(Debug, Default)]
struct Counters {
    dropped: AtomicU64,
    high_water: AtomicU64,
}

/// The writer thread's state as the producers see it: whether writing failed, and why. Reading it
/// is a load of an atomic (no lock, no allocation), so a real-time thread may poll it every cycle.
#[derive(Debug, Default)]
pub struct WriterHealth {
    failed: AtomicBool,
    error: OnceLock<String>,
    flushed_messages: AtomicU64,
    salvage: OnceLock<Result<Salvage, String>>,
}

impl WriterHealth {
    /// Whether a write failed (the writer thread has stopped writing; the file is incomplete).
    pub fn failed(&self) -> bool {
        self.failed.load(Ordering::Acquire)
    }

    /// The first write error, once [`failed`](Self::failed) is true.
    pub fn error(&self) -> Option<&str> {
        self.error.get().map(String::as_str)
    }

    /// Messages written before the last successful flush: what a recovery of the temporary file
    /// can get back after a failure.
    pub fn flushed_messages(&self) -> u64 {
        self.flushed_messages.load(Ordering::Relaxed)
    }

    /// After a failure and [`Recorder::finish`]: what the salvage saved (the recording under its
    /// final name), or why it could not be written (the file is then at its temporary name).
    pub fn salvage(&self) -> Option<&Result<Salvage, String>> {
        self.salvage.get()
    }

    fn set_failed(&self, e: &RecorderError) {
        // The reason first, so that whoever sees the flag finds it.
        let _ = self.error.set(e.to_string());
        self.failed.store(true, Ordering::Release);
    }
}

/// Sees every record queued with [`Recorder::try_record`] (a live viewer endpoint, for one): called
/// on the producer's thread before the record is queued, so it must not block.
pub trait RecordTap: Send + Sync {
    /// One record as it is queued.
    fn record(&self, record: &Record);
}

/// A session recorder running its writer on a dedicated thread.
pub struct Recorder {
    tx: Option<Sender<Record>>,
    tap: Option<Arc<dyn RecordTap>>,
    counters: Arc<Counters>,
    health: Arc<WriterHealth>,
    write_error: WriteErrorSwitch,
    capacity: usize,
    handle: Option<JoinHandle<Result<WriteSummary, RecorderError>>>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("capacity", &self.capacity)
            .field("tapped", &self.tap.is_some())
            .field("dropped", &self.dropped())
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Show every record [`try_record`](Self::try_record) queues to `tap` as well.
    pub fn with_tap(mut self, tap: Arc<dyn RecordTap>) -> Self {
        self.tap = Some(tap);
        self
    }

    /// Create the file (as `path.tmp`) and start the writer thread with a queue of `capacity` records.
    pub fn start(
        path: &Path,
        info: &SessionInfo,
        opts: &WriterOptions,
        capacity: usize,
    ) -> Result<Self, RecorderError> {
        let writer = SessionWriter::create(path, info, opts)?;
        let write_error = writer.write_error_switch();
        let capacity = capacity.max(1);
        let (tx, rx) = bounded(capacity);
        let counters = Arc::new(Counters::default());
        let health = Arc::new(WriterHealth::default());
        let c = Arc::clone(&counters);
        let h = Arc::clone(&health);
        let opts = opts.clone();
        let handle = std::thread::Builder::new()
            .name("leg-recorder".into())
            .spawn(move || writer_loop(writer, rx, c, capacity as u64, opts, &h))
            .map_err(|e| RecorderError::io(path, e))?;
        Ok(Self {
            tx: Some(tx),
            tap: None,
            counters,
            health,
            write_error,
            capacity,
            handle: Some(handle),
        })
    }

    /// Queue a record without ever blocking. Returns false (and counts the drop) if the queue is full
    /// or the writer thread has stopped.
    pub fn try_record(&self, record: Record) -> bool {
        if let Some(tap) = &self.tap {
            tap.record(&record);
        }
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

    /// The writer's health, shared: poll [`WriterHealth::failed`] to learn of a write failure as
    /// soon as the writer thread does.
    pub fn health(&self) -> Arc<WriterHealth> {
        Arc::clone(&self.health)
    }

    /// The switch that makes every later write of the file fail (fault injection for tests).
    pub fn write_error_switch(&self) -> WriteErrorSwitch {
        self.write_error.clone()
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
    health: &WriterHealth,
) -> Result<WriteSummary, RecorderError> {
    let stats = |w: &SessionWriter| {
        w.stats_record(
            counters.dropped.load(Ordering::Relaxed),
            counters.high_water.load(Ordering::Relaxed),
            capacity,
        )
    };
    let written = write_until_closed(&mut w, &rx, &opts, health, &stats).and_then(|()| {
        let s = stats(&w);
        w.write(&s)
    });
    match written {
        Ok(()) => {
            let result = w.finish(counters.dropped.load(Ordering::Relaxed));
            if let Err(e) = &result {
                health.set_failed(e);
            }
            result
        }
        Err(e) => {
            health.set_failed(&e);
            let (tail, discarded) = keep_events_until_closed(&rx);
            let salvage = w
                .salvage(
                    &tail,
                    discarded,
                    counters.dropped.load(Ordering::Relaxed),
                    &e.to_string(),
                )
                .map_err(|e| e.to_string());
            let _ = health.salvage.set(salvage);
            Err(e)
        }
    }
}

/// Write what arrives, flushing on time, until the queue is closed or a write fails.
fn write_until_closed(
    w: &mut SessionWriter,
    rx: &Receiver<Record>,
    opts: &WriterOptions,
    health: &WriterHealth,
    stats: &dyn Fn(&SessionWriter) -> Record,
) -> Result<(), RecorderError> {
    let mut next_flush = Instant::now() + opts.flush_interval;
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
            Err(RecvTimeoutError::Disconnected) => return Ok(()),
        }
        if !opts.batch_interval.is_zero() {
            std::thread::sleep(
                opts.batch_interval
                    .min(next_flush.saturating_duration_since(Instant::now())),
            );
        }
        if Instant::now() >= next_flush {
            let s = stats(w);
            w.write(&s)?;
            w.flush()?;
            health
                .flushed_messages
                .store(w.messages_written(), Ordering::Relaxed);
            next_flush = Instant::now() + opts.flush_interval;
        }
    }
}

/// After a failure: the events and faults that arrive until the queue is closed (at most
/// [`MAX_TAIL`]), and how many other records were discarded.
fn keep_events_until_closed(rx: &Receiver<Record>) -> (Vec<Record>, u64) {
    let mut kept = Vec::new();
    let mut discarded = 0u64;
    while let Ok(r) = rx.recv() {
        if matches!(r.topic(), Topic::ExperimentEvents | Topic::Faults) && kept.len() < MAX_TAIL {
            kept.push(r);
        } else {
            discarded += 1;
        }
    }
    (kept, discarded)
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

    #[test]
    fn a_write_error_is_published_at_once_and_keeps_what_was_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fail.mcap");
        let opts = WriterOptions {
            flush_interval: std::time::Duration::from_millis(50),
            ..WriterOptions::default()
        };
        let rec = Recorder::start(&path, &SessionInfo::new("test"), &opts, 1024).unwrap();
        let health = rec.health();
        let sample = |i: u64| {
            Record::Sensor(pb::SensorSample {
                seq: i,
                host_time_ns: i + 1,
                ..Default::default()
            })
        };
        for i in 0..500 {
            assert!(rec.try_record(sample(i)));
        }
        // Written and flushed before the error.
        let t0 = Instant::now();
        while health.flushed_messages() < 500 {
            assert!(t0.elapsed().as_secs() < 10, "no flush");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(!health.failed() && health.error().is_none());
        rec.write_error_switch().trip();
        let _ = rec.try_record(sample(500));
        // The writer learns of it at its next write or flush and says so without being finished.
        let t0 = Instant::now();
        while !health.failed() {
            assert!(t0.elapsed().as_secs() < 10, "the failure was not published");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let reason = health.error().expect("a reason").to_string();
        assert!(reason.contains("fail.mcap.tmp"), "{reason}");
        assert!(reason.contains("os error 5"), "{reason}");
        // From then on records are still taken (the fault and the stop must reach the writer) but
        // only events and faults are kept; the finish reports the error.
        assert!(rec.try_record(sample(501)));
        assert!(rec.try_record(stop_event(502)));
        let e = rec
            .finish()
            .expect_err("the finish reports the write error");
        assert_eq!(e.to_string(), reason);
        // The device still fails: the salvage cannot write either, and says so.
        match health.salvage() {
            Some(Err(why)) => assert!(why.contains("os error 5"), "{why}"),
            other => panic!("salvage: {other:?}"),
        }
        assert!(
            !path.exists(),
            "an incomplete recording is not given the final name"
        );
        let tmp = crate::writer::temp_path(&path);
        assert!(tmp.exists(), "the temporary file is kept");
        // Cut back to whole records: nothing half-written at its end.
        let bytes = std::fs::read(&tmp).unwrap();
        assert_eq!(
            crate::scan::intact_prefix(&bytes),
            bytes.len() as u64,
            "the kept file ends with a whole record"
        );
        let fixed = dir.path().join("fixed.mcap");
        crate::recover::recover(&tmp, &fixed, false).unwrap();
        let s = crate::Session::load(&fixed).unwrap();
        assert!(
            s.sensors.len() >= 500,
            "{} samples recovered",
            s.sensors.len()
        );
    }

    fn stop_event(i: u64) -> Record {
        Record::Event(pb::ExperimentEvent {
            host_time_ns: i + 1,
            device_time_s: f64::NAN,
            kind: "stop".into(),
            detail: format!("fault #{i}"),
        })
    }

    #[test]
    fn after_a_transient_write_error_the_recording_ends_with_the_events_that_followed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("salvaged.mcap");
        let opts = WriterOptions {
            flush_interval: std::time::Duration::from_millis(50),
            ..WriterOptions::default()
        };
        let rec = Recorder::start(&path, &SessionInfo::new("test"), &opts, 1024).unwrap();
        let health = rec.health();
        for i in 0..300u64 {
            assert!(rec.try_record(Record::Sensor(pb::SensorSample {
                seq: i,
                host_time_ns: i + 1,
                ..Default::default()
            })));
        }
        let t0 = Instant::now();
        while health.flushed_messages() < 300 {
            assert!(t0.elapsed().as_secs() < 10, "no flush");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let switch = rec.write_error_switch();
        switch.trip();
        let _ = rec.try_record(Record::Sensor(pb::SensorSample {
            seq: 300,
            host_time_ns: 301,
            ..Default::default()
        }));
        let t0 = Instant::now();
        while !health.failed() {
            assert!(t0.elapsed().as_secs() < 10, "the failure was not published");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        // The disk has room again; what comes now: one more sample (discarded) and the stop.
        switch.clear();
        assert!(rec.try_record(Record::Sensor(pb::SensorSample {
            seq: 301,
            host_time_ns: 302,
            ..Default::default()
        })));
        assert!(rec.try_record(stop_event(400)));
        let e = rec.finish().expect_err("the failure is still reported");
        assert!(e.to_string().contains("os error 5"), "{e}");
        let salvage = match health.salvage() {
            Some(Ok(s)) => s.clone(),
            other => panic!("salvage: {other:?}"),
        };
        assert_eq!(salvage.path, path);
        assert_eq!(salvage.appended, 1);
        assert!(salvage.lost >= 1, "{salvage:?}");
        assert!(!crate::writer::temp_path(&path).exists());
        // A whole, readable file with every flushed sample and the stop event at its end.
        let bytes = std::fs::read(&path).unwrap();
        let scan = crate::scan::Scan::of(&bytes);
        assert_eq!(scan.damage, None);
        assert_eq!(scan.intact_bytes, bytes.len() as u64);
        let s = crate::Session::load(&path).unwrap();
        assert!(s.sensors.len() >= 300, "{} samples", s.sensors.len());
        assert_eq!(s.events.last().map(|e| e.kind.as_str()), Some("stop"));
        assert_eq!(
            s.sensors.len() as u64 + s.events.len() as u64 + s.stats.len() as u64,
            salvage.messages
        );
        let meta = &s.metadata["recorder"];
        assert_eq!(meta["clean_finish"], "false");
        assert!(meta["write_failure"].contains("os error 5"));
        assert_eq!(meta["messages_lost_in_failure"], salvage.lost.to_string());
    }
}
