//! Rig configuration: one TOML file (`configs/rig.toml`) describing the bench, one module per section.
//!
//! The physics sections describe the leg and the simulated bench: [`leg`](LegConfig),
//! [`motor`](MotorConfig), [`sensors`](SensorsConfig), [`simulation`](SimulationConfig) and
//! [`effects`](EffectsConfig) (the optional unmodelled effects of the simulated bench).
//! [`limits`](LimitsConfig) are shared: the daemon enforces them and experiments are checked
//! against them before they run. The daemon's own sections are [`devices`](DevicesConfig) (which
//! device is real, which simulated), [`watchdogs`](WatchdogConfig) (the cycle period and the
//! watchdogs' timing) and [`drive`](DriveProfile) (the units the knee drive reports in).
//!
//! They share one file, and so one type, because a rig is described once: a recording keeps the one
//! rig file it ran with, and the daemon and the physics read the same parse. That parse names the
//! file and the dotted key of any error (`bad.toml: key `leg.m1_kg`: …`), and a partial file keeps the
//! defaults of everything it leaves out. Each section module holds its structs, their defaults and
//! the section's own `validate`; [`RigConfig::validate`] calls them in file order, then checks what
//! spans sections (the IMU rate against the simulation rate).
//!
//! Every field has a default (the values of `configs/rig.toml`), so a file may set only what differs —
//! for example just the IMU distance and gravity. Unknown keys are rejected, and every error names the
//! file, the key and what is wrong.

mod devices;
mod drive;
mod effects;
mod error;
mod leg;
mod limits;
mod motor;
mod sensors;
mod simulation;
mod watchdogs;

use std::path::Path;

use serde::{Deserialize, Serialize};

pub use devices::{BoardSetting, DevicesConfig, DriveSetting, SettingError, SimMode};
pub use drive::{DriveProfile, PositionUnit, Shaft, TorqueUnit, VelocityUnit};
pub use effects::{
    AccelMisalignmentEffect, AsymmetricCoulombEffect, BacklashEffect, CoggingEffect,
    CurrentOffsetEffect, EffectsConfig, GyroBiasEffect, ImuDelayEffect, KneeSpringEffect,
    QuadraticDragEffect, RotorInertiaEffect, StribeckEffect, TorqueConstantErrorEffect,
};
pub use error::{ConfigError, InvalidValue};
pub use leg::LegConfig;
pub use limits::LimitsConfig;
pub use motor::MotorConfig;
pub use sensors::{HallConfig, ImuConfig, OpticalConfig, SensorsConfig, ShuntConfig};
pub use simulation::SimulationConfig;
pub use watchdogs::WatchdogConfig;

/// The default rig, as shipped in `configs/rig.toml`.
pub const DEFAULT_RIG_TOML: &str = include_str!("../../../configs/rig.toml");

/// The complete rig configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigConfig {
    /// Free-form name of the rig.
    pub name: String,
    /// Physical parameters of the two links and joint friction.
    pub leg: LegConfig,
    /// Safety limits.
    pub limits: LimitsConfig,
    /// Knee motor and gearbox.
    pub motor: MotorConfig,
    /// Sensor models and calibration.
    pub sensors: SensorsConfig,
    /// Simulated-bench settings.
    pub simulation: SimulationConfig,
    /// Optional effects the baseline model lacks (simulated bench only), all off by default.
    pub effects: EffectsConfig,
    /// Where the daemon finds each device: the real one or the simulated bench.
    pub devices: DevicesConfig,
    /// The daemon's cycle and watchdog timing.
    pub watchdogs: WatchdogConfig,
    /// The units the knee drive reports in, and the velocity plausibility check.
    pub drive: DriveProfile,
}

impl Default for RigConfig {
    fn default() -> Self {
        Self {
            name: "lab-leg-default".into(),
            leg: LegConfig::default(),
            limits: LimitsConfig::default(),
            motor: MotorConfig::default(),
            sensors: SensorsConfig::default(),
            simulation: SimulationConfig::default(),
            effects: EffectsConfig::default(),
            devices: DevicesConfig::default(),
            watchdogs: WatchdogConfig::default(),
            drive: DriveProfile::default(),
        }
    }
}

impl RigConfig {
    /// Load and validate a rig file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Load `path` if given, otherwise the embedded default rig.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::from_toml_str(DEFAULT_RIG_TOML, "<embedded default rig>"),
        }
    }

    /// Parse and validate TOML text; `file` names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, ConfigError> {
        let de = toml::Deserializer::parse(text).map_err(|e| ConfigError::Invalid {
            file: file.to_string(),
            key: "<document>".into(),
            message: e.to_string().trim().to_string(),
        })?;
        let cfg: RigConfig = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = e.path().to_string();
            ConfigError::Invalid {
                file: file.to_string(),
                key,
                message: e.into_inner().message().to_string(),
            }
        })?;
        cfg.validate(file)?;
        Ok(cfg)
    }

    /// Serialize to TOML (used for recording metadata).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# serialization failed: {e}"))
    }

    /// Check ranges and consistency, section by section in file order, then across sections; errors
    /// name `file` and the key.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        self.validate_sections().map_err(|e| e.in_file(file))
    }

    fn validate_sections(&self) -> Result<(), InvalidValue> {
        self.leg.validate()?;
        self.limits.validate()?;
        self.motor.validate()?;
        self.sensors.validate()?;
        self.simulation.validate()?;
        self.effects.validate()?;
        self.devices.validate()?;
        self.watchdogs.validate()?;
        self.drive.validate()?;
        // Across sections: the IMU's samples are held between bench steps.
        let ratio = self.simulation.rate_hz / self.sensors.imu.rate_hz;
        if !(self.sensors.imu.rate_hz > 0.0 && ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9)
        {
            return Err(InvalidValue::new(
                "sensors.imu.rate_hz",
                format!(
                    "must divide simulation.rate_hz = {} Hz evenly, got {} Hz",
                    self.simulation.rate_hz, self.sensors.imu.rate_hz
                ),
            ));
        }
        Ok(())
    }

    /// Bench step period in seconds.
    pub fn dt(&self) -> f64 {
        1.0 / self.simulation.rate_hz
    }
}
