//! [`SessionWriter`]: the synchronous MCAP writer of a session.
//!
//! The file is written as `NAME.tmp` (e.g. `session.mcap.tmp`, created exclusively: two writers never
//! share one) and renamed to `NAME` by [`SessionWriter::finish`]. An existing `NAME` is refused at
//! [`SessionWriter::create`] and never replaced by the rename unless [`WriterOptions::overwrite`]; a
//! `NAME` that appeared meanwhile leaves the finished recording as `NAME.tmp` (see
//! [`crate::output`]). Messages go into compressed chunks; [`SessionWriter::flush_if_due`] closes
//! the open chunk and hands it to the OS at least every [`WriterOptions::flush_interval`], so a crashed
//! writer loses at most that much data (see `leg recover`). Metadata and attachments are written at the
//! start, so they survive a crash too. A writer whose write failed can still end its file with the
//! records that came after the failure ([`SessionWriter::salvage`], module `salvage`).

mod tail;

pub use tail::Salvage;
use tail::Tail;

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::error::RecorderError;
use crate::info::{META_RECORDER, SessionInfo};
use crate::output::{check_new_output, create_exclusive, persist};
use crate::record::Record;
use crate::schema::{FILE_DESCRIPTOR_SET, MESSAGE_ENCODING, SCHEMA_ENCODING, Topic, pb};
use crate::viewer::{LegGeometry, LegPicture, ViewerRecord, ViewerTopic};

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkCompression {
    /// Zstandard (best ratio, about 2.3× the CPU of LZ4 per message).
    Zstd,
    /// LZ4 (the default: cheapest CPU, larger files).
    Lz4,
    /// No compression.
    None,
}

/// Options of a [`SessionWriter`].
#[derive(Debug, Clone, PartialEq)]
pub struct WriterOptions {
    /// Chunk compression.
    pub compression: ChunkCompression,
    /// A chunk is closed when its uncompressed size reaches this many bytes.
    pub chunk_size: u64,
    /// The open chunk is closed and handed to the OS at least this often.
    pub flush_interval: Duration,
    /// After draining its queue the writer thread sleeps this long before waiting again, so a
    /// steady 1 kHz producer wakes it 1/batch_interval times a second instead of once per message
    /// (and never pays a futex wake-up on the producer side). Zero: wake per message.
    pub batch_interval: Duration,
    /// Replace an existing file of the final name (`--overwrite`); without it an existing file is
    /// refused at the start and never replaced at the end.
    pub overwrite: bool,
    /// Added to each record's host time to give its MCAP log time [ns]. 0 (the default) keeps the
    /// host time; a daemon session gives CLOCK_REALTIME − CLOCK_MONOTONIC taken once at its
    /// start, so that its log times are Unix times that never jump while the messages keep their
    /// monotonic host times.
    pub log_time_offset_ns: i64,
    /// The viewer channels ([`crate::viewer`]: the leg's frames and scene, events and faults as
    /// log lines), derived from the records as they are written, for a leg of this geometry;
    /// `None` writes the project's channels only.
    pub viewer: Option<LegGeometry>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            // LZ4 by default: 2.3× the sustained rate of zstd on this machine (643k vs 278k msg/s of
            // 126 B, docs/performance.md) at larger files; zstd remains available.
            compression: ChunkCompression::Lz4,
            chunk_size: 1 << 20,
            flush_interval: Duration::from_millis(500),
            batch_interval: Duration::from_millis(20),
            overwrite: false,
            log_time_offset_ns: 0,
            viewer: None,
        }
    }
}

/// What a finished recording contains.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WriteSummary {
    /// Final path.
    pub path: PathBuf,
    /// Messages written per channel, in [`Topic::ALL`] order.
    pub per_topic: [u64; 8],
    /// Total messages written.
    pub messages: u64,
    /// Messages dropped by the producer's queue (reported by the caller).
    pub dropped: u64,
    /// File size in bytes.
    pub bytes: u64,
}

pub use crate::output::temp_path;

/// Fault injection (tests, demonstrations): once tripped, every later write of the file it belongs
/// to fails with `EIO`, as a failing disk's would, below the buffering and the MCAP layer — so the
/// error takes the path a real one takes. Cloned handles share one switch.
#[derive(Debug, Clone, Default)]
pub struct WriteErrorSwitch(Arc<AtomicBool>);

impl WriteErrorSwitch {
    /// Make every later write fail.
    pub fn trip(&self) {
        self.0.store(true, Ordering::Release);
    }

    /// Whether [`trip`](Self::trip) was called and not [`clear`](Self::clear)ed.
    pub fn is_tripped(&self) -> bool {
        self.0.load(Ordering::Acquire)
    }

    /// Let writes succeed again: the error was transient (space was freed, a cable reseated).
    pub fn clear(&self) {
        self.0.store(false, Ordering::Release);
    }
}

/// The recording's file, with the [`WriteErrorSwitch`] in front of its writes, and the extent of
/// what was written to it.
struct SessionFile {
    file: File,
    fail: WriteErrorSwitch,
    /// Where the next write goes.
    pos: u64,
    /// The end of the bytes written so far (shared with the [`SessionWriter`], which notes it at
    /// each successful flush: a point where the file ends with a whole record).
    end: Arc<AtomicU64>,
}

impl SessionFile {
    fn new(file: File, fail: WriteErrorSwitch, at: u64) -> Self {
        Self {
            file,
            fail,
            pos: at,
            end: Arc::new(AtomicU64::new(at)),
        }
    }
}

impl SessionFile {
    fn injected() -> std::io::Error {
        // EIO: an error that is not "disk full" (those are ENOSPC and EFBIG, tested for real).
        std::io::Error::from_raw_os_error(5)
    }
}

impl Write for SessionFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.fail.is_tripped() {
            return Err(Self::injected());
        }
        let n = self.file.write(buf)?;
        self.pos += n as u64;
        self.end.fetch_max(self.pos, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if self.fail.is_tripped() {
            return Err(Self::injected());
        }
        self.file.flush()
    }
}

impl Seek for SessionFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.file.seek(pos)?;
        Ok(self.pos)
    }
}

/// Synchronous writer of one session.
pub struct SessionWriter {
    path: PathBuf,
    tmp: PathBuf,
    overwrite: bool,
    mcap: mcap::Writer<BufWriter<SessionFile>>,
    fail: WriteErrorSwitch,
    channel_ids: [u16; 8],
    sequence: [u32; 8],
    per_topic: [u64; 8],
    /// [`WriterOptions::log_time_offset_ns`].
    log_time_offset_ns: i64,
    /// The file's written extent, shared with its [`SessionFile`].
    written_end: Arc<AtomicU64>,
    /// Where the file ended, and the messages per topic it held, at the last successful flush.
    flushed: (u64, [u64; 8]),
    buf: Vec<u8>,
    flush_interval: Duration,
    last_flush: Instant,
    /// The viewer channels, when written.
    viewer: Option<ViewerChannels>,
}

/// The viewer channels of a recording: their derivation and MCAP channel state.
struct ViewerChannels {
    picture: LegPicture,
    channel_ids: [u16; 3],
    sequence: [u32; 3],
    written: [u64; 3],
    /// Whether the scene has been written (before the first derived message).
    scene_written: bool,
}

impl std::fmt::Debug for SessionWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionWriter")
            .field("path", &self.path)
            .field("per_topic", &self.per_topic)
            .finish_non_exhaustive()
    }
}

impl SessionWriter {
    /// Create `path.tmp` (exclusively), register every channel and write the metadata and
    /// attachments of `info`. Refused ([`crate::output::OutputError`]) when `path` exists and
    /// [`WriterOptions::overwrite`] is not set, or when `path.tmp` exists.
    pub fn create(
        path: &Path,
        info: &SessionInfo,
        opts: &WriterOptions,
    ) -> Result<Self, RecorderError> {
        check_new_output(path, opts.overwrite)?;
        let tmp = temp_path(path);
        let file = create_exclusive(path, &tmp)?;
        let fail = WriteErrorSwitch::default();
        let file = SessionFile::new(file, fail.clone(), 0);
        let written_end = Arc::clone(&file.end);
        let mcap_err = |e| RecorderError::mcap(&tmp, e);
        let compression = match opts.compression {
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::None => None,
        };
        let mut mcap = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("leg-recorder ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .chunk_size(Some(opts.chunk_size))
            .create(BufWriter::with_capacity(256 * 1024, file))
            .map_err(mcap_err)?;
        let mut channel_ids = [0u16; 8];
        let no_meta = BTreeMap::new();
        for t in Topic::ALL {
            let schema = mcap
                .add_schema(t.schema_name(), SCHEMA_ENCODING, FILE_DESCRIPTOR_SET)
                .map_err(mcap_err)?;
            channel_ids[t.index()] = mcap
                .add_channel(schema, t.name(), MESSAGE_ENCODING, &no_meta)
                .map_err(mcap_err)?;
        }
        let viewer = match opts.viewer {
            Some(geometry) => {
                let mut ids = [0u16; 3];
                for t in ViewerTopic::ALL {
                    let (name, data) = t.schema();
                    let schema = mcap
                        .add_schema(&name, SCHEMA_ENCODING, &data)
                        .map_err(mcap_err)?;
                    ids[t.index()] = mcap
                        .add_channel(schema, t.name(), MESSAGE_ENCODING, &no_meta)
                        .map_err(mcap_err)?;
                }
                Some(ViewerChannels {
                    picture: LegPicture::new(geometry, opts.log_time_offset_ns),
                    channel_ids: ids,
                    sequence: [0; 3],
                    written: [0; 3],
                    scene_written: false,
                })
            }
            None => None,
        };
        for (name, metadata) in info.metadata_records() {
            mcap.write_metadata(&mcap::records::Metadata { name, metadata })
                .map_err(mcap_err)?;
        }
        for a in &info.attachments {
            mcap.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: a.name.clone(),
                media_type: a.media_type.clone(),
                data: Cow::Borrowed(&a.data),
            })
            .map_err(mcap_err)?;
        }
        // Make the header, channels and metadata durable in the OS right away.
        mcap.flush().map_err(mcap_err)?;
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            overwrite: opts.overwrite,
            mcap,
            fail,
            channel_ids,
            sequence: [0; 8],
            per_topic: [0; 8],
            flushed: (written_end.load(Ordering::Relaxed), [0; 8]),
            log_time_offset_ns: opts.log_time_offset_ns,
            written_end,
            buf: Vec::with_capacity(512),
            flush_interval: opts.flush_interval,
            last_flush: Instant::now(),
            viewer,
        })
    }

    /// The final path (the file is at [`temp_path`] until [`SessionWriter::finish`]).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The switch that makes this writer's file fail its writes (fault injection).
    pub fn write_error_switch(&self) -> WriteErrorSwitch {
        self.fail.clone()
    }

    /// Messages written so far, all channels.
    pub fn messages_written(&self) -> u64 {
        self.per_topic.iter().sum()
    }

    /// Write one record; log time = host time, publish time = device time.
    pub fn write(&mut self, record: &Record) -> Result<(), RecorderError> {
        let t = record.topic().index();
        self.buf.clear();
        record.encode_into(&mut self.buf);
        let header = mcap::records::MessageHeader {
            channel_id: self.channel_ids[t],
            sequence: self.sequence[t],
            log_time: self.log_time(record),
            publish_time: record.device_time_ns(),
        };
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| RecorderError::mcap(&self.tmp, e))?;
        self.sequence[t] = self.sequence[t].wrapping_add(1);
        self.per_topic[t] += 1;
        self.write_derived(record)
    }

    /// The viewer messages `record` brings about (the scene before the first of them).
    fn write_derived(&mut self, record: &Record) -> Result<(), RecorderError> {
        let Some(v) = &mut self.viewer else {
            return Ok(());
        };
        let scene = (!v.scene_written).then(|| v.picture.scene(record.host_time_ns()));
        v.scene_written = true;
        let derived = v.picture.observe(record);
        for r in scene.iter().chain(derived.iter()) {
            self.write_viewer(r)?;
        }
        Ok(())
    }

    /// Write one viewer message (nothing when the recording has no viewer channels).
    pub fn write_viewer(&mut self, record: &ViewerRecord) -> Result<(), RecorderError> {
        let Some(v) = &mut self.viewer else {
            return Ok(());
        };
        let t = record.topic().index();
        self.buf.clear();
        record.encode_into(&mut self.buf);
        let log_time = record
            .host_time_ns
            .saturating_add_signed(self.log_time_offset_ns);
        let header = mcap::records::MessageHeader {
            channel_id: v.channel_ids[t],
            sequence: v.sequence[t],
            log_time,
            publish_time: log_time,
        };
        self.mcap
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| RecorderError::mcap(&self.tmp, e))?;
        v.sequence[t] = v.sequence[t].wrapping_add(1);
        v.written[t] += 1;
        Ok(())
    }

    /// Viewer messages written so far, per channel in [`ViewerTopic::ALL`] order.
    pub fn viewer_messages_written(&self) -> [u64; 3] {
        self.viewer.as_ref().map_or([0; 3], |v| v.written)
    }

    /// The MCAP log time of `record`: its host time plus [`WriterOptions::log_time_offset_ns`].
    fn log_time(&self, record: &Record) -> u64 {
        record
            .host_time_ns()
            .saturating_add_signed(self.log_time_offset_ns)
    }

    /// Close the open chunk and hand it to the OS if the flush interval has elapsed; true if it did.
    pub fn flush_if_due(&mut self) -> Result<bool, RecorderError> {
        if self.last_flush.elapsed() >= self.flush_interval {
            self.flush()?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Close the open chunk and hand everything written so far to the OS.
    pub fn flush(&mut self) -> Result<(), RecorderError> {
        self.mcap
            .flush()
            .map_err(|e| RecorderError::mcap(&self.tmp, e))?;
        self.flushed = (self.written_end.load(Ordering::Relaxed), self.per_topic);
        self.last_flush = Instant::now();
        Ok(())
    }

    /// Write the `recorder` metadata (counts, `dropped`), the summary section, sync the file and
    /// rename it to its final name ([`persist`]: a file that took that name meanwhile is not
    /// replaced unless [`WriterOptions::overwrite`]; the recording then stays at `path.tmp` and the
    /// error says so).
    pub fn finish(mut self, dropped: u64) -> Result<WriteSummary, RecorderError> {
        let mut meta = BTreeMap::new();
        let messages = self.messages_written();
        meta.insert("messages_written".into(), messages.to_string());
        meta.insert("messages_dropped".into(), dropped.to_string());
        meta.insert("clean_finish".into(), "true".into());
        for t in Topic::ALL {
            meta.insert(
                format!("count:{}", t.name()),
                self.per_topic[t.index()].to_string(),
            );
        }
        if let Some(v) = &self.viewer {
            for t in ViewerTopic::ALL {
                meta.insert(
                    format!("count:{}", t.name()),
                    v.written[t.index()].to_string(),
                );
            }
        }
        let mcap_err = |e| RecorderError::mcap(&self.tmp, e);
        self.mcap
            .write_metadata(&mcap::records::Metadata {
                name: META_RECORDER.into(),
                metadata: meta,
            })
            .map_err(mcap_err)?;
        self.mcap.finish().map_err(mcap_err)?;
        let file = self
            .mcap
            .into_inner()
            .into_inner()
            .map_err(|e| RecorderError::io(&self.tmp, e.into_error()))?
            .file;
        file.sync_all()
            .map_err(|e| RecorderError::io(&self.tmp, e))?;
        let bytes = file
            .metadata()
            .map_err(|e| RecorderError::io(&self.tmp, e))?
            .len();
        drop(file);
        persist(&self.tmp, &self.path, self.overwrite)?;
        Ok(WriteSummary {
            path: self.path,
            per_topic: self.per_topic,
            messages,
            dropped,
            bytes,
        })
    }

    /// A statistics message for the given counters (host time = now, on the clock whose log time
    /// is the Unix time: `unix_now_ns() − log_time_offset_ns`).
    pub fn stats_record(&self, dropped: u64, high_water: u64, capacity: u64) -> Record {
        Record::Stats(pb::RecorderStats {
            host_time_ns: unix_now_ns()
                .saturating_add_signed(self.log_time_offset_ns.saturating_neg()),
            messages_written: self.messages_written(),
            messages_dropped: dropped,
            queue_high_water: high_water,
            queue_capacity: capacity,
        })
    }
}

impl SessionWriter {
    /// End a recording whose writing failed with `failure`: cut the temporary file back to its
    /// last successful flush, append `tail` (the records that came after the failure, in order),
    /// a `recorder` metadata record with `clean_finish = false`, the failure and the messages lost
    /// (`discarded` of them after the failure, besides those after the last flush), and the closing
    /// records; sync it and give it its final name (never replacing a file, as
    /// [`finish`](Self::finish)).
    ///
    /// The appended bytes go through the same [`WriteErrorSwitch`] as
    /// every other write. When they cannot be written (the disk is still full, the device still
    /// fails) the file is cut back to the last flush again and stays at its temporary name, whole
    /// records only, for `leg recover`; the error is returned.
    pub fn salvage(
        self,
        tail: &[Record],
        discarded: u64,
        dropped: u64,
        failure: &str,
    ) -> Result<Salvage, RecorderError> {
        let written_before = self.messages_written();
        let SessionWriter {
            path,
            tmp,
            overwrite,
            mcap,
            channel_ids,
            log_time_offset_ns,
            mut sequence,
            flushed: (flushed_end, flushed_per_topic),
            mut viewer,
            ..
        } = self;
        // The file without the `mcap` writer: neither its finish (which its drop would attempt)
        // nor the bytes still in its buffer reach the file.
        let (mut file, _unwritten) = mcap.into_inner().into_parts();
        let io = |e| RecorderError::io(&tmp, e);
        file.file.set_len(flushed_end).map_err(io)?;
        let mut buf = Vec::new();
        let mut appended = Tail::default();
        let mut per_topic = flushed_per_topic;
        for record in tail {
            let t = record.topic().index();
            buf.clear();
            record.encode_into(&mut buf);
            let header = mcap::records::MessageHeader {
                channel_id: channel_ids[t],
                sequence: sequence[t],
                log_time: record
                    .host_time_ns()
                    .saturating_add_signed(log_time_offset_ns),
                publish_time: record.device_time_ns(),
            };
            appended.message(&header, &buf);
            sequence[t] = sequence[t].wrapping_add(1);
            per_topic[t] += 1;
            // The log line of an event or a fault, as the writer would have written it.
            if let Some(v) = &mut viewer
                && let Some(derived) = v.picture.observe(record)
                && derived.topic() == ViewerTopic::Log
            {
                let t = derived.topic().index();
                buf.clear();
                derived.encode_into(&mut buf);
                let log_time = derived
                    .host_time_ns
                    .saturating_add_signed(log_time_offset_ns);
                let header = mcap::records::MessageHeader {
                    channel_id: v.channel_ids[t],
                    sequence: v.sequence[t],
                    log_time,
                    publish_time: log_time,
                };
                appended.message(&header, &buf);
                v.sequence[t] = v.sequence[t].wrapping_add(1);
            }
        }
        let flushed: u64 = flushed_per_topic.iter().sum();
        let messages: u64 = per_topic.iter().sum();
        let lost = written_before.saturating_sub(flushed) + discarded;
        let mut meta = BTreeMap::new();
        meta.insert("messages_written".into(), messages.to_string());
        meta.insert("messages_dropped".into(), dropped.to_string());
        meta.insert("clean_finish".into(), "false".into());
        meta.insert("write_failure".into(), failure.to_string());
        meta.insert("messages_lost_in_failure".into(), lost.to_string());
        for t in Topic::ALL {
            meta.insert(
                format!("count:{}", t.name()),
                per_topic[t.index()].to_string(),
            );
        }
        let bytes = appended.close(META_RECORDER, &meta);

        let written = file
            .seek(SeekFrom::Start(flushed_end))
            .and_then(|_| file.write_all(&bytes))
            .and_then(|()| file.flush())
            .and_then(|()| file.file.sync_all());
        if let Err(e) = written {
            // Back to whole records only: what `leg recover` then restores.
            let _ = file.file.set_len(flushed_end);
            return Err(io(e));
        }
        drop(file);
        persist(&tmp, &path, overwrite)?;
        Ok(Salvage {
            path,
            messages,
            appended: tail.len() as u64,
            lost,
        })
    }
}

/// Nanoseconds since the Unix epoch (0 if the clock is before it).
pub fn unix_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::OutputError;

    fn create(path: &Path, overwrite: bool) -> Result<SessionWriter, RecorderError> {
        let opts = WriterOptions {
            overwrite,
            ..WriterOptions::default()
        };
        SessionWriter::create(path, &SessionInfo::new("test"), &opts)
    }

    #[test]
    fn two_writers_of_one_path_cannot_both_start() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("one.mcap");
        let first = create(&path, false).unwrap();
        // Not even with overwrite: the first one's `.tmp` is never shared.
        for overwrite in [false, true] {
            match create(&path, overwrite) {
                Err(RecorderError::Output(OutputError::InProgress { tmp, .. })) => {
                    assert_eq!(tmp, temp_path(&path));
                }
                other => panic!("second writer: {other:?}"),
            }
        }
        first.finish(0).unwrap();
        assert!(crate::Session::load(&path).is_ok());
        // Now the file exists: refused unless overwrite.
        assert!(matches!(
            create(&path, false),
            Err(RecorderError::Output(OutputError::Exists { .. }))
        ));
        create(&path, true).unwrap().finish(0).unwrap();
    }

    #[test]
    fn a_final_name_taken_meanwhile_is_not_replaced_and_the_recording_is_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("race.mcap");
        let w = create(&path, false).unwrap();
        std::fs::write(&path, "someone else's").unwrap();
        let e = w.finish(0).unwrap_err();
        let kept = temp_path(&path);
        assert!(
            matches!(&e, RecorderError::Output(OutputError::Taken { kept: k, .. }) if *k == kept),
            "{e}"
        );
        assert!(e.to_string().contains(&kept.display().to_string()), "{e}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "someone else's");
        // The finished recording, complete, under its `.tmp` name.
        assert!(crate::Session::load(&kept).is_ok());
    }
}
