//! How a session went.

use std::path::PathBuf;

use leg_drivers::cia402::State;

use crate::control::cycle::Outcome;
use crate::devices;

/// How a session went.
#[derive(Debug, Clone)]
pub struct SessionReport {
    /// The recording.
    pub output: PathBuf,
    /// Experiment name.
    pub experiment: String,
    /// Devices used.
    pub devices: String,
    /// The control loop's outcome (cycles, fault, timing).
    pub outcome: Outcome,
    /// Records the control thread could not hand to the logger.
    pub dropped_cycle_records: u64,
    /// Messages dropped by the recorder.
    pub recorder_dropped: u64,
    /// Messages in the recording.
    pub messages: u64,
    /// Sensor-board samples recorded.
    pub sensor_samples: u64,
    /// Sensor-board decoder: frames with a bad CRC or framing.
    pub sensor_errors: u64,
    /// CAN frames sent by the control thread.
    pub frames_sent: u64,
    /// Drive feedback sets (TPDO1 + TPDO2) received and recorded.
    pub drive_feedback_messages: u64,
    /// The drive's CiA 402 state after the safe stop (None: unreadable).
    pub drive_state: Option<State>,
    /// The simulated drive's account, if simulated.
    pub sim_drive: Option<devices::sim::SimDriveReport>,
    /// SCHED_FIFO / mlockall / CPU-latency warnings.
    pub rt_warnings: Vec<String>,
    /// The CPU wake-up latency limit held during the session [µs] (None: none asked for, or not
    /// permitted).
    pub cpu_latency_us: Option<u32>,
    /// The CPUs that limit was held on; `None`: every CPU (or no limit held).
    pub cpu_latency_cpus: Option<Vec<usize>>,
    /// The CPUs the session's threads could run on (`--cpu`).
    pub cpus: Vec<usize>,
    /// Wall time of the control loop [s].
    pub wall_s: f64,
    /// Cost of the online filter's steps on the control thread (None: no filter ran).
    pub filter_cost: Option<crate::rt::timing::DurationHistogram>,
}

impl SessionReport {
    /// A short multi-line summary.
    pub fn summary(&self) -> String {
        use std::fmt::Write;
        let o = &self.outcome;
        let mut s = String::new();
        let _ = writeln!(s, "recording: {}", self.output.display());
        let end = match &o.fault {
            None => "finished".to_string(),
            Some(f) => format!("ended by fault: {f}"),
        };
        let _ = writeln!(
            s,
            "experiment {:?}: {} cycles in {:.1} s, {end}",
            self.experiment, o.cycles, self.wall_s
        );
        let _ = writeln!(
            s,
            "timing: lateness p50 {:.0} µs, p99 {:.0} µs, max {:.1} ms; work p99.9 {:.0} µs; {} late cycles, {} grid points skipped",
            o.stats.lateness.quantile_ns(0.5) as f64 * 1e-3,
            o.stats.lateness.quantile_ns(0.99) as f64 * 1e-3,
            o.stats.lateness.max_ns() as f64 * 1e-6,
            o.stats.work.quantile_ns(0.999) as f64 * 1e-3,
            o.stats.late_cycles,
            o.stats.skipped_cycles
        );
        let _ = writeln!(
            s,
            "recorded {} messages ({} sensor samples, {} bad sensor frames); dropped: {} cycle records, {} messages",
            self.messages,
            self.sensor_samples,
            self.sensor_errors,
            self.dropped_cycle_records,
            self.recorder_dropped
        );
        let _ = write!(
            s,
            "drive after stop: {}",
            self.drive_state
                .map_or("unknown (statusword unreadable)".to_string(), |st| format!(
                    "\"{st}\""
                ))
        );
        s
    }
}
