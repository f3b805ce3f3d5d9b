//! `[effects]` (physics): the catalogue of optional unmodelled effects of the simulated bench, all off
//! by default.

use serde::{Deserialize, Serialize};

use super::error::InvalidValue;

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

impl EffectsConfig {
    /// Check `[effects]`: the parameters of every enabled effect (a disabled one may hold anything).
    pub fn validate(&self) -> Result<(), InvalidValue> {
        let bad = |key: &str, message: &str| Err(InvalidValue::new(key, message));
        if self.stribeck.enabled && !(self.stribeck.velocity_rad_s > 0.0) {
            return bad("effects.stribeck.velocity_rad_s", "must be > 0");
        }
        if self.cogging.enabled && !(self.cogging.period_rad > 0.0) {
            return bad("effects.cogging.period_rad", "must be > 0");
        }
        if self.rotor_inertia.enabled && !(self.rotor_inertia.reflected_kg_m2 >= 0.0) {
            return bad("effects.rotor_inertia.reflected_kg_m2", "must be ≥ 0");
        }
        if self.backlash.enabled
            && !(self.backlash.play_rad >= 0.0 && self.backlash.transition_nm > 0.0)
        {
            return bad(
                "effects.backlash",
                "play_rad must be ≥ 0 and transition_nm > 0",
            );
        }
        if self.torque_constant_error.enabled && !(self.torque_constant_error.scale > 0.0) {
            return bad("effects.torque_constant_error.scale", "must be > 0");
        }
        if self.imu_delay.enabled && self.imu_delay.delay_steps > 10_000 {
            return bad("effects.imu_delay.delay_steps", "must be ≤ 10000");
        }
        Ok(())
    }
}
