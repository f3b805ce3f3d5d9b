//! [`ViewerTap`]: which of a session's records the live view gets, handed over without waiting;
//! [`ViewerMsg`], what crosses to the publisher thread, and the endpoint's counters.

use std::sync::atomic::{AtomicU64, Ordering};

use crossbeam_channel::{Sender, TrySendError};
use leg_recorder::Record;
use leg_recorder::recorder::RecordTap;
use leg_recorder::schema::Topic;
use leg_recorder::viewer::LegGeometry;

/// What the publisher thread is handed.
#[derive(Debug)]
pub(crate) enum ViewerMsg {
    /// A session starts: the leg it drives and its log-time offset.
    Session {
        geometry: LegGeometry,
        log_time_offset_ns: i64,
    },
    /// One of its records.
    Record(Record),
}

/// The endpoint's counters.
#[derive(Debug, Default)]
pub struct EndpointStats {
    /// Records the tap could not queue (the publisher fell behind).
    pub dropped: AtomicU64,
    /// Messages logged on the endpoint's channels.
    pub published: AtomicU64,
    /// Sessions shown.
    pub sessions: AtomicU64,
}

/// The live view keeps every this-many-th message of each periodic channel: 100 Hz of the bench's
/// 1 kHz, what a viewer's plots and 3D panel can take over a lab network.
pub const DECIMATION: u64 = 10;

/// The session side of the live endpoint: every event and fault, and every [`DECIMATION`]-th
/// message of the periodic channels, cloned into a bounded queue (full: dropped and counted).
/// Called on the threads that record (the logger, the session thread), never the control thread.
pub struct ViewerTap {
    tx: Sender<ViewerMsg>,
    seen: [AtomicU64; Topic::ALL.len()],
    stats: std::sync::Arc<EndpointStats>,
}

impl ViewerTap {
    pub(super) fn new(tx: Sender<ViewerMsg>, stats: std::sync::Arc<EndpointStats>) -> Self {
        Self {
            tx,
            seen: [const { AtomicU64::new(0) }; Topic::ALL.len()],
            stats,
        }
    }

    /// Whether the live view gets this record.
    fn keeps(&self, record: &Record) -> bool {
        match record {
            Record::Event(_) | Record::Fault(_) => true,
            Record::Stats(_) => false,
            r => {
                let n = self.seen[r.topic().index()].fetch_add(1, Ordering::Relaxed);
                n.is_multiple_of(DECIMATION)
            }
        }
    }
}

impl RecordTap for ViewerTap {
    fn record(&self, record: &Record) {
        if !self.keeps(record) {
            return;
        }
        match self.tx.try_send(ViewerMsg::Record(record.clone())) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.stats.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use leg_recorder::schema::pb;
    use std::sync::Arc;

    #[test]
    fn every_tenth_periodic_message_and_every_event() {
        let (tx, rx) = crossbeam_channel::bounded(10_000);
        let stats = Arc::new(EndpointStats::default());
        let tap = ViewerTap::new(tx, Arc::clone(&stats));
        for k in 0..1000u64 {
            tap.record(&Record::Sensor(pb::SensorSample {
                seq: k,
                ..Default::default()
            }));
            tap.record(&Record::Drive(pb::DriveFeedback::default()));
            tap.record(&Record::Stats(pb::RecorderStats::default()));
        }
        tap.record(&leg_recorder::convert::event(1, 0.0, "stop", "x"));
        tap.record(&leg_recorder::convert::event(2, 0.0, "stop", "y"));
        let got: Vec<_> = rx.try_iter().collect();
        let sensors: Vec<u64> = got
            .iter()
            .filter_map(|m| match m {
                ViewerMsg::Record(Record::Sensor(s)) => Some(s.seq),
                _ => None,
            })
            .collect();
        assert_eq!(sensors.len(), 100);
        assert!(sensors.iter().all(|s| s % 10 == 0));
        let events = got
            .iter()
            .filter(|m| matches!(m, ViewerMsg::Record(Record::Event(_))))
            .count();
        assert_eq!(events, 2);
        assert_eq!(got.len(), 100 + 100 + 2);
        assert_eq!(stats.dropped.load(Ordering::Relaxed), 0);
    }

    #[test]
    fn a_full_queue_drops_and_counts_without_waiting() {
        let (tx, _rx) = crossbeam_channel::bounded(3);
        let stats = Arc::new(EndpointStats::default());
        let tap = ViewerTap::new(tx, Arc::clone(&stats));
        for _ in 0..10 {
            tap.record(&leg_recorder::convert::event(1, 0.0, "note", "x"));
        }
        assert_eq!(stats.dropped.load(Ordering::Relaxed), 7);
    }
}
