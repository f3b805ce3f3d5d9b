//! The deadline grid of a periodic task: deadlines are `start + k·period` and never drift. A wake-up
//! more than one period late skips the missed grid points instead of running them back to back.
//!
//! Pure logic over timestamps, so the overrun policy is tested exhaustively without sleeping.

/// What happened at a wake-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// Index of the cycle served now (grid point `start + cycle·period`).
    pub cycle: u64,
    /// How late the wake-up was relative to the deadline slept for [ns].
    pub lateness_ns: u64,
    /// Grid points skipped because the wake-up came a whole period or more late.
    pub skipped: u64,
}

/// A fixed-period deadline grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeadlineGrid {
    start_ns: u64,
    period_ns: u64,
    next_cycle: u64,
}

impl DeadlineGrid {
    /// A grid whose cycle 0 is at `start_ns`. `period_ns` must be > 0 (1 is used otherwise).
    pub fn new(start_ns: u64, period_ns: u64) -> Self {
        Self {
            start_ns,
            period_ns: period_ns.max(1),
            next_cycle: 0,
        }
    }

    /// A grid whose cycle 0 is the first instant at least one period after `now_ns` that falls
    /// `phase_ns` after a whole multiple of the period (on the same clock). Loops started this way
    /// keep a fixed phase to each other: the daemon's cycle sits at phase 0, and `leg perf-daemon`
    /// runs its bare baseline loop half a period away, so that the two never wake together and
    /// neither's lateness includes the other's work (with a random phase they sometimes did).
    pub fn aligned(now_ns: u64, period_ns: u64, phase_ns: u64) -> Self {
        let period_ns = period_ns.max(1);
        let phase_ns = phase_ns % period_ns;
        let earliest = now_ns.saturating_add(period_ns);
        let offset = (phase_ns + period_ns - earliest % period_ns) % period_ns;
        Self::new(earliest + offset, period_ns)
    }

    /// Period [ns].
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline to sleep for next.
    pub fn next_deadline_ns(&self) -> u64 {
        self.start_ns + self.next_cycle * self.period_ns
    }

    /// Account for a wake-up at `now_ns` after sleeping for [`Self::next_deadline_ns`]. Returns the cycle
    /// to serve; the next deadline is the grid point after it.
    pub fn on_wake(&mut self, now_ns: u64) -> Wake {
        let deadline = self.next_deadline_ns();
        let lateness_ns = now_ns.saturating_sub(deadline);
        let skipped = lateness_ns / self.period_ns;
        let cycle = self.next_cycle + skipped;
        self.next_cycle = cycle + 1;
        Wake {
            cycle,
            lateness_ns,
            skipped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn an_aligned_grid_starts_on_its_phase_at_least_one_period_ahead() {
        for now in [0, 1, P - 1, P, P + 1, 7 * P + 123, u64::from(u32::MAX) * 3] {
            for phase in [0, 1, P / 2, P - 1, P, 3 * P / 2] {
                let g = DeadlineGrid::aligned(now, P, phase);
                let start = g.next_deadline_ns();
                assert_eq!(start % P, phase % P, "now {now} phase {phase}");
                assert!(start >= now + P, "now {now} phase {phase}: {start}");
                assert!(start < now + 2 * P, "now {now} phase {phase}: {start}");
            }
        }
    }

    #[test]
    fn on_time_wakes_serve_consecutive_cycles() {
        let mut g = DeadlineGrid::new(10 * P, P);
        for k in 0..100 {
            let d = g.next_deadline_ns();
            assert_eq!(d, 10 * P + k * P, "deadlines stay on the grid");
            let w = g.on_wake(d + 20_000);
            assert_eq!(
                w,
                Wake {
                    cycle: k,
                    lateness_ns: 20_000,
                    skipped: 0
                }
            );
        }
    }

    #[test]
    fn late_wake_within_a_period_skips_nothing() {
        let mut g = DeadlineGrid::new(0, P);
        let w = g.on_wake(P - 1);
        assert_eq!((w.cycle, w.skipped), (0, 0));
        assert_eq!(g.next_deadline_ns(), P);
    }

    #[test]
    fn a_stall_skips_missed_points_and_keeps_the_phase() {
        let mut g = DeadlineGrid::new(0, P);
        g.on_wake(0);
        // Sleeping for cycle 1 (deadline P) but woken 50.3 ms later.
        let w = g.on_wake(P + 50 * P + 300_000);
        assert_eq!(w.skipped, 50);
        assert_eq!(w.cycle, 51);
        assert_eq!(w.lateness_ns, 50 * P + 300_000);
        // The next deadline is the next grid point, not "now + period": no drift, no burst.
        assert_eq!(g.next_deadline_ns(), 52 * P);
        let w = g.on_wake(52 * P);
        assert_eq!((w.cycle, w.skipped, w.lateness_ns), (52, 0, 0));
    }

    #[test]
    fn cycle_index_always_matches_elapsed_time() {
        // Whatever the wake-up pattern, the cycle served is the grid point at or before the wake-up,
        // and cycles never repeat.
        let mut g = DeadlineGrid::new(5, P);
        let mut now = 5;
        let mut last: Option<u64> = None;
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..10_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let jitter = if x.is_multiple_of(50) {
                (x >> 8) % (80 * P)
            } else {
                (x >> 8) % (P / 5)
            };
            now = now.max(g.next_deadline_ns()) + jitter;
            let w = g.on_wake(now);
            assert_eq!(
                w.cycle,
                (now - 5) / P,
                "served cycle is the latest grid point"
            );
            if let Some(l) = last {
                assert_eq!(w.cycle, l + 1 + w.skipped);
            }
            last = Some(w.cycle);
        }
    }
}
