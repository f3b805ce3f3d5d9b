//! `leg watch`: subscribe read-only to the daemon's live state and show it in the terminal.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;

use crate::live::{
    DEFAULT_PREFIX, EventSubscriber, ExperimentPhase, LiveConfig, LiveError, LiveEvent, LiveState,
    LiveSubscriber, fault, monotonic_ns,
};

/// Arguments of `leg watch`.
#[derive(Debug, Args)]
pub struct WatchArgs {
    /// Service-name prefix the daemon publishes under.
    #[arg(long, default_value = DEFAULT_PREFIX)]
    pub service_prefix: String,
    /// Print one sample as JSON and exit.
    #[arg(long)]
    pub once: bool,
    /// Exit after printing this many samples.
    #[arg(long)]
    pub count: Option<u64>,
    /// Print JSON lines instead of the human-readable view.
    #[arg(long)]
    pub json: bool,
    /// Refresh rate, Hz.
    #[arg(long, default_value_t = 10.0)]
    pub rate: f64,
    /// Seconds to wait for the first sample (and after which a silent daemon is reported).
    #[arg(long, default_value_t = 3.0)]
    pub timeout: f64,
}

/// Run `leg watch`.
pub fn run(args: &WatchArgs) -> Result<()> {
    if !(args.rate > 0.0 && args.rate <= 1000.0) {
        bail!("--rate must be in (0, 1000] Hz, got {}", args.rate);
    }
    if !(args.timeout > 0.0 && args.timeout.is_finite()) {
        bail!(
            "--timeout must be a positive number of seconds, got {}",
            args.timeout
        );
    }
    let config = LiveConfig::with_prefix(args.service_prefix.clone());
    let sub = match LiveSubscriber::new(&config) {
        Ok(s) => s,
        Err(e @ LiveError::NotPublished { .. }) => bail!("{e}"),
        Err(e) => return Err(e).context("subscribing to live state"),
    };
    // Events are optional: an older daemon or a bare publisher may not offer them.
    let events = EventSubscriber::new(&config).ok();
    let timeout = Duration::from_secs_f64(args.timeout);
    let Some(first) = sub
        .wait_latest(timeout, Duration::from_millis(5))
        .context("reading live state")?
    else {
        bail!(no_sample_message(&sub, args.timeout));
    };
    if args.once {
        println!("{}", first.to_json());
        return Ok(());
    }
    let tty = std::io::stdout().is_terminal() && !args.json;
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let mut out = std::io::stdout().lock();
    let mut printed = 0u64;
    let mut drawn_lines = 0usize;
    let mut last = first;
    let mut last_new = Instant::now();
    let mut last_event: Option<LiveEvent> = None;
    let mut fresh = true;
    loop {
        if let Some(ev) = &events {
            while let Some(e) = ev.try_next().context("reading events")? {
                if !tty {
                    writeln!(out, "{}", event_json(&e))?;
                }
                last_event = Some(e);
            }
        }
        if fresh {
            if tty {
                let lines = render(&last, last_event.as_ref());
                if drawn_lines > 0 {
                    write!(out, "\x1b[{drawn_lines}A")?;
                }
                for l in &lines {
                    writeln!(out, "\x1b[2K{l}")?;
                }
                drawn_lines = lines.len();
            } else {
                writeln!(out, "{}", last.to_json())?;
            }
            out.flush()?;
            printed += 1;
            if args.count.is_some_and(|n| printed >= n) {
                return Ok(());
            }
        }
        std::thread::sleep(period);
        match sub.latest().context("reading live state")? {
            Some(s) => {
                last = s;
                last_new = Instant::now();
                fresh = true;
            }
            None => {
                fresh = false;
                if last_new.elapsed() > timeout {
                    if tty {
                        writeln!(out)?;
                    }
                    bail!(no_sample_message(&sub, args.timeout));
                }
            }
        }
    }
}

fn no_sample_message(sub: &LiveSubscriber, timeout_s: f64) -> String {
    if sub.publisher_count() == 0 {
        format!(
            "no daemon is publishing on '{}' (the service exists but has no publisher: legd has exited or \
             is not running; start it, or pass the --service-prefix it uses)",
            sub.service_name()
        )
    } else {
        format!(
            "the daemon publishing on '{}' sent nothing for {timeout_s} s",
            sub.service_name()
        )
    }
}

fn event_json(e: &LiveEvent) -> serde_json::Value {
    serde_json::json!({
        "event": e.event_kind().map(|k| k.name()),
        "kind": e.kind,
        "seq": e.seq,
        "time_ns": e.time_ns,
        "cycle": e.cycle,
        "phase": e.phase,
        "fault_flags": e.fault_flags,
        "text": e.text(),
    })
}

/// The human-readable view of one sample (a few lines).
fn render(s: &LiveState, last_event: Option<&LiveEvent>) -> Vec<String> {
    let age_ms = monotonic_ns().saturating_sub(s.publish_time_ns) as f64 / 1.0e6;
    let phase = s
        .experiment_phase()
        .map(ExperimentPhase::name)
        .unwrap_or("?");
    let faults = fault::names(s.fault_flags);
    let deg = |r: f64| r.to_degrees();
    let mut lines = vec![
        format!(
            "cycle {:>10}  t {:>12.3} s  age {:>7.1} ms  phase {:<14} faults {}",
            s.cycle,
            s.time_ns as f64 / 1.0e9,
            age_ms,
            phase,
            if faults.is_empty() {
                "none".to_string()
            } else {
                faults.join(",")
            }
        ),
        format!(
            "q2 optical {:>8.2}°   q1 Hall {:>8.2}°   q2 Hall {:>8.2}°",
            deg(s.q2_optical),
            deg(s.q1_hall),
            deg(s.q2_hall)
        ),
        format!(
            "accel [{:>7.3} {:>7.3} {:>7.3}] m/s²   gyro [{:>7.3} {:>7.3} {:>7.3}] rad/s",
            s.accel[0], s.accel[1], s.accel[2], s.gyro[0], s.gyro[1], s.gyro[2]
        ),
        format!(
            "current {:>7.3} A   torque measured {:>7.3} N·m   commanded {:>7.3} N·m",
            s.motor_current, s.knee_torque_measured, s.knee_torque_commanded
        ),
    ];
    lines.push(if s.estimate_valid != 0 {
        format!(
            "estimate q1 {:>8.2}° (Hall {:>8.2}°, error {:>6.3}°)  q2 {:>8.2}°  q̇1 {:>8.3} rad/s  q̇2 {:>8.3} rad/s",
            deg(s.estimate_q1),
            deg(s.q1_hall),
            deg(s.estimate_q1 - s.q1_hall),
            deg(s.estimate_q2),
            s.estimate_dq1,
            s.estimate_dq2
        )
    } else {
        "estimate —".to_string()
    });
    if let Some(e) = last_event {
        lines.push(format!(
            "last event #{} {} (cycle {}) {}",
            e.seq,
            e.event_kind().map(|k| k.name()).unwrap_or("?"),
            e.cycle,
            e.text()
        ));
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::live::demo::demo_state;

    #[test]
    fn render_shows_phase_faults_and_estimate_state() {
        let s = demo_state(7 * crate::live::demo::CYCLES_PER_PHASE, 1_000_000_000);
        let lines = render(&s, None);
        assert!(lines[0].contains("aborted"), "{}", lines[0]);
        assert!(lines[0].contains("drive_emcy"), "{}", lines[0]);
        assert_eq!(lines.len(), 5);
        let odd = demo_state(1, 0);
        assert_eq!(render(&odd, None)[4], "estimate —");
    }
}
