//! The human-readable summary printed by `leg inspect`.

use std::fmt::Write as _;

use crate::align::stream_gaps;
use crate::reader::Session;
use crate::schema::Topic;

/// Longest metadata value printed in full; longer ones (the rig TOML) are abbreviated.
const MAX_VALUE_CHARS: usize = 80;

/// Host times (ns) and sequence numbers of a periodic channel.
fn periodic(session: &Session, topic: Topic) -> Option<(Vec<u64>, Vec<u64>)> {
    let (t, s): (Vec<u64>, Vec<u64>) = match topic {
        Topic::SensorBoard => session
            .sensors
            .iter()
            .map(|m| (m.host_time_ns, m.seq))
            .unzip(),
        Topic::DriveFeedback => session
            .drive
            .iter()
            .map(|m| (m.host_time_ns, m.seq))
            .unzip(),
        Topic::TorqueCommand => session
            .torque
            .iter()
            .map(|m| (m.host_time_ns, m.seq))
            .unzip(),
        Topic::LoopTiming => session
            .timing
            .iter()
            .map(|m| (m.host_time_ns, m.seq))
            .unzip(),
        _ => return None,
    };
    Some((t, s))
}

/// Render the summary: duration, channels (count, rate), gaps, drops, metadata, attachments, events.
pub fn report(session: &Session) -> String {
    let mut o = String::new();
    let _ = writeln!(o, "file: {}", session.path.display());
    let data: Vec<_> = session
        .channels
        .iter()
        .filter(|c| c.topic != Topic::RecorderStats.name())
        .collect();
    let first = data.iter().filter_map(|c| c.first_ns).min();
    let last = data.iter().filter_map(|c| c.last_ns).max();
    let duration = match (first, last) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    let _ = writeln!(
        o,
        "duration: {duration:.3} s (log time {} … {} ns)",
        first.unwrap_or(0),
        last.unwrap_or(0)
    );
    let _ = writeln!(o, "channels:");
    let _ = writeln!(
        o,
        "  {:<26} {:<34} {:>9} {:>10}",
        "topic", "schema", "messages", "rate [Hz]"
    );
    for c in &session.channels {
        let rate = match (c.first_ns, c.last_ns) {
            (Some(a), Some(b)) if b > a && c.count > 1 => {
                format!("{:.2}", (c.count - 1) as f64 / ((b - a) as f64 * 1e-9))
            }
            _ => "-".into(),
        };
        let _ = writeln!(
            o,
            "  {:<26} {:<34} {:>9} {:>10}",
            c.topic, c.schema, c.count, rate
        );
    }
    let _ = writeln!(o, "gaps (interval > 1.5 × median):");
    for t in [
        Topic::SensorBoard,
        Topic::DriveFeedback,
        Topic::TorqueCommand,
        Topic::LoopTiming,
    ] {
        let Some((times, seqs)) = periodic(session, t) else {
            continue;
        };
        if times.len() < 2 {
            continue;
        }
        let g = stream_gaps(t.name(), &times, Some(&seqs));
        let _ = writeln!(
            o,
            "  {:<26} period {:.6} s, max interval {:.6} s, {} gaps ({} samples missing), {} seq jumps missing",
            g.topic,
            g.nominal_period_s,
            g.max_interval_s,
            g.gaps.len(),
            g.missing_in_gaps(),
            g.seq_missing
        );
        for gap in g.gaps.iter().take(5) {
            let _ = writeln!(
                o,
                "    {:.6} s … {:.6} s: {} missing",
                gap.start_s, gap.end_s, gap.missing
            );
        }
        if g.gaps.len() > 5 {
            let _ = writeln!(o, "    … {} more", g.gaps.len() - 5);
        }
    }
    match session.recorder_dropped() {
        Some(d) => {
            let _ = writeln!(o, "recorder queue overflow: {d} messages dropped");
        }
        None => {
            let _ = writeln!(o, "recorder queue overflow: not recorded (offline writer)");
        }
    }
    if !session.faults.is_empty() {
        let _ = writeln!(o, "faults: {}", session.faults.len());
        for f in session.faults.iter().take(10) {
            let _ = writeln!(
                o,
                "  [{}] {} {:#06x}: {}",
                f.severity, f.source, f.code, f.message
            );
        }
    }
    if !session.events.is_empty() {
        let _ = writeln!(o, "events:");
        for e in session.events.iter().take(20) {
            let _ = writeln!(
                o,
                "  {:.6} s {}: {}",
                e.host_time_ns.saturating_sub(first.unwrap_or(0)) as f64 * 1e-9,
                e.kind,
                abbreviate(&e.detail)
            );
        }
    }
    let _ = writeln!(o, "metadata:");
    for (name, m) in &session.metadata {
        let _ = writeln!(o, "  [{name}]");
        for (k, v) in m {
            let _ = writeln!(o, "    {k} = {}", abbreviate(v));
        }
    }
    let _ = writeln!(o, "attachments:");
    for a in &session.attachments {
        let _ = writeln!(o, "  {} ({}, {} bytes)", a.name, a.media_type, a.data.len());
    }
    if !session.unknown_topics.is_empty() {
        let _ = writeln!(o, "unknown channels: {:?}", session.unknown_topics);
    }
    o
}

fn abbreviate(v: &str) -> String {
    let one_line = v.lines().next().unwrap_or("");
    if v.chars().count() <= MAX_VALUE_CHARS && !v.contains('\n') {
        v.to_string()
    } else {
        let head: String = one_line.chars().take(MAX_VALUE_CHARS).collect();
        format!("{head} … ({} lines, {} bytes)", v.lines().count(), v.len())
    }
}
