//! Mapping of board timestamps to host monotonic time: offset plus drift, robust to receive jitter.
//!
//! Every frame gives a pair (board time b, host receive time h). The receive time is the sample
//! instant in host time plus a delay that is never below some minimum (serial transmission, USB
//! polling, wake-up) and often far above it (scheduling jitter, a preempted VM stalling for tens
//! of milliseconds). Delays only ever push points *up*, so the method fits the **lower envelope**
//! of d = h − b against b:
//!
//! 1. points are grouped into buckets of board time ([`TimeMapperConfig::bucket_us`], 100 ms) and
//!    only each bucket's minimum of d is kept (the least-delayed frame of the bucket);
//! 2. a sliding window keeps the last [`TimeMapperConfig::window_buckets`] buckets (30 s);
//! 3. the line is the one that lies below every bucket minimum and minimizes the summed vertical
//!    distance to them — an edge of their lower convex hull, the one spanning their mean board time
//!    (the linear-programming clock-skew estimator of Moon, Skelly & Towsley, 1999).
//!
//! The line's slope is the relative rate of the two clocks (the drift) and its height the offset.
//! The mapped time is the sample instant plus the *minimum* link delay, which no receiver can
//! observe; subtract a known constant (e.g. a frame's transmission time) if it matters. Accuracy
//! on simulated drift and jitter is measured by `drivers/tests/sensor_board_time_map.rs` and given
//! in `docs/protocol-sensor-board.md`.

use std::collections::VecDeque;

/// Parameters of the [`TimeMapper`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeMapperConfig {
    /// Width of a bucket of board time [µs]; one minimum is kept per bucket.
    pub bucket_us: u64,
    /// Number of buckets in the sliding window.
    pub window_buckets: usize,
    /// A board timestamp this far behind the last one [µs] means the board restarted: start over.
    pub reset_backstep_us: u64,
    /// Until the observations span this much board time [µs], only the offset is estimated
    /// (drift 0): over short spans the slope of the envelope is dominated by its noise.
    pub min_drift_span_us: u64,
    /// Largest plausible rate error of the board clock [ppm]; steeper envelopes (a sender that
    /// falls behind, a short window) are clamped to it, keeping the line below every point.
    pub max_drift_ppm: f64,
}

impl Default for TimeMapperConfig {
    fn default() -> Self {
        Self {
            bucket_us: 100_000,
            window_buckets: 300,
            reset_backstep_us: 1_000_000,
            min_drift_span_us: 1_000_000,
            max_drift_ppm: 1000.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    /// Board time since the origin [s].
    x: f64,
    /// Host minus board time, relative to the origin [s].
    y: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Line {
    x0: f64,
    y0: f64,
    slope: f64,
}

impl Line {
    fn at(&self, x: f64) -> f64 {
        self.y0 + self.slope * (x - self.x0)
    }
}

/// Board-time → host-time mapper (see the module documentation for the method).
#[derive(Debug, Clone)]
pub struct TimeMapper {
    cfg: TimeMapperConfig,
    /// Board time [µs] and host time [s] of the first observation.
    origin: Option<(u64, f64)>,
    last_board_us: u64,
    closed: VecDeque<Point>,
    current: Option<(u64, Point)>,
    fit: Option<Line>,
    resets: u64,
}

impl Default for TimeMapper {
    fn default() -> Self {
        Self::new(TimeMapperConfig::default())
    }
}

impl TimeMapper {
    /// A mapper with no observations.
    pub fn new(cfg: TimeMapperConfig) -> Self {
        Self {
            cfg: TimeMapperConfig {
                bucket_us: cfg.bucket_us.max(1),
                window_buckets: cfg.window_buckets.max(2),
                ..cfg
            },
            origin: None,
            last_board_us: 0,
            closed: VecDeque::new(),
            current: None,
            fit: None,
            resets: 0,
        }
    }

    /// Add one observation: board timestamp [µs] and host receive time [s, any monotonic origin].
    pub fn observe(&mut self, board_us: u64, host_s: f64) {
        if !host_s.is_finite() {
            return;
        }
        if self.origin.is_some()
            && board_us.saturating_add(self.cfg.reset_backstep_us) < self.last_board_us
        {
            self.reset();
            self.resets += 1;
        }
        let (b0, h0) = *self.origin.get_or_insert((board_us, host_s));
        self.last_board_us = self.last_board_us.max(board_us);
        let x = (board_us as f64 - b0 as f64) * 1e-6;
        let p = Point {
            x,
            y: (host_s - h0) - x,
        };
        let bucket = board_us / self.cfg.bucket_us;
        match &mut self.current {
            Some((b, cur)) if *b == bucket => {
                if p.y < cur.y {
                    *cur = p;
                    self.refit();
                }
            }
            Some((b, cur)) if bucket > *b => {
                let done = *cur;
                self.current = Some((bucket, p));
                self.closed.push_back(done);
                while self.closed.len() >= self.cfg.window_buckets {
                    self.closed.pop_front();
                }
                self.refit();
            }
            Some(_) => {} // slightly out-of-order timestamp within the reset tolerance: ignore
            None => {
                self.current = Some((bucket, p));
                self.refit();
            }
        }
    }

    /// Forget everything (the board restarted).
    pub fn reset(&mut self) {
        self.origin = None;
        self.last_board_us = 0;
        self.closed.clear();
        self.current = None;
        self.fit = None;
    }

    /// Times the mapper started over because the board clock jumped back.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Host time [s, same origin as the observations] of the board instant `board_us`, if any
    /// observation was made since the last reset.
    pub fn map(&self, board_us: u64) -> Option<f64> {
        let ((b0, h0), line) = (self.origin?, self.fit?);
        let x = (board_us as f64 - b0 as f64) * 1e-6;
        Some(h0 + x + line.at(x))
    }

    /// Board clock rate error [ppm]: positive when the board clock runs fast against the host's.
    /// `None` until two buckets have been seen.
    pub fn board_drift_ppm(&self) -> Option<f64> {
        if !self.drift_estimated() {
            return None;
        }
        let s = self.fit?.slope;
        Some((1.0 / (1.0 + s) - 1.0) * 1e6)
    }

    fn drift_estimated(&self) -> bool {
        match (self.closed.front(), self.current) {
            (Some(first), Some((_, last))) => {
                last.x - first.x >= self.cfg.min_drift_span_us as f64 * 1e-6
            }
            _ => false,
        }
    }

    fn points(&self) -> impl Iterator<Item = Point> + '_ {
        self.closed
            .iter()
            .copied()
            .chain(self.current.map(|(_, p)| p))
    }

    fn refit(&mut self) {
        let n = self.points().count();
        if n == 0 {
            self.fit = None;
            return;
        }
        if !self.drift_estimated() {
            // Warm-up: offset only, from the lowest point.
            let low = self.points().fold(None::<Point>, |m, p| match m {
                Some(m) if m.y <= p.y => Some(m),
                _ => Some(p),
            });
            self.fit = low.map(|p| Line {
                x0: p.x,
                y0: p.y,
                slope: 0.0,
            });
            return;
        }
        let mean_x = self.points().map(|p| p.x).sum::<f64>() / n as f64;
        // Lower convex hull (Andrew's monotone chain); points are already sorted by x.
        let mut hull: Vec<Point> = Vec::with_capacity(n);
        for p in self.points() {
            while hull.len() >= 2 {
                let (a, b) = (hull[hull.len() - 2], hull[hull.len() - 1]);
                let cross = (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
                if cross <= 0.0 {
                    hull.pop();
                } else {
                    break;
                }
            }
            hull.push(p);
        }
        let line = match hull.as_slice() {
            [] => return,
            [p] => Line {
                x0: p.x,
                y0: p.y,
                slope: 0.0,
            },
            _ => {
                let k = hull
                    .windows(2)
                    .position(|w| w[1].x >= mean_x)
                    .unwrap_or(hull.len() - 2);
                let (a, b) = (hull[k], hull[k + 1]);
                let dx = b.x - a.x;
                let slope = if dx > 0.0 { (b.y - a.y) / dx } else { 0.0 };
                let max = self.cfg.max_drift_ppm.abs() * 1e-6;
                if slope.abs() <= max {
                    Line {
                        x0: a.x,
                        y0: a.y,
                        slope,
                    }
                } else {
                    let slope = slope.clamp(-max, max);
                    let y0 = hull
                        .iter()
                        .map(|p| p.y - slope * (p.x - mean_x))
                        .fold(f64::INFINITY, f64::min);
                    Line {
                        x0: mean_x,
                        y0,
                        slope,
                    }
                }
            }
        };
        self.fit = Some(line);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_pairs_give_the_exact_offset_and_drift() {
        let mut m = TimeMapper::default();
        let ppm = 50.0;
        for k in 0..10_000u64 {
            let t = k as f64 * 1e-3;
            let board = 7_000_000 + (t * (1.0 + ppm * 1e-6) * 1e6).round() as u64;
            m.observe(board, 100.0 + t);
        }
        let d = m.board_drift_ppm().unwrap_or(f64::NAN);
        assert!((d - ppm).abs() < 0.5, "drift {d}");
        let mut short = TimeMapper::default();
        for k in 0..800u64 {
            short.observe(k * 1000, k as f64 * 1e-3);
        }
        assert_eq!(
            short.board_drift_ppm(),
            None,
            "no drift estimate over 0.8 s"
        );
        let board = 7_000_000 + (4.0 * (1.0 + ppm * 1e-6) * 1e6).round() as u64;
        let h = m.map(board).unwrap_or(f64::NAN);
        assert!((h - 104.0).abs() < 3e-6, "mapped {h}");
    }

    #[test]
    fn late_points_do_not_pull_the_envelope_up() {
        let mut m = TimeMapper::default();
        for k in 0..3000u64 {
            let late = if k % 7 == 0 { 0.0 } else { 0.02 };
            m.observe(k * 1000, k as f64 * 1e-3 + late);
        }
        let h = m.map(2_000_000).unwrap_or(f64::NAN);
        assert!((h - 2.0).abs() < 1e-9, "mapped {h}");
    }

    #[test]
    fn implausible_drift_is_clamped_and_the_line_stays_below() {
        let mut m = TimeMapper::default();
        // A sender falling behind by 1 % looks like a 1 % slow board clock.
        for k in 0..3000u64 {
            m.observe(k * 1000, k as f64 * 1.01e-3);
        }
        let d = m.board_drift_ppm().unwrap_or(f64::NAN);
        assert!((d + 1000.0).abs() < 1.0, "clamped drift {d}");
        for k in (0..3000u64).step_by(100) {
            let h = m.map(k * 1000).unwrap_or(f64::NAN);
            assert!(
                h <= k as f64 * 1.01e-3 + 1e-9,
                "mapped time above an observation at {k}"
            );
        }
    }

    #[test]
    fn board_restart_resets_the_mapping() {
        let mut m = TimeMapper::default();
        for k in 0..2000u64 {
            m.observe(50_000_000 + k * 1000, k as f64 * 1e-3);
        }
        m.observe(1000, 10.0);
        assert_eq!(m.resets(), 1);
        assert_eq!(m.map(1000), Some(10.0));
        assert_eq!(m.board_drift_ppm(), None);
    }
}
