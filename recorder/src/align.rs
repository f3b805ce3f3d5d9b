//! The aligned dataset for identification: the sensor-board and drive streams of a session, aligned
//! onto a uniform grid on the sensor board's clock, with a report of gaps and drops.
//!
//! The grid runs on the board's timestamps, the steady time base of the samples (host receive times
//! jitter, and on the lock-step simulated bench they even stop while the host stalls). Each grid
//! instant takes the latest board sample at or before it (sample and hold, consistent with the
//! zero-order hold of the torque; a quarter-period tolerance absorbs timestamp rounding) and the drive
//! feedback received nearest in host time to that sample (on a synchronous bench both answer the same
//! SYNC). A grid instant whose sample is older than 1.5 nominal periods, or whose drive feedback is
//! further than that from the sample, lies in a gap and is counted in
//! [`GapReport::grid_points_in_gaps`].

use leg_estimator::RigConfig;
use leg_estimator::interchange::InterchangeRow;

use crate::error::RecorderError;
use crate::reader::Session;
use crate::schema::{Topic, pb};

/// A stretch where a stream delivered nothing for more than 1.5 nominal periods.
#[derive(Debug, Clone, PartialEq)]
pub struct Gap {
    /// Host time of the last sample before the gap, s since the stream's first sample.
    pub start_s: f64,
    /// Host time of the first sample after the gap, s since the stream's first sample.
    pub end_s: f64,
    /// Samples missing (interval / nominal period − 1, rounded).
    pub missing: u64,
}

/// Gap statistics of one stream.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamGaps {
    /// Topic name.
    pub topic: String,
    /// Number of samples.
    pub samples: usize,
    /// Median interval between samples, s (0 with fewer than two samples).
    pub nominal_period_s: f64,
    /// Longest interval between samples, s.
    pub max_interval_s: f64,
    /// The gaps.
    pub gaps: Vec<Gap>,
    /// Samples missing according to jumps of the sequence number.
    pub seq_missing: u64,
}

impl StreamGaps {
    /// Total samples missing in gaps.
    pub fn missing_in_gaps(&self) -> u64 {
        self.gaps.iter().map(|g| g.missing).sum()
    }
}

/// Analyse a stream given its host times (ns) and, optionally, sequence numbers.
pub fn stream_gaps(topic: &str, times_ns: &[u64], seqs: Option<&[u64]>) -> StreamGaps {
    let mut t: Vec<u64> = times_ns.to_vec();
    t.sort_unstable();
    let mut intervals: Vec<u64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let max_interval = intervals.iter().copied().max().unwrap_or(0);
    let nominal = if intervals.is_empty() {
        0
    } else {
        let mid = intervals.len() / 2;
        *intervals.select_nth_unstable(mid).1
    };
    let mut gaps = Vec::new();
    if nominal > 0 {
        let t0 = t[0];
        for w in t.windows(2) {
            let d = w[1] - w[0];
            if d as f64 > 1.5 * nominal as f64 {
                gaps.push(Gap {
                    start_s: (w[0] - t0) as f64 * 1e-9,
                    end_s: (w[1] - t0) as f64 * 1e-9,
                    missing: ((d as f64 / nominal as f64).round() as u64).saturating_sub(1),
                });
            }
        }
    }
    let seq_missing = seqs.map_or(0, |s| {
        s.windows(2)
            .map(|w| w[1].saturating_sub(w[0]).saturating_sub(1))
            .sum()
    });
    StreamGaps {
        topic: topic.to_string(),
        samples: t.len(),
        nominal_period_s: nominal as f64 * 1e-9,
        max_interval_s: max_interval as f64 * 1e-9,
        gaps,
        seq_missing,
    }
}

/// Gaps and drops of an aligned dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct GapReport {
    /// Per-stream statistics (sensor board, drive feedback).
    pub streams: Vec<StreamGaps>,
    /// Messages the recorder dropped on queue overflow, if the file says.
    pub recorder_dropped: Option<u64>,
    /// Grid points.
    pub grid_points: usize,
    /// Grid points whose held sample (of either stream) is older than 1.5 nominal periods.
    pub grid_points_in_gaps: usize,
}

impl GapReport {
    /// Whether nothing is missing anywhere.
    pub fn is_clean(&self) -> bool {
        self.grid_points_in_gaps == 0
            && self.recorder_dropped.unwrap_or(0) == 0
            && self
                .streams
                .iter()
                .all(|s| s.gaps.is_empty() && s.seq_missing == 0)
    }
}

/// What `leg identify` consumes: rows on a uniform grid, the rig and the gap report.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignedDataset {
    /// Grid rate, Hz.
    pub rate_hz: f64,
    /// One row per grid instant; `t` = board time of the first aligned sample + k / rate.
    pub rows: Vec<InterchangeRow>,
    /// The rig configuration from the session's metadata.
    pub rig: RigConfig,
    /// Gaps and drops.
    pub gaps: GapReport,
}

/// Latest index `i` (in time order) with `times[i] <= t`, or None.
fn latest_at_or_before(times: &[u64], t: u64) -> Option<usize> {
    times.partition_point(|&x| x <= t).checked_sub(1)
}

/// Index of the time in `times` (sorted) nearest to `t`, or None when empty.
fn nearest(times: &[u64], t: u64) -> Option<usize> {
    let k = times.partition_point(|&x| x < t);
    match (k.checked_sub(1), (k < times.len()).then_some(k)) {
        (Some(a), Some(b)) => Some(if t - times[a] <= times[b] - t { a } else { b }),
        (a, b) => a.or(b),
    }
}

/// Align a session onto a grid at `rate_hz` (see the module docs).
pub fn align(session: &Session, rate_hz: f64) -> Result<AlignedDataset, RecorderError> {
    let invalid = |message: String| RecorderError::Invalid {
        path: session.path.clone(),
        message,
    };
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(invalid(format!("grid rate must be > 0 Hz, got {rate_hz}")));
    }
    let rig = session.rig()?;
    // Sensor samples in board-clock order (their own, steady time base); drive feedback in
    // host-time order.
    let mut sensors: Vec<_> = session.sensors.iter().collect();
    sensors.sort_by(|a, b| a.board_time_s.total_cmp(&b.board_time_s));
    let mut drive: Vec<_> = session.drive.iter().collect();
    drive.sort_by_key(|d| d.host_time_ns);
    let (Some(s0), Some(_)) = (sensors.first(), drive.first()) else {
        return Err(invalid(
            "aligning needs both /sensors/board and /drive/feedback messages".into(),
        ));
    };
    let board_ns = |t: f64| ((t - s0.board_time_s) * 1e9).round().max(0.0) as u64;
    let sb: Vec<u64> = sensors.iter().map(|s| board_ns(s.board_time_s)).collect();
    let mut st: Vec<u64> = session.sensors.iter().map(|s| s.host_time_ns).collect();
    st.sort_unstable();
    let dt: Vec<u64> = drive.iter().map(|d| d.host_time_ns).collect();
    let sseq: Vec<u64> = session.sensors.iter().map(|s| s.seq).collect();
    let dseq: Vec<u64> = session.drive.iter().map(|d| d.seq).collect();
    let sg = stream_gaps(Topic::SensorBoard.name(), &sb, Some(&sseq));
    let dg = stream_gaps(Topic::DriveFeedback.name(), &dt, Some(&dseq));

    // On the lock-step simulated bench every SYNC produces exactly one board sample and one TPDO set
    // (the daemon records `pairing = one_to_one`): pair them by SYNC, counted from each stream's first
    // message by its sequence number (the board's frame counter; the drive bridge's TPDO-set index),
    // so a message lost in either stream leaves the rest paired. Receive times cannot tell which
    // answer belongs to which SYNC when one path is slower than half a period.
    let meta = |key: &str| {
        session
            .metadata
            .get("session")
            .and_then(|m| m.get(key))
            .map(String::as_str)
    };
    let one_to_one = meta("pairing") == Some("one_to_one");
    let by_sync = if !one_to_one {
        None
    } else if meta("drive_seq") == Some("tpdo_set") {
        Some(sync_pairs(&sensors, &drive))
    } else if sensors.len() == drive.len() {
        // Recorded before drive records were numbered by SYNC: pair by order when nothing is missing.
        Some((0..sensors.len()).map(Some).collect())
    } else {
        None
    };
    let s_tol = (sg.nominal_period_s * 0.25e9) as u64;
    let s_stale = (sg.nominal_period_s * 1.5e9) as u64;
    let d_stale = (dg.nominal_period_s * 0.75e9) as u64;
    // The span where both streams exist, on the board clock.
    let first_with_drive = sensors
        .iter()
        .position(|s| s.host_time_ns + d_stale >= dt[0])
        .unwrap_or(sensors.len());
    let last_with_drive = sensors
        .iter()
        .rposition(|s| s.host_time_ns <= dt[dt.len() - 1] + d_stale)
        .unwrap_or(0);
    if first_with_drive >= sensors.len() || last_with_drive < first_with_drive {
        return Err(invalid(
            "the sensor and drive streams do not overlap in time".into(),
        ));
    }
    let start = sb[first_with_drive];
    let end = sb[last_with_drive];
    let span_s = end.saturating_sub(start) as f64 * 1e-9;
    let n = (span_s * rate_hz + 1e-6).floor() as usize + 1;
    let mut rows = Vec::with_capacity(n);
    let mut in_gaps = 0usize;
    for k in 0..n {
        let g = start + (k as f64 * 1e9 / rate_hz).round() as u64;
        let Some(i) = latest_at_or_before(&sb, g + s_tol) else {
            continue;
        };
        let s = sensors[i];
        // The drive feedback received nearest in host time to this sample (both answer the same
        // SYNC on a synchronous bench).
        // A sample whose TPDO set was lost takes the nearest one in time, and counts as in a gap.
        let paired = by_sync.as_ref().and_then(|pairs| pairs[i]);
        let Some(j) = paired.or_else(|| nearest(&dt, s.host_time_ns)) else {
            continue;
        };
        let d = drive[j];
        let stale = (s_stale > 0 && g.saturating_sub(sb[i]) > s_stale)
            || (by_sync.is_some() && paired.is_none())
            || (by_sync.is_none()
                && d_stale > 0
                && d.host_time_ns.abs_diff(s.host_time_ns) > d_stale.max(s_stale));
        if stale {
            in_gaps += 1;
        }
        let mut row = crate::convert::sensor_row(s, d.q2_opt_rad);
        row.t = s0.board_time_s + g as f64 * 1e-9;
        rows.push(row);
    }
    Ok(AlignedDataset {
        rate_hz,
        gaps: GapReport {
            streams: vec![sg, dg],
            recorder_dropped: session.recorder_dropped(),
            grid_points: rows.len(),
            grid_points_in_gaps: in_gaps,
        },
        rows,
        rig,
    })
}

/// For each board sample (sorted by board time), the drive message of the same SYNC: the one whose
/// sequence number is as far from the drive stream's first as the sample's is from the board stream's
/// first. `None` where that drive message is missing.
fn sync_pairs(sensors: &[&pb::SensorSample], drive: &[&pb::DriveFeedback]) -> Vec<Option<usize>> {
    let (Some(s0), Some(d0)) = (sensors.first(), drive.iter().map(|d| d.seq).min()) else {
        return vec![None; sensors.len()];
    };
    let index: std::collections::HashMap<u64, usize> = drive
        .iter()
        .enumerate()
        .map(|(j, d)| (d.seq - d0, j))
        .collect();
    sensors
        .iter()
        .map(|s| {
            s.seq
                .checked_sub(s0.seq)
                .and_then(|k| index.get(&k).copied())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_found_where_samples_are_missing() {
        // 1 kHz with samples 100..=149 missing.
        let times: Vec<u64> = (0..1000u64)
            .filter(|k| !(100..150).contains(k))
            .map(|k| k * 1_000_000)
            .collect();
        let seqs: Vec<u64> = (0..1000u64).filter(|k| !(100..150).contains(k)).collect();
        let g = stream_gaps("/x", &times, Some(&seqs));
        assert_eq!(g.gaps.len(), 1);
        assert_eq!(g.gaps[0].missing, 50);
        assert_eq!(g.seq_missing, 50);
        assert!((g.nominal_period_s - 1e-3).abs() < 1e-12);
        assert!((g.gaps[0].start_s - 0.099).abs() < 1e-9);
    }

    #[test]
    fn lockstep_pairing_follows_the_sync_across_a_message_lost_in_either_stream() {
        // SYNC k answered by board frame 100 + k and TPDO set k; board frame of SYNC 30 and TPDO set
        // of SYNC 50 lost. Pairing by order would shift every pair after the first loss.
        let sensors: Vec<pb::SensorSample> = (0..100u64)
            .filter(|&k| k != 30)
            .map(|k| pb::SensorSample {
                seq: 100 + k,
                ..Default::default()
            })
            .collect();
        let drive: Vec<pb::DriveFeedback> = (0..100u64)
            .filter(|&k| k != 50)
            .map(|k| pb::DriveFeedback {
                seq: k,
                q2_opt_rad: k as f64,
                ..Default::default()
            })
            .collect();
        let s: Vec<&pb::SensorSample> = sensors.iter().collect();
        let d: Vec<&pb::DriveFeedback> = drive.iter().collect();
        let pairs = sync_pairs(&s, &d);
        assert_eq!(pairs.len(), s.len());
        for (i, p) in pairs.iter().enumerate() {
            let k = s[i].seq - 100;
            match p {
                Some(j) => assert_eq!(d[*j].q2_opt_rad, k as f64, "SYNC {k}"),
                None => assert_eq!(k, 50, "only the lost TPDO set is unpaired"),
            }
        }
        assert_eq!(pairs.iter().filter(|p| p.is_none()).count(), 1);
    }

    #[test]
    fn align_at_native_rate_reproduces_samples_and_counts_gap_points() {
        use crate::convert::{import_rows, session_rows};
        use crate::info::SessionInfo;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.mcap");
        let rig = RigConfig::default();
        // 1 kHz rows with a 20-sample hole.
        let rows: Vec<InterchangeRow> = (0..500u64)
            .filter(|k| !(200..220).contains(k))
            .map(|k| InterchangeRow {
                t: k as f64 / 1000.0,
                q1_hall: k as f64,
                q2_opt: -(k as f64),
                ..Default::default()
            })
            .collect();
        let mut info = SessionInfo::new("import");
        info.rig = Some(rig.clone());
        import_rows(&path, &rows, &rig, &info, false).unwrap();
        let s = Session::load(&path).unwrap();
        let a = align(&s, 1000.0).unwrap();
        assert_eq!(a.rows.len(), 500);
        // Outside the hole the grid picks exactly the sample of that instant.
        for (k, r) in a.rows.iter().enumerate() {
            let expect = if (200..220).contains(&k) {
                199.0
            } else {
                k as f64
            };
            assert_eq!(r.q1_hall, expect, "grid point {k}");
            assert_eq!(r.q2_opt, -expect);
        }
        // Points 201..=219 hold a sample older than 1.5 periods (200 is 1 period old).
        assert_eq!(a.gaps.grid_points_in_gaps, 19);
        assert_eq!(a.gaps.streams[0].gaps.len(), 1);
        assert_eq!(a.gaps.streams[0].missing_in_gaps(), 20);
        assert!(!a.gaps.is_clean());
        // Half rate: every other sample.
        let h = align(&s, 500.0).unwrap();
        assert_eq!(h.rows.len(), 250);
        assert_eq!(h.rows[10].q1_hall, 20.0);
        assert_eq!(session_rows(&s).unwrap().len(), 480);
    }
}
