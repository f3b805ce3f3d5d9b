//! SYNC producer on a fixed time grid.

use std::time::{Duration, Instant};

use super::cob::SYNC;
use crate::can::CanFrame;

/// Produces SYNC frames on the grid `start + k·period`. A late call sends one SYNC for the current
/// slot and skips the missed ones (never a burst), counting them.
#[derive(Debug, Clone)]
pub struct SyncProducer {
    period: Duration,
    next: Instant,
    sent: u64,
    skipped: u64,
}

impl SyncProducer {
    /// A producer whose first SYNC is due at `start`.
    pub fn new(period: Duration, start: Instant) -> Self {
        Self {
            period: period.max(Duration::from_micros(100)),
            next: start,
            sent: 0,
            skipped: 0,
        }
    }

    /// The SYNC frame (COB-ID 0x080, no counter).
    pub fn frame() -> CanFrame {
        CanFrame::fixed(SYNC, &[])
    }

    /// When the next SYNC is due.
    pub fn next_due(&self) -> Instant {
        self.next
    }

    /// SYNCs produced so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Slots skipped because the caller was late by more than a period.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The SYNC frame if one is due at `now`; advances the grid.
    pub fn poll(&mut self, now: Instant) -> Option<CanFrame> {
        if now < self.next {
            return None;
        }
        let late = now.duration_since(self.next);
        let missed = (late.as_nanos() / self.period.as_nanos().max(1)) as u64;
        self.skipped += missed;
        self.next += self.period * (missed as u32 + 1);
        self.sent += 1;
        Some(Self::frame())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stays_on_the_grid_and_skips_missed_slots() {
        let t0 = Instant::now();
        let p = Duration::from_millis(10);
        let mut s = SyncProducer::new(p, t0);
        assert_eq!(s.poll(t0).map(|f| f.id()), Some(0x80));
        assert!(s.poll(t0 + Duration::from_millis(9)).is_none());
        assert!(s.poll(t0 + Duration::from_millis(13)).is_some());
        assert_eq!(s.next_due(), t0 + 2 * p, "grid kept despite the late call");
        assert!(s.poll(t0 + Duration::from_millis(55)).is_some());
        assert_eq!(s.skipped(), 3, "slots 2, 3, 4 skipped, slot 5 sent");
        assert_eq!(s.next_due(), t0 + 6 * p);
        assert_eq!(s.sent(), 3);
    }
}
