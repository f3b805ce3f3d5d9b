//! Rig configuration: the leg's physical parameters, limits, motor, sensors, simulation settings and the
//! catalogue of optional unmodelled effects of the simulated bench.
//!
//! Every field has a default (the values of `configs/rig.toml`), so a file may set only what differs —
//! for example just the IMU distance and gravity. Unknown keys are rejected, and every error names the
//! file, the key and what is wrong.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::model::leg::LegParams;

/// The default rig, as shipped in `configs/rig.toml`.
pub const DEFAULT_RIG_TOML: &str = include_str!("../../configs/rig.toml");

/// Errors while loading or validating a rig configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read rig config {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML, a key is unknown, a value has the wrong type or is out of range.
    #[error("{file}: key `{key}`: {message}")]
    Invalid {
        /// The file (or `<embedded default>` / `<string>`).
        file: String,
        /// Dotted path of the offending key.
        key: String,
        /// What is wrong.
        message: String,
    },
}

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
}

/// Which device is real and which is simulated, chosen one at a time so a lab can commission the
/// drive and the sensor board separately.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DevicesConfig {
    /// The knee drive: `"sim"` (the simulated drive behind SLCAN on a pseudo-terminal), `"sim-virtual"`
    /// (the simulated drive on the in-process virtual bus), or a CAN spec (`slcan:/dev/ttyACM0@115200`,
    /// `socketcan:can0`, `virtual:NAME`).
    pub drive: String,
    /// CANopen node id of the drive.
    pub drive_node: u8,
    /// The sensor board: `"sim"` (the simulated board on a pseudo-terminal) or a serial port path.
    pub board: String,
    /// Baud rate of the sensor board's serial port.
    pub board_baud: u32,
    /// How the simulated bench follows time: `"lockstep"` (one plant step per SYNC, deterministic) or
    /// `"realtime"` (the plant follows the wall clock, stalls included).
    pub sim_mode: String,
}

impl Default for DevicesConfig {
    fn default() -> Self {
        Self {
            drive: "sim".into(),
            drive_node: 1,
            board: "sim".into(),
            board_baud: 921_600,
            sim_mode: "lockstep".into(),
        }
    }
}

/// The daemon's cycle period and watchdogs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Control period [µs] (1000 = 1 kHz).
    pub period_us: u32,
    /// Heartbeat period the drive is told to produce (0x1017) [ms].
    pub heartbeat_period_ms: u16,
    /// No drive heartbeat for this long is a fault [ms].
    pub heartbeat_timeout_ms: u32,
    /// No sensor-board sample for this long is a fault [ms].
    pub sensor_timeout_ms: u32,
    /// A control-thread wake-up later than this is a stall, which ends the experiment [ms].
    pub stall_limit_ms: u32,
    /// Stall limit with the simulated bench in lock-step mode, whose plant waits for the SYNC and so
    /// cannot move during a stall [ms].
    pub lockstep_stall_limit_ms: u32,
    /// The drive's own deadline on set-points (RPDO1 event timer 0x1400:05) [ms]: with no command for
    /// this long the drive faults and removes torque by itself. 0 disables it.
    pub drive_rpdo_timeout_ms: u16,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            period_us: 1000,
            heartbeat_period_ms: 20,
            heartbeat_timeout_ms: 150,
            sensor_timeout_ms: 100,
            stall_limit_ms: 40,
            lockstep_stall_limit_ms: 1000,
            drive_rpdo_timeout_ms: 100,
        }
    }
}

impl WatchdogConfig {
    /// The watchdogs for the simulated bench in lock-step mode. Its plant moves only on SYNC, so a
    /// stall of the host cannot hurt anything: the limits a stall of the whole machine would trip —
    /// the stall limit, the heartbeat timeout and the drive's set-point deadline — are raised to
    /// [`Self::lockstep_stall_limit_ms`] (never lowered). The sensor timeout stays: in lock-step a
    /// sample's age is counted from its SYNC, which a stall does not make older.
    pub fn for_lockstep(&self) -> Self {
        let l = self.lockstep_stall_limit_ms;
        Self {
            stall_limit_ms: l,
            heartbeat_timeout_ms: self.heartbeat_timeout_ms.max(l),
            drive_rpdo_timeout_ms: if self.drive_rpdo_timeout_ms == 0 {
                0
            } else {
                self.drive_rpdo_timeout_ms
                    .max(u16::try_from(l).unwrap_or(u16::MAX))
            },
            ..self.clone()
        }
    }
}

/// Physical parameters of the leg (thesis table 3.4). Inertias are about each link's centre of mass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LegConfig {
    /// Gravitational acceleration g.
    pub gravity_m_s2: f64,
    /// Length of link 1 (pivot to knee).
    pub l1_m: f64,
    /// Distance pivot → centre of mass of link 1.
    pub lc1_m: f64,
    /// Mass of link 1.
    pub m1_kg: f64,
    /// Inertia of link 1 about its centre of mass (axis parallel to the pivot).
    pub i1_kg_m2: f64,
    /// Length of link 2.
    pub l2_m: f64,
    /// Distance knee → centre of mass of link 2.
    pub lc2_m: f64,
    /// Mass of link 2.
    pub m2_kg: f64,
    /// Inertia of link 2 about its centre of mass.
    pub i2_kg_m2: f64,
    /// Viscous friction of the pivot (β6).
    pub viscous_pivot_nm_s_rad: f64,
    /// Viscous friction of the knee (β7).
    pub viscous_knee_nm_s_rad: f64,
    /// Coulomb friction of the pivot (β8), a torque.
    pub coulomb_pivot_nm: f64,
    /// Coulomb friction of the knee (β9), a torque.
    pub coulomb_knee_nm: f64,
}

/// Safety limits enforced by the daemon and checked on experiments before they run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Largest knee torque magnitude that may be commanded.
    pub knee_torque_nm: f64,
    /// Lowest allowed knee angle q2.
    pub knee_angle_min_rad: f64,
    /// Highest allowed knee angle q2.
    pub knee_angle_max_rad: f64,
    /// Largest knee speed magnitude |q̇2|.
    pub knee_speed_rad_s: f64,
    /// Largest pivot angle magnitude |q1|.
    pub pivot_angle_rad: f64,
    /// Largest pivot speed magnitude |q̇1|.
    pub pivot_speed_rad_s: f64,
}

/// Knee motor and gearbox.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorConfig {
    /// Gear ratio N (motor turns per knee turn).
    pub gear_ratio: f64,
    /// Motor torque constant k_t at the motor shaft.
    pub torque_constant_nm_a: f64,
    /// Rated motor torque (CiA 402 object 0x6076 is this, in mN·m), at the motor shaft.
    pub rated_torque_mnm: f64,
}

impl MotorConfig {
    /// Knee torque per ampere of motor current: k_t · N.
    pub fn knee_torque_per_amp(&self) -> f64 {
        self.torque_constant_nm_a * self.gear_ratio
    }
    /// Rated torque referred to the knee (N·m): 0x6076 × N / 1000.
    pub fn rated_knee_torque_nm(&self) -> f64 {
        self.rated_torque_mnm * 1e-3 * self.gear_ratio
    }
}

/// All sensor models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// Optical incremental encoder on the knee motor shaft.
    pub optical: OpticalConfig,
    /// Contactless Hall absolute encoders on both joints (the benchmark).
    pub hall: HallConfig,
    /// Current-shunt monitor of the knee motor.
    pub shunt: ShuntConfig,
    /// IMU (LSM9DS1) on link 1.
    pub imu: ImuConfig,
}

/// Optical incremental encoder on the motor shaft.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpticalConfig {
    /// Counts per motor revolution after quadrature decoding (4 × lines).
    pub counts_per_rev: u32,
}

/// Hall absolute encoders.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HallConfig {
    /// Resolution in bits (counts per joint revolution = 2^bits).
    pub bits: u32,
    /// Standard deviation of the reading noise, in counts.
    pub noise_counts: f64,
    /// Reading of the pivot encoder at q1 = 0, in counts.
    pub pivot_zero_counts: u32,
    /// Reading of the knee encoder at q2 = 0, in counts.
    pub knee_zero_counts: u32,
}

/// Current-shunt monitor with an ADC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShuntConfig {
    /// ADC resolution in bits; the code range is bipolar around mid-scale.
    pub adc_bits: u32,
    /// Current at full scale (± this value).
    pub full_scale_a: f64,
    /// Standard deviation of the current noise.
    pub noise_a: f64,
    /// Offset of the current reading (part of the realistic sensor; 0 = calibrated).
    pub offset_a: f64,
}

/// IMU on link 1 (accelerometer + gyroscope, LSM9DS1-like).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    /// Distance l_s from the pivot to the IMU along link 1.
    pub distance_m: f64,
    /// Output data rate; must divide the bench rate (the last sample is held in between).
    pub rate_hz: f64,
    /// Accelerometer full scale: 2, 4, 8 or 16 g.
    pub accel_range_g: u32,
    /// Accelerometer white-noise density (continuous-time σ).
    pub accel_noise_density_m_s2_rthz: f64,
    /// Constant accelerometer bias per axis (x_s, y_s, z_s), part of the noise model.
    pub accel_bias_m_s2: [f64; 3],
    /// Gyroscope full scale: 245, 500 or 2000 °/s.
    pub gyro_range_dps: u32,
    /// Gyroscope white-noise density.
    pub gyro_noise_density_rad_s_rthz: f64,
    /// Gyroscope bias random walk (rate of the Wiener process driving the bias).
    pub gyro_bias_random_walk_rad_s2_rthz: f64,
}

impl ImuConfig {
    /// Accelerometer LSB in m/s² (LSM9DS1 sensitivities), assuming `accel_range_g` was validated.
    pub fn accel_lsb_m_s2(&self, g: f64) -> f64 {
        let mg_per_lsb = match self.accel_range_g {
            2 => 0.061,
            4 => 0.122,
            8 => 0.244,
            _ => 0.732,
        };
        mg_per_lsb * 1e-3 * g
    }
    /// Gyroscope LSB in rad/s (LSM9DS1 sensitivities).
    pub fn gyro_lsb_rad_s(&self) -> f64 {
        let mdps_per_lsb: f64 = match self.gyro_range_dps {
            245 => 8.75,
            500 => 17.5,
            _ => 70.0,
        };
        (mdps_per_lsb * 1e-3).to_radians()
    }
}

/// Simulated-bench settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationConfig {
    /// Bench step rate (sensor sampling and torque update).
    pub rate_hz: f64,
    /// RK4 sub-steps per bench step.
    pub substeps: u32,
    /// Coulomb friction regularization: F_c · tanh(q̇ / v_s) with this v_s.
    pub coulomb_smoothing_rad_s: f64,
    /// Initial pivot angle.
    pub initial_q1_rad: f64,
    /// Initial knee angle.
    pub initial_q2_rad: f64,
}

/// Catalogue of optional effects that the baseline model (3.86)–(3.90) lacks. All off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct EffectsConfig {
    /// Stribeck friction on the knee.
    pub stribeck: StribeckEffect,
    /// Direction-dependent Coulomb friction on the knee.
    pub asymmetric_coulomb: AsymmetricCoulombEffect,
    /// Position-periodic cogging torque on the knee.
    pub cogging: CoggingEffect,
    /// Linear spring at the knee.
    pub knee_spring: KneeSpringEffect,
    /// Reflected motor rotor inertia at the knee.
    pub rotor_inertia: RotorInertiaEffect,
    /// Gearbox backlash between motor (optical encoder) and knee link.
    pub backlash: BacklashEffect,
    /// Delay of the IMU stream relative to the other streams.
    pub imu_delay: ImuDelayEffect,
    /// Constant gyroscope bias.
    pub gyro_bias: GyroBiasEffect,
    /// In-plane misalignment of the accelerometer axes.
    pub accel_misalignment: AccelMisalignmentEffect,
    /// Offset of the current-sensor reading.
    pub current_offset: CurrentOffsetEffect,
    /// Error of the torque constant (measured torque = scale × true torque).
    pub torque_constant_error: TorqueConstantErrorEffect,
    /// Quadratic (aerodynamic-like) knee drag — deliberately outside the discrepancy library.
    pub quadratic_drag: QuadraticDragEffect,
}

/// Stribeck friction: F = (F_c + (F_s − F_c)·exp(−(q̇/v_s)²))·tanh(q̇/ε) on the knee.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StribeckEffect {
    /// Switch.
    pub enabled: bool,
    /// Static (breakaway) friction F_s of the knee; replaces nothing, F_c stays the Coulomb level.
    pub static_knee_nm: f64,
    /// Stribeck velocity v_s.
    pub velocity_rad_s: f64,
}

/// Knee Coulomb friction that differs by direction: F_c + δ for q̇2 > 0, F_c − δ for q̇2 < 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AsymmetricCoulombEffect {
    /// Switch.
    pub enabled: bool,
    /// Half the difference between the positive- and negative-direction Coulomb levels.
    pub delta_nm: f64,
}

/// Cogging torque τ = A·sin(2π q2 / P + φ) acting on the knee.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoggingEffect {
    /// Switch.
    pub enabled: bool,
    /// Amplitude A.
    pub amplitude_nm: f64,
    /// Period P in knee angle.
    pub period_rad: f64,
    /// Phase φ.
    pub phase_rad: f64,
}

/// Knee spring τ = −k (q2 − q2₀).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KneeSpringEffect {
    /// Switch.
    pub enabled: bool,
    /// Stiffness k.
    pub stiffness_nm_rad: f64,
    /// Rest angle q2₀.
    pub rest_angle_rad: f64,
}

/// Reflected rotor inertia J_m·N² added to the knee's diagonal inertia (like MuJoCo's `armature`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RotorInertiaEffect {
    /// Switch.
    pub enabled: bool,
    /// Inertia referred to the knee.
    pub reflected_kg_m2: f64,
}

/// Quasi-static backlash: the motor side (optical encoder) leads the link by half the play in the
/// direction of the transmitted torque, with a smooth change-over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BacklashEffect {
    /// Switch.
    pub enabled: bool,
    /// Total play, in knee angle.
    pub play_rad: f64,
    /// Torque over which the motor side crosses the gap (tanh width).
    pub transition_nm: f64,
}

/// The IMU stream lags the other streams by a whole number of bench steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuDelayEffect {
    /// Switch.
    pub enabled: bool,
    /// Delay in bench steps.
    pub delay_steps: u32,
}

/// Constant bias on the gyroscope's z axis (on top of the random walk of the noise model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GyroBiasEffect {
    /// Switch.
    pub enabled: bool,
    /// Bias.
    pub bias_rad_s: f64,
}

/// Accelerometer axes rotated in the plane of motion (about z_s) by a small angle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelMisalignmentEffect {
    /// Switch.
    pub enabled: bool,
    /// Rotation angle of the sensing axes relative to the link frame.
    pub angle_rad: f64,
}

/// The current sensor reads an offset: measured knee torque = true + offset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CurrentOffsetEffect {
    /// Switch.
    pub enabled: bool,
    /// Offset, expressed as knee torque.
    pub offset_nm: f64,
}

/// The assumed torque constant is wrong: measured knee torque = scale × true torque.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TorqueConstantErrorEffect {
    /// Switch.
    pub enabled: bool,
    /// Scale factor.
    pub scale: f64,
}

/// Quadratic drag τ = −c·q̇2·|q̇2| on the knee (not in the discrepancy library, on purpose).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadraticDragEffect {
    /// Switch.
    pub enabled: bool,
    /// Coefficient c.
    pub coefficient_nm_s2_rad2: f64,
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
        }
    }
}

impl Default for LegConfig {
    fn default() -> Self {
        Self {
            gravity_m_s2: 9.81,
            l1_m: 0.30,
            lc1_m: 0.14,
            m1_kg: 1.2,
            i1_kg_m2: 0.0095,
            l2_m: 0.28,
            lc2_m: 0.13,
            m2_kg: 0.8,
            i2_kg_m2: 0.0055,
            viscous_pivot_nm_s_rad: 0.002,
            viscous_knee_nm_s_rad: 0.03,
            coulomb_pivot_nm: 0.004,
            coulomb_knee_nm: 0.03,
        }
    }
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            knee_torque_nm: 3.0,
            knee_angle_min_rad: -1.6,
            knee_angle_max_rad: 1.6,
            knee_speed_rad_s: 12.0,
            pivot_angle_rad: 1.4,
            pivot_speed_rad_s: 10.0,
        }
    }
}

impl Default for MotorConfig {
    fn default() -> Self {
        Self {
            gear_ratio: 51.0,
            torque_constant_nm_a: 0.0302,
            rated_torque_mnm: 60.0,
        }
    }
}

impl Default for OpticalConfig {
    fn default() -> Self {
        Self {
            counts_per_rev: 4096,
        }
    }
}

impl Default for HallConfig {
    fn default() -> Self {
        Self {
            bits: 14,
            noise_counts: 0.7,
            pivot_zero_counts: 8192,
            knee_zero_counts: 4100,
        }
    }
}

impl Default for ShuntConfig {
    fn default() -> Self {
        Self {
            adc_bits: 12,
            full_scale_a: 5.0,
            noise_a: 0.004,
            offset_a: 0.0,
        }
    }
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            distance_m: 0.20,
            rate_hz: 1000.0,
            accel_range_g: 4,
            accel_noise_density_m_s2_rthz: 1.5e-3,
            accel_bias_m_s2: [0.0; 3],
            gyro_range_dps: 500,
            gyro_noise_density_rad_s_rthz: 2.6e-4,
            gyro_bias_random_walk_rad_s2_rthz: 1e-4,
        }
    }
}

impl Default for SimulationConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            substeps: 10,
            coulomb_smoothing_rad_s: 0.1,
            initial_q1_rad: 0.0,
            initial_q2_rad: 0.0,
        }
    }
}

impl Default for StribeckEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            static_knee_nm: 0.08,
            velocity_rad_s: 0.15,
        }
    }
}
impl Default for AsymmetricCoulombEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            delta_nm: 0.015,
        }
    }
}
impl Default for CoggingEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            amplitude_nm: 0.03,
            period_rad: 0.7391982714328925,
            phase_rad: 0.0,
        }
    }
}
impl Default for KneeSpringEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            stiffness_nm_rad: 0.3,
            rest_angle_rad: 0.0,
        }
    }
}
impl Default for RotorInertiaEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            reflected_kg_m2: 0.003,
        }
    }
}
impl Default for BacklashEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            play_rad: 0.01,
            transition_nm: 0.02,
        }
    }
}
impl Default for ImuDelayEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            delay_steps: 5,
        }
    }
}
impl Default for GyroBiasEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            bias_rad_s: 0.01,
        }
    }
}
impl Default for AccelMisalignmentEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            angle_rad: 0.03,
        }
    }
}
impl Default for CurrentOffsetEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            offset_nm: 0.05,
        }
    }
}
impl Default for TorqueConstantErrorEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            scale: 1.1,
        }
    }
}
impl Default for QuadraticDragEffect {
    fn default() -> Self {
        Self {
            enabled: false,
            coefficient_nm_s2_rad2: 0.01,
        }
    }
}

impl LegConfig {
    /// The physical parameters as a model parameter set.
    pub fn params(&self) -> LegParams {
        LegParams {
            l1: self.l1_m,
            lc1: self.lc1_m,
            m1: self.m1_kg,
            i1: self.i1_kg_m2,
            l2: self.l2_m,
            lc2: self.lc2_m,
            m2: self.m2_kg,
            i2: self.i2_kg_m2,
            viscous_pivot: self.viscous_pivot_nm_s_rad,
            viscous_knee: self.viscous_knee_nm_s_rad,
            coulomb_pivot: self.coulomb_pivot_nm,
            coulomb_knee: self.coulomb_knee_nm,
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

    /// Check ranges and consistency; errors name `file` and the key.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, message: String| {
            Err(ConfigError::Invalid {
                file: file.to_string(),
                key: key.to_string(),
                message,
            })
        };
        let positive: [(&str, f64); 17] = [
            ("leg.gravity_m_s2", self.leg.gravity_m_s2),
            ("leg.l1_m", self.leg.l1_m),
            ("leg.lc1_m", self.leg.lc1_m),
            ("leg.m1_kg", self.leg.m1_kg),
            ("leg.l2_m", self.leg.l2_m),
            ("leg.lc2_m", self.leg.lc2_m),
            ("leg.m2_kg", self.leg.m2_kg),
            ("limits.knee_torque_nm", self.limits.knee_torque_nm),
            ("limits.knee_speed_rad_s", self.limits.knee_speed_rad_s),
            ("limits.pivot_angle_rad", self.limits.pivot_angle_rad),
            ("limits.pivot_speed_rad_s", self.limits.pivot_speed_rad_s),
            ("motor.gear_ratio", self.motor.gear_ratio),
            (
                "motor.torque_constant_nm_a",
                self.motor.torque_constant_nm_a,
            ),
            ("motor.rated_torque_mnm", self.motor.rated_torque_mnm),
            (
                "sensors.shunt.full_scale_a",
                self.sensors.shunt.full_scale_a,
            ),
            ("sensors.imu.distance_m", self.sensors.imu.distance_m),
            ("simulation.rate_hz", self.simulation.rate_hz),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("must be a finite number > 0, got {v}"));
            }
        }
        let non_negative: [(&str, f64); 10] = [
            ("leg.i1_kg_m2", self.leg.i1_kg_m2),
            ("leg.i2_kg_m2", self.leg.i2_kg_m2),
            (
                "leg.viscous_pivot_nm_s_rad",
                self.leg.viscous_pivot_nm_s_rad,
            ),
            ("leg.viscous_knee_nm_s_rad", self.leg.viscous_knee_nm_s_rad),
            ("leg.coulomb_pivot_nm", self.leg.coulomb_pivot_nm),
            ("leg.coulomb_knee_nm", self.leg.coulomb_knee_nm),
            ("sensors.hall.noise_counts", self.sensors.hall.noise_counts),
            ("sensors.shunt.noise_a", self.sensors.shunt.noise_a),
            (
                "sensors.imu.accel_noise_density_m_s2_rthz",
                self.sensors.imu.accel_noise_density_m_s2_rthz,
            ),
            (
                "sensors.imu.gyro_noise_density_rad_s_rthz",
                self.sensors.imu.gyro_noise_density_rad_s_rthz,
            ),
        ];
        for (key, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(key, format!("must be a finite number ≥ 0, got {v}"));
            }
        }
        if !matches!(self.devices.sim_mode.as_str(), "lockstep" | "realtime") {
            return bad(
                "devices.sim_mode",
                format!(
                    "must be \"lockstep\" or \"realtime\", got {:?}",
                    self.devices.sim_mode
                ),
            );
        }
        if !(1..=127).contains(&self.devices.drive_node) {
            return bad(
                "devices.drive_node",
                format!(
                    "must be a CANopen node id 1…127, got {}",
                    self.devices.drive_node
                ),
            );
        }
        let w = &self.watchdogs;
        if !(100..=100_000).contains(&w.period_us) {
            return bad(
                "watchdogs.period_us",
                format!("must be 100…100000 µs, got {}", w.period_us),
            );
        }
        for (key, v) in [
            ("watchdogs.heartbeat_timeout_ms", w.heartbeat_timeout_ms),
            ("watchdogs.sensor_timeout_ms", w.sensor_timeout_ms),
            ("watchdogs.stall_limit_ms", w.stall_limit_ms),
            (
                "watchdogs.lockstep_stall_limit_ms",
                w.lockstep_stall_limit_ms,
            ),
        ] {
            if u64::from(v) * 1000 <= u64::from(w.period_us) {
                return bad(
                    key,
                    format!(
                        "must exceed one control period ({} µs), got {v} ms",
                        w.period_us
                    ),
                );
            }
        }
        if w.heartbeat_period_ms == 0
            || u32::from(w.heartbeat_period_ms) * 2 > w.heartbeat_timeout_ms
        {
            return bad(
                "watchdogs.heartbeat_period_ms",
                format!(
                    "must be ≥ 1 and at most half of heartbeat_timeout_ms ({}), got {}",
                    w.heartbeat_timeout_ms, w.heartbeat_period_ms
                ),
            );
        }
        if self.leg.lc1_m > self.leg.l1_m * 1.5 {
            return bad(
                "leg.lc1_m",
                format!(
                    "{} m is implausibly far beyond l1_m = {} m",
                    self.leg.lc1_m, self.leg.l1_m
                ),
            );
        }
        if self.limits.knee_angle_min_rad >= self.limits.knee_angle_max_rad {
            return bad(
                "limits.knee_angle_min_rad",
                format!(
                    "must be below limits.knee_angle_max_rad ({} ≥ {})",
                    self.limits.knee_angle_min_rad, self.limits.knee_angle_max_rad
                ),
            );
        }
        if self.sensors.optical.counts_per_rev == 0 {
            return bad("sensors.optical.counts_per_rev", "must be > 0".into());
        }
        if !(8..=24).contains(&self.sensors.hall.bits) {
            return bad(
                "sensors.hall.bits",
                format!("must be 8..=24, got {}", self.sensors.hall.bits),
            );
        }
        let hall_span = 1u32 << self.sensors.hall.bits;
        if self.sensors.hall.pivot_zero_counts >= hall_span {
            return bad(
                "sensors.hall.pivot_zero_counts",
                format!("must be below 2^bits = {hall_span}"),
            );
        }
        if self.sensors.hall.knee_zero_counts >= hall_span {
            return bad(
                "sensors.hall.knee_zero_counts",
                format!("must be below 2^bits = {hall_span}"),
            );
        }
        if !(8..=16).contains(&self.sensors.shunt.adc_bits) {
            return bad(
                "sensors.shunt.adc_bits",
                format!("must be 8..=16, got {}", self.sensors.shunt.adc_bits),
            );
        }
        if ![2, 4, 8, 16].contains(&self.sensors.imu.accel_range_g) {
            return bad(
                "sensors.imu.accel_range_g",
                format!(
                    "must be 2, 4, 8 or 16, got {}",
                    self.sensors.imu.accel_range_g
                ),
            );
        }
        if ![245, 500, 2000].contains(&self.sensors.imu.gyro_range_dps) {
            return bad(
                "sensors.imu.gyro_range_dps",
                format!(
                    "must be 245, 500 or 2000, got {}",
                    self.sensors.imu.gyro_range_dps
                ),
            );
        }
        let ratio = self.simulation.rate_hz / self.sensors.imu.rate_hz;
        if !(self.sensors.imu.rate_hz > 0.0 && ratio >= 1.0 && (ratio - ratio.round()).abs() < 1e-9)
        {
            return bad(
                "sensors.imu.rate_hz",
                format!(
                    "must divide simulation.rate_hz = {} Hz evenly, got {} Hz",
                    self.simulation.rate_hz, self.sensors.imu.rate_hz
                ),
            );
        }
        if self.simulation.substeps == 0 || self.simulation.substeps > 1000 {
            return bad(
                "simulation.substeps",
                format!("must be 1..=1000, got {}", self.simulation.substeps),
            );
        }
        if !(self.simulation.coulomb_smoothing_rad_s > 0.0) {
            return bad("simulation.coulomb_smoothing_rad_s", "must be > 0".into());
        }
        let e = &self.effects;
        if e.stribeck.enabled && !(e.stribeck.velocity_rad_s > 0.0) {
            return bad("effects.stribeck.velocity_rad_s", "must be > 0".into());
        }
        if e.cogging.enabled && !(e.cogging.period_rad > 0.0) {
            return bad("effects.cogging.period_rad", "must be > 0".into());
        }
        if e.rotor_inertia.enabled && !(e.rotor_inertia.reflected_kg_m2 >= 0.0) {
            return bad(
                "effects.rotor_inertia.reflected_kg_m2",
                "must be ≥ 0".into(),
            );
        }
        if e.backlash.enabled && !(e.backlash.play_rad >= 0.0 && e.backlash.transition_nm > 0.0) {
            return bad(
                "effects.backlash",
                "play_rad must be ≥ 0 and transition_nm > 0".into(),
            );
        }
        if e.torque_constant_error.enabled && !(e.torque_constant_error.scale > 0.0) {
            return bad("effects.torque_constant_error.scale", "must be > 0".into());
        }
        if e.imu_delay.enabled && e.imu_delay.delay_steps > 10_000 {
            return bad("effects.imu_delay.delay_steps", "must be ≤ 10000".into());
        }
        Ok(())
    }

    /// Bench step period in seconds.
    pub fn dt(&self) -> f64 {
        1.0 / self.simulation.rate_hz
    }
}
