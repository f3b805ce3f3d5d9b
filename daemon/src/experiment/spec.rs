//! The experiment file format (`configs/experiments/*.toml`), documented in `docs/experiments.md`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use leg_estimator::excitation::Sine;

/// How the excitation is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The excitation is the knee torque [N·m], open loop.
    Torque,
    /// The excitation is a knee-angle reference [rad] tracked by PD + model feedforward.
    Position,
}

/// The excitation signal (units: N·m in torque mode, rad in position mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Excitation {
    /// Sum of sines.
    Multisine {
        /// Components.
        components: Vec<Sine>,
        /// Constant offset.
        #[serde(default)]
        offset: f64,
    },
    /// Finite Fourier series of Swevers et al.: x(t) = offset + Σ_l a_l/(ω_f l)·sin(ω_f l t) − b_l/(ω_f l)·cos(ω_f l t),
    /// ω_f = 2π·base_freq_hz; periodic, so identification data can be averaged over periods.
    Fourier {
        /// Fundamental frequency f_f [Hz].
        base_freq_hz: f64,
        /// Sine coefficients a_1…a_L.
        a: Vec<f64>,
        /// Cosine coefficients b_1…b_L (same length as `a`).
        b: Vec<f64>,
        /// Constant offset.
        #[serde(default)]
        offset: f64,
    },
    /// Linear chirp from f0 to f1 over the experiment.
    Chirp {
        /// Start frequency [Hz].
        f0_hz: f64,
        /// End frequency [Hz].
        f1_hz: f64,
        /// Amplitude.
        amplitude: f64,
        /// Constant offset.
        #[serde(default)]
        offset: f64,
    },
    /// Piecewise-constant levels with raised-cosine transitions.
    Steps {
        /// Levels, each held for `step_s`.
        levels: Vec<f64>,
        /// Duration of each level [s].
        step_s: f64,
        /// Transition time between levels [s].
        #[serde(default = "default_transition")]
        transition_s: f64,
    },
}

fn default_transition() -> f64 {
    0.2
}

/// PD gains and feedforward of position mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PositionControl {
    /// Proportional gain [N·m/rad].
    pub kp_nm_rad: f64,
    /// Derivative gain [N·m·s/rad].
    pub kd_nm_s_rad: f64,
    /// Add the model's collocated feedforward torque.
    pub feedforward: bool,
}

impl Default for PositionControl {
    fn default() -> Self {
        Self {
            kp_nm_rad: 8.0,
            kd_nm_s_rad: 0.4,
            feedforward: true,
        }
    }
}

/// Time segments of the experiment, recorded with the session for identification and validation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Segments {
    /// Identification segment [start, end] [s]; empty means the whole experiment.
    pub identification_s: Option<[f64; 2]>,
    /// Validation segment [start, end] [s].
    pub validation_s: Option<[f64; 2]>,
}

/// The longest experiment accepted [s]. The pre-flight simulates the whole experiment at the
/// bench rate before anything moves (about 100× faster than real time on the lab PC, so a 2 h
/// experiment is checked in a little over a minute), and a 2 h session at 1 kHz records about a
/// gigabyte; longer runs are better split into sessions.
pub const MAX_DURATION_S: f64 = 7200.0;

/// A complete experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    /// Name, used in the recording's file name and metadata.
    pub name: String,
    /// Duration [s], ramps included.
    pub duration_s: f64,
    /// Ramp-in and ramp-out time [s] (raised cosine).
    #[serde(default)]
    pub ramp_s: f64,
    /// Open-loop torque or position tracking.
    pub mode: Mode,
    /// The signal.
    pub excitation: Excitation,
    /// Gains for position mode.
    #[serde(default)]
    pub position: PositionControl,
    /// Identification / validation segments.
    #[serde(default)]
    pub segments: Segments,
}

/// Errors loading an experiment.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// File not readable.
    #[error("cannot read experiment {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Syntax, unknown key, wrong type or invalid value.
    #[error("{file}: key `{key}`: {message}")]
    Invalid {
        /// The file.
        file: String,
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
}

impl ExperimentSpec {
    /// Load and validate an experiment file.
    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parse and validate TOML text; `file` names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, SpecError> {
        let invalid = |key: &str, message: String| SpecError::Invalid {
            file: file.into(),
            key: key.into(),
            message,
        };
        let de = toml::Deserializer::parse(text)
            .map_err(|e| invalid("<document>", e.to_string().trim().to_string()))?;
        let spec: Self = serde_path_to_error::deserialize(de)
            .map_err(|e| invalid(&e.path().to_string(), e.into_inner().message().to_string()))?;
        spec.validate().map_err(|(k, m)| invalid(k, m))?;
        Ok(spec)
    }

    /// Serialize to TOML (for recording metadata and `leg excite design`).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# serialization failed: {e}"))
    }

    fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err((
                "duration_s",
                format!("must be > 0, got {}", self.duration_s),
            ));
        }
        if self.duration_s > MAX_DURATION_S {
            return Err((
                "duration_s",
                format!(
                    "must be at most {MAX_DURATION_S} s (2 h), got {}; split a longer experiment \
                     into several sessions",
                    self.duration_s
                ),
            ));
        }
        if !(self.ramp_s >= 0.0 && 2.0 * self.ramp_s <= self.duration_s) {
            return Err((
                "ramp_s",
                format!(
                    "must be ≥ 0 and at most half of duration_s, got {}",
                    self.ramp_s
                ),
            ));
        }
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
        {
            return Err((
                "name",
                format!(
                    "must be non-empty ASCII letters, digits, '-' or '_', got {:?}",
                    self.name
                ),
            ));
        }
        match &self.excitation {
            Excitation::Multisine { components, .. } => {
                if components.is_empty() {
                    return Err((
                        "excitation.components",
                        "needs at least one component".into(),
                    ));
                }
                if components
                    .iter()
                    .any(|c| !(c.freq_hz > 0.0 && c.amplitude.is_finite()))
                {
                    return Err((
                        "excitation.components",
                        "frequencies must be > 0 and amplitudes finite".into(),
                    ));
                }
            }
            Excitation::Fourier {
                base_freq_hz, a, b, ..
            } => {
                if !(*base_freq_hz > 0.0) {
                    return Err(("excitation.base_freq_hz", "must be > 0".into()));
                }
                if a.len() != b.len() || a.is_empty() {
                    return Err((
                        "excitation.b",
                        format!(
                            "needs as many coefficients as `a` (≥ 1): {} vs {}",
                            b.len(),
                            a.len()
                        ),
                    ));
                }
            }
            Excitation::Chirp {
                f0_hz,
                f1_hz,
                amplitude,
                ..
            } => {
                if !(*f0_hz > 0.0 && *f1_hz > 0.0 && amplitude.is_finite()) {
                    return Err(("excitation.f0_hz", "frequencies must be > 0".into()));
                }
            }
            Excitation::Steps {
                levels,
                step_s,
                transition_s,
            } => {
                if levels.is_empty()
                    || !(*step_s > 0.0)
                    || !(*transition_s >= 0.0 && *transition_s <= *step_s)
                {
                    return Err((
                        "excitation.step_s",
                        "needs levels, step_s > 0 and 0 ≤ transition_s ≤ step_s".into(),
                    ));
                }
            }
        }
        if self.mode == Mode::Position
            && !(self.position.kp_nm_rad >= 0.0 && self.position.kd_nm_s_rad >= 0.0)
        {
            return Err(("position.kp_nm_rad", "gains must be ≥ 0".into()));
        }
        for (key, seg) in [
            ("segments.identification_s", self.segments.identification_s),
            ("segments.validation_s", self.segments.validation_s),
        ] {
            if let Some([a, b]) = seg
                && !(0.0 <= a && a < b && b <= self.duration_s)
            {
                return Err((
                    key,
                    format!("[{a}, {b}] must satisfy 0 ≤ start < end ≤ duration_s"),
                ));
            }
        }
        Ok(())
    }
}
