//! How a session went.

use std::path::{Path, PathBuf};

use leg_drivers::cia402::State;

use crate::control::cycle::Outcome;
use crate::devices;

/// The command that restores an incomplete recording meant for `output` from its temporary file,
/// into a new file beside it (`NAME-recovered.mcap`: never over the temporary file itself).
pub fn recover_command(output: &Path) -> String {
    let stem = output
        .file_stem()
        .map_or("session".into(), |s| s.to_string_lossy());
    format!(
        "leg recover {} -o {}",
        leg_recorder::writer::temp_path(output).display(),
        output
            .with_file_name(format!("{stem}-recovered.mcap"))
            .display()
    )
}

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
    /// Messages in the recording (after a write failure: those of the salvaged file, or those
    /// written before its last successful flush, about what `leg recover` restores).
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
    /// Why the recording could not be written, if it could not.
    pub recording_error: Option<String>,
    /// After a write failure, what became of the file: salvaged (cut back to its last flush, the
    /// fault and stop events appended, closed under its final name), or why even that could not
    /// be written (it is then at its temporary name, for `leg recover`).
    pub recording_salvage: Option<Result<leg_recorder::writer::Salvage, String>>,
}

impl SessionReport {
    /// Whether writing the recording failed and it was salvaged under its final name.
    pub fn recording_salvaged(&self) -> bool {
        matches!(self.recording_salvage, Some(Ok(_)))
    }

    /// The file the recording is in: its final name, or its temporary one when writing it failed
    /// and it could not be salvaged.
    pub fn recording_file(&self) -> PathBuf {
        if self.recording_error.is_some() && !self.recording_salvaged() {
            leg_recorder::writer::temp_path(&self.output)
        } else {
            self.output.clone()
        }
    }

    /// A short multi-line summary.
    pub fn summary(&self) -> String {
        use std::fmt::Write;
        let o = &self.outcome;
        let mut s = String::new();
        match (&self.recording_error, &self.recording_salvage) {
            (None, _) => {
                let _ = writeln!(s, "recording: {}", self.output.display());
            }
            (Some(e), Some(Ok(salvage))) => {
                let _ = writeln!(
                    s,
                    "recording: {} CUT SHORT: writing it failed: {e}",
                    self.output.display()
                );
                let _ = writeln!(
                    s,
                    "  it holds what was flushed before the failure and the {} events and faults that followed; {} messages were lost",
                    salvage.appended, salvage.lost
                );
            }
            (Some(e), salvage) => {
                let tmp = self.recording_file();
                let _ = writeln!(
                    s,
                    "recording: {} INCOMPLETE: writing it failed: {e}",
                    tmp.display()
                );
                if let Some(Err(why)) = salvage {
                    let _ = writeln!(
                        s,
                        "  the fault and stop events could not be added to it either: {why}"
                    );
                }
                let _ = writeln!(
                    s,
                    "  what was written before the failure is kept there: restore it with `{}`",
                    recover_command(&self.output)
                );
            }
        }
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
            "recorded {} messages{} ({} sensor samples, {} bad sensor frames); dropped: {} cycle records, {} messages",
            self.messages,
            match (&self.recording_error, self.recording_salvaged()) {
                (None, _) => "",
                (Some(_), true) => " (cut short by the failure)",
                (Some(_), false) => " up to the last flush before the failure",
            },
            self.sensor_samples,
            self.sensor_errors,
            self.dropped_cycle_records,
            self.recorder_dropped
        );
        for w in &self.rt_warnings {
            let _ = writeln!(s, "warning: {w}");
        }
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
