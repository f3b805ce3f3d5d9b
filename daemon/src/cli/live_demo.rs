//! `leg live-demo` (hidden): publish deterministic live state and events like the daemon does, for the
//! tests, the Python example and client developers without a bench.

use std::io::Write;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;

use crate::live::demo::{demo_phase, demo_state};
use crate::live::{
    DEFAULT_PREFIX, EventKind, EventPublisher, ExperimentPhase, LiveConfig, LiveEvent,
    LivePublisher, live_state_layout, monotonic_ns,
};

/// Arguments of `leg live-demo`.
#[derive(Debug, Args)]
pub struct LiveDemoArgs {
    /// Service-name prefix to publish under.
    #[arg(long, default_value = DEFAULT_PREFIX)]
    pub service_prefix: String,
    /// Publish rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Seconds to publish; 0 publishes until killed.
    #[arg(long, default_value_t = 0.0)]
    pub seconds: f64,
    /// Print the LiveState layout (field, offset, size, C type, unit) as JSON and exit.
    #[arg(long)]
    pub print_layout: bool,
}

/// Run `leg live-demo`.
pub fn run(args: &LiveDemoArgs) -> Result<()> {
    if args.print_layout {
        let layout = serde_json::json!({
            "type_name": crate::live::LIVE_STATE_TYPE_NAME,
            "size": core::mem::size_of::<crate::live::LiveState>(),
            "align": core::mem::align_of::<crate::live::LiveState>(),
            "fields": live_state_layout(),
        });
        println!("{layout}");
        return Ok(());
    }
    if !(args.rate > 0.0 && args.rate <= 10_000.0) {
        bail!("--rate must be in (0, 10000] Hz, got {}", args.rate);
    }
    if !(args.seconds >= 0.0 && args.seconds.is_finite()) {
        bail!("--seconds must be ≥ 0, got {}", args.seconds);
    }
    let config = LiveConfig::with_prefix(args.service_prefix.clone());
    let mut publisher = LivePublisher::new(&config).context("starting the live-state publisher")?;
    let events = EventPublisher::new(&config).context("starting the event publisher")?;
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let total = if args.seconds > 0.0 {
        Some((args.seconds * args.rate).ceil() as u64)
    } else {
        None
    };
    events.emit(LiveEvent::new(
        EventKind::ExperimentStarted,
        monotonic_ns(),
        0,
        0,
        0,
        "live-demo",
    ))?;
    let mut cycle = 0u64;
    let mut phase = ExperimentPhase::Idle;
    loop {
        let now = monotonic_ns();
        let state = demo_state(cycle, now);
        let p = demo_phase(cycle);
        if p != phase {
            phase = p;
            events.emit(LiveEvent::new(
                EventKind::PhaseChanged,
                now,
                cycle,
                p as u32,
                0,
                p.name(),
            ))?;
            if p == ExperimentPhase::Aborted {
                events.emit(LiveEvent::new(
                    EventKind::Fault,
                    now,
                    cycle,
                    p as u32,
                    state.fault_flags,
                    "demo fault",
                ))?;
            }
        }
        publisher
            .publish(&state)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        // Late event subscribers get the event history without waiting for the next event.
        events.update_connections()?;
        if cycle == 0 {
            // Tests wait for this line: the service exists and holds a sample.
            println!(
                "publishing {} node {}",
                publisher.service_name(),
                publisher.node_id()
            );
            std::io::stdout().flush()?;
        }
        cycle += 1;
        if total.is_some_and(|t| cycle >= t) {
            break;
        }
        std::thread::sleep(period);
    }
    events.emit(LiveEvent::new(
        EventKind::ExperimentFinished,
        monotonic_ns(),
        cycle,
        phase as u32,
        0,
        "live-demo",
    ))?;
    Ok(())
}
