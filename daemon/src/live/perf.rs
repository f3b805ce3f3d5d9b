//! The live-state benchmark (`leg perf-live`): a publisher loop on absolute 1 kHz deadlines and N
//! subscriber threads (each with its own iceoryx2 node) measuring publish→receive latency from the
//! `publish_time_ns` stamp, plus the publish call's own cost and the loop's wake-up lateness.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::time::{Duration, Instant};

use super::clock::monotonic_ns;
use super::config::LiveConfig;
use super::demo::demo_state;
use super::error::LiveError;
use super::publisher::LivePublisher;
use super::subscriber::LiveSubscriber;

/// Cycles at the start that are not counted (connections settling, caches warming).
pub const WARMUP_CYCLES: u64 = 200;

/// How subscriber threads wait for the next sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PollMode {
    /// Poll continuously, yielding the CPU between empty polls: measures the transport latency.
    Spin,
    /// Sleep this long between polls: a light client (like `leg watch`); the latency then mostly
    /// measures the sleep, the point is the publisher's behaviour with such clients attached.
    Sleep(Duration),
}

/// Benchmark settings.
#[derive(Debug, Clone)]
pub struct PerfConfig {
    /// Service prefix (unique per run).
    pub prefix: String,
    /// Publishing duration, s.
    pub seconds: f64,
    /// Publish rate, Hz.
    pub rate_hz: f64,
    /// Number of subscriber threads.
    pub subscribers: usize,
    /// How subscribers poll.
    pub poll: PollMode,
}

/// Order statistics of a set of durations, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Maximum.
    pub max: u64,
}

impl Summary {
    /// Summarize `values` (sorted in place). Percentiles use the nearest-rank method.
    pub fn of(values: &mut [u64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        values.sort_unstable();
        let n = values.len();
        let rank = |p: f64| values[(((p * n as f64).ceil() as usize).max(1) - 1).min(n - 1)];
        Self {
            n,
            p50: rank(0.50),
            p90: rank(0.90),
            p99: rank(0.99),
            p999: rank(0.999),
            max: values[n - 1],
        }
    }
}

/// Result of one benchmark run.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PerfReport {
    /// Subscriber threads.
    pub subscribers: usize,
    /// Publish rate, Hz.
    pub rate_hz: f64,
    /// Measured duration, s.
    pub seconds: f64,
    /// Samples published after the warm-up.
    pub published: u64,
    /// Failed publish calls.
    pub publish_failures: u64,
    /// Cost of one `LivePublisher::publish` call (loan + write + send), ns.
    pub publish_cost_ns: Summary,
    /// Publish→receive latency over all subscribers, ns.
    pub latency_ns: Summary,
    /// Samples each subscriber received after the warm-up.
    pub received: Vec<u64>,
    /// Wake-up lateness of the publisher loop against its absolute deadlines, ns.
    pub lateness_ns: Summary,
    /// Cycles whose deadline had already passed by more than one period (skipped, not sent in a burst).
    pub missed_cycles: u64,
}

fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME. EINTR only
    // makes us wake early, which the caller tolerates.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

fn subscriber_thread(
    config: LiveConfig,
    poll: PollMode,
    ready: Arc<Barrier>,
    stop: Arc<AtomicBool>,
    capacity: usize,
) -> Result<Vec<u64>, LiveError> {
    let sub = LiveSubscriber::new(&config);
    ready.wait();
    let sub = sub?;
    let mut latencies = Vec::with_capacity(capacity);
    while !stop.load(Ordering::Relaxed) {
        match sub.receive()? {
            Some(s) => {
                let now = monotonic_ns();
                if s.cycle >= WARMUP_CYCLES {
                    latencies.push(now.saturating_sub(s.publish_time_ns));
                }
            }
            None => match poll {
                PollMode::Spin => std::thread::yield_now(),
                PollMode::Sleep(d) => std::thread::sleep(d),
            },
        }
    }
    Ok(latencies)
}

/// Run the benchmark.
pub fn run(cfg: &PerfConfig) -> Result<PerfReport, LiveError> {
    if !(cfg.seconds > 0.0 && cfg.rate_hz > 0.0 && cfg.rate_hz <= 100_000.0) {
        return Err(LiveError::Config(format!(
            "bad duration {} s or rate {} Hz",
            cfg.seconds, cfg.rate_hz
        )));
    }
    let config = LiveConfig {
        max_subscribers: cfg.subscribers.max(8),
        subscriber_buffer: 16,
        ..LiveConfig::with_prefix(cfg.prefix.clone())
    };
    let mut publisher = LivePublisher::new(&config)?;
    let period_ns = (1.0e9 / cfg.rate_hz) as u64;
    let cycles = (cfg.seconds * cfg.rate_hz).ceil() as u64 + WARMUP_CYCLES;
    let capacity = cycles as usize + 16;

    let ready = Arc::new(Barrier::new(cfg.subscribers + 1));
    let stop = Arc::new(AtomicBool::new(false));
    let handles: Vec<_> = (0..cfg.subscribers)
        .map(|_| {
            let (config, ready, stop, poll) =
                (config.clone(), ready.clone(), stop.clone(), cfg.poll);
            std::thread::spawn(move || subscriber_thread(config, poll, ready, stop, capacity))
        })
        .collect();
    ready.wait();
    // Wait (bounded) until every subscriber is attached.
    let attach_deadline = Instant::now() + Duration::from_secs(10);
    while publisher.subscriber_count() < cfg.subscribers && Instant::now() < attach_deadline {
        std::thread::sleep(Duration::from_millis(5));
    }

    let mut cost = Vec::with_capacity(capacity);
    let mut lateness = Vec::with_capacity(capacity);
    let mut missed = 0u64;
    let start = monotonic_ns() + 10 * period_ns;
    let mut k = 0u64;
    let mut cycle = 0u64;
    let mut published = 0u64;
    while cycle < cycles {
        let deadline = start + k * period_ns;
        sleep_until_ns(deadline);
        let wake = monotonic_ns();
        let late = wake.saturating_sub(deadline);
        // Deadlines stay on the grid: cycles whose slot already passed are skipped, not sent in a burst.
        let skip = late / period_ns;
        let state = demo_state(cycle, deadline);
        let t0 = monotonic_ns();
        let result = publisher.publish(&state);
        let t1 = monotonic_ns();
        if cycle >= WARMUP_CYCLES {
            cost.push(t1 - t0);
            lateness.push(late);
            missed += skip;
            if result.is_ok() {
                published += 1;
            }
        }
        k += 1 + skip;
        cycle += 1;
    }
    // Let subscribers drain their last samples.
    std::thread::sleep(Duration::from_millis(50));
    stop.store(true, Ordering::Relaxed);
    let mut all = Vec::new();
    let mut received = Vec::new();
    for h in handles {
        let lat = h
            .join()
            .map_err(|_| LiveError::Config("a subscriber thread panicked".into()))??;
        received.push(lat.len() as u64);
        all.extend(lat);
    }
    Ok(PerfReport {
        subscribers: cfg.subscribers,
        rate_hz: cfg.rate_hz,
        seconds: (cycles - WARMUP_CYCLES) as f64 / cfg.rate_hz,
        published,
        publish_failures: publisher.failures(),
        publish_cost_ns: Summary::of(&mut cost),
        latency_ns: Summary::of(&mut all),
        received,
        lateness_ns: Summary::of(&mut lateness),
        missed_cycles: missed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_uses_nearest_rank_percentiles() {
        let mut v: Vec<u64> = (1..=1000).rev().collect();
        let s = Summary::of(&mut v);
        assert_eq!(
            (s.n, s.p50, s.p90, s.p99, s.p999, s.max),
            (1000, 500, 900, 990, 999, 1000)
        );
        assert_eq!(Summary::of(&mut []), Summary::default());
        assert_eq!(Summary::of(&mut [7]).p99, 7);
    }
}
