//! The command protocol of `legd`: one JSON object per line each way, as tagged enums that the
//! server and the client (`leg run`, `leg stop`, `leg status`) both use.
//!
//! * [`Request::Run`] `{"cmd":"run","experiment":"<TOML text>","file":"name.toml","output":"…"?,
//!   "overwrite":true?}` (`output` is a name below legd's output directory) →
//!   [`Response::Accepted`], then [`Response::Progress`] about five times a second, then
//!   [`Response::Done`] (the [`SessionSummary`]) or [`Response::Error`].
//! * [`Request::Stop`] `{"cmd":"stop"}` → [`Response::Stopping`] (or an error when idle): the running
//!   experiment ends through the fault path (torque zero, quick stop, recorded, finalized).
//! * [`Request::Status`] `{"cmd":"status"}` → [`Response::Status`] with `"state":"idle"|"running"`.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::rt::timing::{DurationHistogram, HistogramSummary};
use crate::session::SessionReport;

/// A client's request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "lowercase")]
pub enum Request {
    /// Run an experiment.
    Run {
        /// The experiment file's text (TOML).
        experiment: String,
        /// The experiment file's name, for error messages and the recording.
        #[serde(default = "unnamed_experiment")]
        file: String,
        /// Where to record: a file name or a relative path below the daemon's output directory
        /// (absolute paths, `..`, symbolic links out of it and existing files are refused; see
        /// `docs/daemon.md`). Default: a timestamped file in the output directory.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        output: Option<PathBuf>,
        /// Replace an existing file of that name (`leg run --overwrite`).
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        overwrite: bool,
    },
    /// Stop the running experiment.
    Stop,
    /// What the daemon is doing.
    Status,
}

fn unnamed_experiment() -> String {
    "<experiment>".into()
}

impl Request {
    /// Parse one request line. The error is the message the client is sent: malformed JSON, an
    /// unknown command, or a known command with bad fields.
    pub fn parse(line: &str) -> Result<Self, String> {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| format!("bad request: {e}"))?;
        match v.get("cmd").and_then(serde_json::Value::as_str) {
            Some("run" | "stop" | "status") => {
                serde_json::from_value(v).map_err(|e| format!("bad request: {e}"))
            }
            _ => Err("unknown command; expected run, stop or status".into()),
        }
    }
}

/// One line the daemon sends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum Response {
    /// The experiment was accepted and is starting.
    Accepted {
        /// The recording.
        output: PathBuf,
        /// The experiment's length [s].
        duration_s: f64,
    },
    /// Experiment time reached [s].
    Progress {
        /// Experiment time [s].
        t_s: f64,
    },
    /// The experiment ended (finished or by a fault); its report.
    Done(Box<SessionSummary>),
    /// The request failed, or the session could not run.
    Error {
        /// What went wrong.
        message: String,
    },
    /// The running experiment is being stopped.
    Stopping,
    /// What the daemon is doing.
    Status(DaemonState),
}

impl Response {
    /// An error response.
    pub fn error(message: impl Into<String>) -> Self {
        Self::Error {
            message: message.into(),
        }
    }

    /// The line to send: the JSON object and a newline.
    pub fn to_line(&self) -> String {
        // A value of these types always serializes (string keys, no non-string map keys).
        let mut line = serde_json::to_string(self).unwrap_or_else(|e| {
            format!(r#"{{"type":"error","message":"unserializable response: {e}"}}"#)
        });
        line.push('\n');
        line
    }
}

/// The daemon's state, as `leg status` shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "state", rename_all = "lowercase")]
pub enum DaemonState {
    /// No experiment runs.
    Idle,
    /// An experiment runs.
    Running {
        /// Its name.
        experiment: String,
        /// Its recording.
        output: PathBuf,
        /// Its length [s].
        duration_s: f64,
        /// Experiment time reached [s].
        t_s: f64,
    },
}

/// The simulated drive's own account of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimDriveSummary {
    /// Its CiA 402 state at the end.
    pub state: String,
    /// It entered Quick stop active at some point.
    pub quick_stop_seen: bool,
    /// Plant steps taken.
    pub steps: u64,
    /// Torque applied in its last plant steps, newest first [N·m].
    pub last_torques_nm: Vec<f64>,
    /// The set-point it held when a controlword last took it out of Operation enabled [N·m].
    pub torque_at_stop_nm: Option<f64>,
}

/// A session's report as the daemon sends it and `leg run --json` prints it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionSummary {
    /// The recording.
    pub output: PathBuf,
    /// Experiment name.
    pub experiment: String,
    /// Devices used.
    pub devices: String,
    /// Control cycles run.
    pub cycles: u64,
    /// The fault that ended the experiment (`None`: it finished).
    pub fault: Option<String>,
    /// The fault's code.
    pub fault_code: Option<String>,
    /// Cycles that started late.
    pub late_cycles: u64,
    /// Grid points skipped.
    pub skipped_cycles: u64,
    /// Cycles whose command the safety layer clamped.
    pub clamped_cycles: u64,
    /// Lateness of the cycles [µs].
    pub lateness_us: HistogramSummary,
    /// Work of the cycles [µs].
    pub work_us: HistogramSummary,
    /// Messages in the recording.
    pub messages: u64,
    /// Sensor-board samples recorded.
    pub sensor_samples: u64,
    /// Sensor frames with a bad CRC or framing.
    pub sensor_errors: u64,
    /// Cycle records the control thread could not hand to the logger.
    pub dropped_cycle_records: u64,
    /// Messages the recorder dropped.
    pub recorder_dropped: u64,
    /// CAN frames the control thread sent.
    pub frames_sent: u64,
    /// The drive's CiA 402 state after the safe stop (`None`: unreadable).
    pub drive_state: Option<String>,
    /// The simulated drive's account (simulated drives only).
    pub sim_drive: Option<SimDriveSummary>,
    /// Real-time set-up warnings.
    pub rt_warnings: Vec<String>,
    /// The CPU wake-up latency limit held [µs].
    pub cpu_latency_us: Option<u32>,
    /// The CPUs that limit was held on (`None`: every CPU, or none held).
    pub cpu_latency_cpus: Option<Vec<usize>>,
    /// The CPUs the session's threads ran on.
    pub cpus: Vec<usize>,
    /// Cost of the online filter's steps [µs] (`None`: no filter).
    pub filter_cost_us: Option<HistogramSummary>,
    /// Wall time of the control loop [s].
    pub wall_s: f64,
    /// Why the recording could not be written (`None`: it was finished).
    #[serde(default)]
    pub recording_error: Option<String>,
    /// After a write failure: true when the recording was salvaged (cut back to its last flush,
    /// the fault and stop events appended) under `output`; false when it is incomplete at
    /// `output` + `.tmp`, for `leg recover`.
    #[serde(default)]
    pub recording_salvaged: bool,
    /// The report as text.
    pub summary: String,
}

impl SessionSummary {
    /// The file the recording is in: `output`, or its temporary name when writing it failed and
    /// it was not salvaged.
    pub fn recording_file(&self) -> PathBuf {
        if self.recording_error.is_some() && !self.recording_salvaged {
            leg_recorder::writer::temp_path(&self.output)
        } else {
            self.output.clone()
        }
    }
}

impl From<&SessionReport> for SessionSummary {
    fn from(r: &SessionReport) -> Self {
        let o = &r.outcome;
        Self {
            output: r.output.clone(),
            experiment: r.experiment.clone(),
            devices: r.devices.clone(),
            cycles: o.cycles,
            fault: o.fault.map(|f| f.to_string()),
            fault_code: o.fault.map(|f| f.code().to_string()),
            late_cycles: o.stats.late_cycles,
            skipped_cycles: o.stats.skipped_cycles,
            clamped_cycles: o.clamped_cycles,
            lateness_us: o.stats.lateness.summary_us(),
            work_us: o.stats.work.summary_us(),
            messages: r.messages,
            sensor_samples: r.sensor_samples,
            sensor_errors: r.sensor_errors,
            dropped_cycle_records: r.dropped_cycle_records,
            recorder_dropped: r.recorder_dropped,
            frames_sent: r.frames_sent,
            drive_state: r.drive_state.map(|s| s.to_string()),
            sim_drive: r.sim_drive.as_ref().map(|d| SimDriveSummary {
                state: d.state.to_string(),
                quick_stop_seen: d.quick_stop_seen,
                steps: d.steps,
                last_torques_nm: d.last_torques.clone(),
                torque_at_stop_nm: d.torque_at_stop,
            }),
            rt_warnings: r.rt_warnings.clone(),
            cpu_latency_us: r.cpu_latency_us,
            cpu_latency_cpus: r.cpu_latency_cpus.clone(),
            cpus: r.cpus.clone(),
            filter_cost_us: r.filter_cost.as_ref().map(DurationHistogram::summary_us),
            wall_s: r.wall_s,
            recording_error: r.recording_error.clone(),
            recording_salvaged: r.recording_salvaged(),
            summary: r.summary(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(r: &Response) {
        let line = r.to_line();
        assert!(line.ends_with('\n') && !line[..line.len() - 1].contains('\n'));
        let back: Response = serde_json::from_str(&line).expect("reads back");
        assert_eq!(&back, r);
    }

    #[test]
    fn requests_parse_as_the_documented_lines() {
        assert_eq!(
            Request::parse(
                r#"{"cmd":"run","experiment":"x = 1","file":"e.toml","output":"a.mcap"}"#
            ),
            Ok(Request::Run {
                experiment: "x = 1".into(),
                file: "e.toml".into(),
                output: Some("a.mcap".into()),
                overwrite: false,
            })
        );
        assert_eq!(
            Request::parse(r#"{"cmd":"run","experiment":""}"#),
            Ok(Request::Run {
                experiment: String::new(),
                file: "<experiment>".into(),
                output: None,
                overwrite: false,
            })
        );
        assert_eq!(
            Request::parse(r#"{"cmd":"run","experiment":"","output":"b.mcap","overwrite":true}"#),
            Ok(Request::Run {
                experiment: String::new(),
                file: "<experiment>".into(),
                output: Some("b.mcap".into()),
                overwrite: true,
            })
        );
        assert_eq!(Request::parse(r#"{"cmd":"stop"}"#), Ok(Request::Stop));
        assert_eq!(Request::parse(r#"{"cmd":"status"}"#), Ok(Request::Status));
        let e = Request::parse(r#"{"cmd":"launch"}"#).expect_err("unknown");
        assert!(e.starts_with("unknown command"), "{e}");
        let e = Request::parse("{not json").expect_err("malformed");
        assert!(e.starts_with("bad request"), "{e}");
        let e = Request::parse(r#"{"cmd":"run"}"#).expect_err("no experiment");
        assert!(e.contains("experiment"), "{e}");
        for r in [
            Request::Stop,
            Request::Status,
            Request::Run {
                experiment: "a".into(),
                file: "f".into(),
                output: None,
                overwrite: false,
            },
            Request::Run {
                experiment: "a".into(),
                file: "f".into(),
                output: Some("sub/b.mcap".into()),
                overwrite: true,
            },
        ] {
            let text = serde_json::to_string(&r).expect("serializes");
            assert_eq!(Request::parse(&text), Ok(r));
        }
    }

    #[test]
    fn responses_read_back_as_they_were_sent() {
        let h = HistogramSummary {
            p50: 20.0,
            p99: 40.0,
            p999: 60.5,
            max: 800.25,
        };
        round_trip(&Response::Accepted {
            output: "/x/a.mcap".into(),
            duration_s: 60.0,
        });
        round_trip(&Response::Progress { t_s: 1.5 });
        round_trip(&Response::error("busy"));
        round_trip(&Response::Stopping);
        round_trip(&Response::Status(DaemonState::Idle));
        round_trip(&Response::Status(DaemonState::Running {
            experiment: "ms".into(),
            output: "a.mcap".into(),
            duration_s: 60.0,
            t_s: 2.0,
        }));
        round_trip(&Response::Done(Box::new(SessionSummary {
            output: "a.mcap".into(),
            experiment: "ms".into(),
            devices: "sim".into(),
            cycles: 1000,
            fault: Some("heartbeat lost".into()),
            fault_code: Some("heartbeat".into()),
            late_cycles: 3,
            skipped_cycles: 0,
            clamped_cycles: 1,
            lateness_us: h,
            work_us: h,
            messages: 5000,
            sensor_samples: 1000,
            sensor_errors: 0,
            dropped_cycle_records: 0,
            recorder_dropped: 0,
            frames_sent: 2000,
            drive_state: Some("Switch on disabled".into()),
            sim_drive: Some(SimDriveSummary {
                state: "Quick stop active".into(),
                quick_stop_seen: true,
                steps: 1000,
                last_torques_nm: vec![0.0, 0.1],
                torque_at_stop_nm: Some(0.0),
            }),
            rt_warnings: vec!["no SCHED_FIFO".into()],
            cpu_latency_us: Some(0),
            cpu_latency_cpus: Some(vec![1]),
            cpus: vec![1],
            filter_cost_us: None,
            wall_s: 1.0,
            recording_error: Some("a.mcap.tmp: MCAP: I/O error".into()),
            recording_salvaged: false,
            summary: "recording: a.mcap".into(),
        })));
        // The wire format keeps the documented tags.
        let v: serde_json::Value =
            serde_json::from_str(&Response::Status(DaemonState::Idle).to_line()).expect("JSON");
        assert_eq!(v, serde_json::json!({"type": "status", "state": "idle"}));
    }
}
