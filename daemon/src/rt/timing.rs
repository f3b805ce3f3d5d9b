//! Cycle-timing statistics kept by the control thread without allocation: a fixed log-spaced histogram
//! of lateness and of work time, and overrun counters.

/// Number of histogram bins: 1 µs resolution up to 1 ms, then coarser up to ~1 s.
const BINS: usize = 256;

/// Quantiles and maximum of a [`DurationHistogram`] [µs].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HistogramSummary {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest value.
    pub max: f64,
}

/// A fixed-size histogram of durations in nanoseconds (allocation-free `record`).
#[derive(Debug, Clone)]
pub struct DurationHistogram {
    counts: [u64; BINS],
    total: u64,
    max_ns: u64,
}

impl Default for DurationHistogram {
    fn default() -> Self {
        Self {
            counts: [0; BINS],
            total: 0,
            max_ns: 0,
        }
    }
}

fn bin_of(ns: u64) -> usize {
    let us = ns / 1000;
    if us < 128 {
        us as usize
    } else {
        // 128 log-spaced bins from 128 µs to ~1 s: 16 bins per octave.
        let octave = 63 - us.leading_zeros() as usize; // ≥ 7
        let frac = ((us >> (octave - 4)) & 0xF) as usize;
        (128 + (octave - 7) * 16 + frac).min(BINS - 1)
    }
}

fn bin_upper_ns(b: usize) -> u64 {
    if b < 128 {
        (b as u64 + 1) * 1000
    } else {
        let octave = (b - 128) / 16 + 7;
        let frac = ((b - 128) % 16) as u64;
        ((16 + frac + 1) << (octave - 4)) * 1000
    }
}

impl DurationHistogram {
    /// Record one duration.
    pub fn record(&mut self, ns: u64) {
        self.counts[bin_of(ns)] += 1;
        self.total += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// Number of recorded values.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// Largest recorded value [ns].
    pub fn max_ns(&self) -> u64 {
        self.max_ns
    }

    /// Quantile `q` (0…1) in µs ([`quantile_ns`](Self::quantile_ns)).
    pub fn quantile_us(&self, q: f64) -> f64 {
        self.quantile_ns(q) as f64 * 1e-3
    }

    /// The distribution as the daemon's and the benchmarks' JSON reports give it.
    pub fn summary_us(&self) -> HistogramSummary {
        HistogramSummary {
            p50: self.quantile_us(0.5),
            p99: self.quantile_us(0.99),
            p999: self.quantile_us(0.999),
            max: self.max_ns as f64 * 1e-3,
        }
    }

    /// Upper edge of the bin holding quantile `q` (0…1) [ns]; 0 when empty. Resolution: 1 µs below 128 µs,
    /// 1/16 octave above.
    pub fn quantile_ns(&self, q: f64) -> u64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return bin_upper_ns(b).min(self.max_ns.max(1));
            }
        }
        self.max_ns
    }
}

/// Timing record of a control thread.
#[derive(Debug, Clone, Default)]
pub struct CycleStats {
    /// Wake-up lateness relative to the deadline.
    pub lateness: DurationHistogram,
    /// Work per cycle (wake → command sent).
    pub work: DurationHistogram,
    /// Cycles that woke more than one period late.
    pub late_cycles: u64,
    /// Grid points skipped because of late wake-ups.
    pub skipped_cycles: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_are_monotonic_and_cover_their_values() {
        let mut last = 0;
        for ns in (0..2_000_000_000u64).step_by(997_001) {
            let b = bin_of(ns);
            assert!(b >= last, "bins must not decrease");
            last = b;
            assert!(
                bin_upper_ns(b) > ns || b == BINS - 1,
                "value {ns} above its bin's upper edge"
            );
        }
    }

    #[test]
    fn quantiles_of_a_known_distribution() {
        let mut h = DurationHistogram::default();
        for us in 1..=1000u64 {
            h.record(us * 1000 - 1);
        }
        assert_eq!(h.count(), 1000);
        let p50 = h.quantile_ns(0.5);
        assert!((495_000..=520_000).contains(&p50), "p50 {p50}");
        assert!(h.quantile_ns(0.999) >= 990_000);
        assert_eq!(h.max_ns(), 999_999);
    }
}
