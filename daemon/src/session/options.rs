//! What a session is asked to do, and the handle its caller keeps while it runs.

use std::path::PathBuf;
use std::sync::Arc;

use leg_estimator::RigConfig;

use super::inject::Injection;
use super::sink::SinkCounters;
use crate::control::cycle::StopFlag;
use crate::devices::DeviceOptions;
use crate::experiment::ExperimentSpec;
use crate::live::LiveConfig;

/// Everything a session needs.
#[derive(Debug, Clone)]
pub struct SessionOptions {
    /// The rig.
    pub rig: RigConfig,
    /// The rig file's text, stored in the recording (the embedded default when `None`).
    pub rig_text: Option<String>,
    /// The experiment.
    pub spec: ExperimentSpec,
    /// The experiment file's text, stored in the recording.
    pub spec_text: String,
    /// Devices to use.
    pub devices: DeviceOptions,
    /// Output MCAP path.
    pub output: PathBuf,
    /// Replace an existing file at `output` (`--overwrite`); without it the session is refused in
    /// its pre-flight, before any device is opened.
    pub overwrite: bool,
    /// Live state over iceoryx2 (None: off).
    pub live: Option<LiveConfig>,
    /// The live Foxglove endpoint the session is shown on (None: none). It outlives the session:
    /// `legd` keeps one for all of its sessions.
    pub viewer: Option<Arc<crate::viewer::FoxgloveEndpoint>>,
    /// Faults to inject (tests, demonstrations).
    pub injections: Vec<Injection>,
    /// Override of the stall limit [ms].
    pub stall_limit_ms: Option<u32>,
    /// SCHED_FIFO priority to ask for on the control thread.
    pub rt_priority: i32,
    /// CPU wake-up latency limit [µs] held for the session (on its CPUs when it is pinned, else on
    /// every CPU; see [`crate::rt::cpu_latency`]); `None`: none asked for.
    pub cpu_latency_us: Option<u32>,
    /// The online estimator of q1 run in the cycle (None: off).
    pub estimator: Option<EstimatorOptions>,
}

/// The online estimator the control thread runs.
#[derive(Debug, Clone)]
pub struct EstimatorOptions {
    /// UKF or EKF.
    pub kind: leg_estimator::online::FilterKind,
    /// Sensors it uses.
    pub sensors: leg_estimator::online::SensorSet,
    /// Identified parameters (`leg identify --json`); the rig's nominal values when `None` or
    /// unusable (with a warning, recorded in the session).
    pub params: Option<PathBuf>,
}

/// Shared with the caller while a session runs: stop it, watch its progress.
#[derive(Debug, Default, Clone)]
pub struct SessionControl {
    /// Stop request (signals, `leg stop`).
    pub stop: Arc<StopFlag>,
    /// Progress counters.
    pub counters: Arc<SinkCounters>,
}
