//! The recorder benchmark (`leg perf-recorder`) and a paced synthetic recording used by the crash
//! test.
//!
//! [`throughput`] pushes synthetic sensor-board samples through a [`Recorder`] as fast as the writer
//! takes them (the producer waits for room, so nothing is dropped and the rate is the writer's
//! sustained rate) and reports messages/s, process CPU time per message and resident memory.
//! [`paced`] records samples at a fixed rate with the never-blocking [`Recorder::try_record`] and
//! wall-clock host times, as the daemon would.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::error::RecorderError;
use crate::info::SessionInfo;
use crate::record::Record;
use crate::recorder::Recorder;
use crate::schema::pb;
use crate::writer::{WriteSummary, WriterOptions, unix_now_ns};

/// Options of [`throughput`].
#[derive(Debug, Clone)]
pub struct PerfOptions {
    /// Messages to write.
    pub messages: u64,
    /// Output file.
    pub path: PathBuf,
    /// Queue capacity.
    pub queue: usize,
    /// Writer options.
    pub writer: WriterOptions,
}

/// Results of [`throughput`].
#[derive(Debug, Clone, PartialEq)]
pub struct PerfReport {
    /// Messages written.
    pub messages: u64,
    /// Encoded size of one synthetic sample (protobuf payload), bytes.
    pub payload_bytes: usize,
    /// Wall time from the first message to the finished file, s.
    pub seconds: f64,
    /// Sustained messages per second.
    pub messages_per_s: f64,
    /// Process CPU time (user + system, both threads) per message, ns.
    pub cpu_ns_per_message: f64,
    /// CPU utilisation: process CPU time / wall time (2.0 = both cores busy).
    pub cpu_utilisation: f64,
    /// RSS when the recorder had started, KiB.
    pub rss_start_kib: u64,
    /// RSS after the first 10 % of the messages (queue and buffers warmed up), KiB.
    pub rss_warm_kib: u64,
    /// RSS at the end, before the file is finished, KiB.
    pub rss_end_kib: u64,
    /// Highest RSS sampled, KiB.
    pub rss_peak_kib: u64,
    /// Size of the file written, bytes.
    pub file_bytes: u64,
    /// Messages dropped (0: the producer waits for room).
    pub dropped: u64,
}

/// Resident set size of this process, KiB (0 if unknown).
pub fn rss_kib() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap_or_default();
    let pages: u64 = statm
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    // SAFETY: sysconf has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    pages * u64::try_from(page).unwrap_or(4096) / 1024
}

/// User + system CPU time of this process, s.
pub fn process_cpu_s() -> f64 {
    let mut ru = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a rusage into the pointer it is given, which is valid and aligned.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, ru.as_mut_ptr()) };
    if rc != 0 {
        return 0.0;
    }
    // SAFETY: getrusage returned 0, so it initialised the struct (and zeroed() already had).
    let ru = unsafe { ru.assume_init() };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// A synthetic, realistic sensor-board sample (1 kHz stamps from `t0_ns`).
pub fn synthetic_sample(i: u64, t0_ns: u64) -> pb::SensorSample {
    let t = i as f64 * 1e-3;
    let (s, c) = (t * 3.0).sin_cos();
    pb::SensorSample {
        seq: i,
        host_time_ns: t0_ns + i * 1_000_000,
        board_time_s: t,
        raw_valid: true,
        hall_pivot_counts: 8192 + (s * 2000.0) as u32,
        hall_knee_counts: 4000 + (c * 1000.0) as u32,
        shunt_code: 2048 + (s * 300.0) as u32,
        accel_x_counts: (s * 4000.0) as i32,
        accel_y_counts: 16000 + (c * 500.0) as i32,
        accel_z_counts: 3,
        gyro_x_counts: -2,
        gyro_y_counts: 1,
        gyro_z_counts: (c * 9000.0) as i32,
        imu_fresh: true,
        q1_hall_rad: 0.4 * s,
        q2_hall_rad: 0.8 + 0.3 * c,
        current_a: 0.5 * s,
        tau2_meas_nm: 0.9 * s,
        accel_x_m_s2: 2.3 * s,
        accel_y_m_s2: 9.8 + 0.2 * c,
        accel_z_m_s2: 0.001,
        gyro_x_rad_s: 0.0,
        gyro_y_rad_s: 0.0,
        gyro_z_rad_s: 1.2 * c,
        negative_zero_mask: 0,
    }
}

/// Run the throughput benchmark; the file is left at `opts.path`.
pub fn throughput(opts: &PerfOptions) -> Result<PerfReport, RecorderError> {
    let payload_bytes = {
        let mut b = Vec::new();
        Record::Sensor(synthetic_sample(12345, 0)).encode_into(&mut b);
        b.len()
    };
    let rec = Recorder::start(
        &opts.path,
        &SessionInfo::new("bench"),
        &opts.writer,
        opts.queue,
    )?;
    let rss_start = rss_kib();
    let mut rss_warm = rss_start;
    let mut rss_peak = rss_start;
    let warm_at = (opts.messages / 10).max(1);
    let t0_ns = unix_now_ns();
    let cpu0 = process_cpu_s();
    let start = Instant::now();
    for i in 0..opts.messages {
        rec.record_blocking(Record::Sensor(synthetic_sample(i, t0_ns)))?;
        if i % 100_000 == 0 {
            let r = rss_kib();
            rss_peak = rss_peak.max(r);
            if i == (warm_at / 100_000) * 100_000 {
                rss_warm = r;
            }
        }
    }
    let rss_end = rss_kib();
    rss_peak = rss_peak.max(rss_end);
    let dropped = rec.dropped();
    let summary: WriteSummary = rec.finish()?;
    let seconds = start.elapsed().as_secs_f64();
    let cpu = process_cpu_s() - cpu0;
    Ok(PerfReport {
        messages: opts.messages,
        payload_bytes,
        seconds,
        messages_per_s: opts.messages as f64 / seconds,
        cpu_ns_per_message: cpu * 1e9 / opts.messages.max(1) as f64,
        cpu_utilisation: cpu / seconds,
        rss_start_kib: rss_start,
        rss_warm_kib: rss_warm,
        rss_end_kib: rss_end,
        rss_peak_kib: rss_peak,
        file_bytes: summary.bytes,
        dropped,
    })
}

/// Results of [`paced`].
#[derive(Debug, Clone, PartialEq)]
pub struct PacedReport {
    /// Samples offered to the recorder (each a sensor sample and a drive feedback).
    pub offered: u64,
    /// Records dropped on overflow.
    pub dropped: u64,
    /// The finished file.
    pub summary: WriteSummary,
}

/// Record `seconds` of synthetic 1-sample-per-tick data at `rate_hz` with wall-clock host times and
/// the never-blocking producer path. Calls `progress(samples)` about once per second. An existing
/// `path` is refused unless `overwrite`.
pub fn paced(
    path: &std::path::Path,
    rate_hz: f64,
    seconds: f64,
    queue: usize,
    overwrite: bool,
    mut progress: impl FnMut(u64),
) -> Result<PacedReport, RecorderError> {
    let rec = Recorder::start(
        path,
        &SessionInfo::new("bench-paced"),
        &WriterOptions {
            overwrite,
            ..WriterOptions::default()
        },
        queue,
    )?;
    let period = Duration::from_secs_f64(1.0 / rate_hz.max(1.0));
    let n = (seconds * rate_hz).round() as u64;
    let start = Instant::now();
    let mut last_report = Instant::now();
    for i in 0..n {
        let due = start + period.mul_f64(i as f64);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let host = unix_now_ns();
        let mut s = synthetic_sample(i, 0);
        s.host_time_ns = host;
        s.board_time_s = i as f64 / rate_hz;
        rec.try_record(Record::Sensor(s));
        rec.try_record(Record::Drive(pb::DriveFeedback {
            seq: i,
            host_time_ns: host,
            device_time_s: i as f64 / rate_hz,
            raw_valid: true,
            position_counts: i as i64,
            statusword: crate::convert::STATUSWORD_OPERATION_ENABLED,
            q2_opt_rad: i as f64 * 1e-3,
            ..Default::default()
        }));
        if last_report.elapsed() >= Duration::from_secs(1) {
            progress(i + 1);
            last_report = Instant::now();
        }
    }
    let dropped = rec.dropped();
    let summary = rec.finish()?;
    Ok(PacedReport {
        offered: n,
        dropped,
        summary,
    })
}
