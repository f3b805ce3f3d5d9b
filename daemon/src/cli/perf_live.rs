//! `leg perf-live`: measure live-state publish cost and publish→subscriber latency.

use std::time::Duration;

use anyhow::{Result, bail};
use clap::Args;

use crate::live::perf::{PerfConfig, PerfReport, PollMode, Summary, run as run_bench};

/// Arguments of `leg perf-live`.
#[derive(Debug, Args)]
pub struct PerfLiveArgs {
    /// Seconds per run.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Subscriber threads; repeat or comma-separate for several runs (e.g. `0,1,8`).
    #[arg(long, value_delimiter = ',', default_value = "1,8")]
    pub subscribers: Vec<usize>,
    /// Publish rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Subscribers sleep this many µs between empty polls; 0 polls continuously (yielding).
    #[arg(long, default_value_t = 0)]
    pub poll_us: u64,
    /// Print the reports as JSON.
    #[arg(long)]
    pub json: bool,
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

fn row(name: &str, s: &Summary) -> String {
    format!(
        "  {name:<22} n={:<8} p50 {:>9.2} µs  p90 {:>9.2} µs  p99 {:>9.2} µs  p99.9 {:>9.2} µs  max {:>10.2} µs",
        s.n,
        us(s.p50),
        us(s.p90),
        us(s.p99),
        us(s.p999),
        us(s.max)
    )
}

fn print_report(r: &PerfReport) {
    println!(
        "subscribers {}  rate {} Hz  {:.1} s  published {}  failures {}  missed cycles {}  received {:?}",
        r.subscribers,
        r.rate_hz,
        r.seconds,
        r.published,
        r.publish_failures,
        r.missed_cycles,
        r.received
    );
    println!("{}", row("publish cost", &r.publish_cost_ns));
    println!("{}", row("publish→receive", &r.latency_ns));
    println!("{}", row("loop wake lateness", &r.lateness_ns));
}

/// Run `leg perf-live`.
pub fn run(args: &PerfLiveArgs) -> Result<()> {
    if args.subscribers.is_empty() {
        bail!("--subscribers needs at least one value");
    }
    let poll = if args.poll_us == 0 {
        PollMode::Spin
    } else {
        PollMode::Sleep(Duration::from_micros(args.poll_us))
    };
    let mut reports = Vec::new();
    for (i, &n) in args.subscribers.iter().enumerate() {
        let cfg = PerfConfig {
            prefix: format!("leg-bench-{}-{i}", std::process::id()),
            seconds: args.seconds,
            rate_hz: args.rate,
            subscribers: n,
            poll,
        };
        let r = run_bench(&cfg)?;
        if !args.json {
            print_report(&r);
        }
        reports.push(r);
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    }
    Ok(())
}
