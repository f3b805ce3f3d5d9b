//! Knee excitation signals.

use serde::{Deserialize, Serialize};

/// One sinusoidal component a·sin(2π f t + φ).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sine {
    /// Frequency f [Hz].
    pub freq_hz: f64,
    /// Amplitude a (units of the excited quantity).
    pub amplitude: f64,
    /// Phase φ [rad].
    #[serde(default)]
    pub phase_rad: f64,
}

/// A multisine with a raised-cosine ramp-in and ramp-out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Multisine {
    /// Components.
    pub components: Vec<Sine>,
    /// Constant offset.
    #[serde(default)]
    pub offset: f64,
    /// Ramp-in and ramp-out duration [s].
    #[serde(default)]
    pub ramp_s: f64,
}

impl Multisine {
    /// The default knee-torque excitation of `leg sim`: five components 0.3–3.1 Hz with Schroeder
    /// phases, amplitudes chosen so the default rig stays well inside its limits.
    pub fn default_knee_torque() -> Self {
        let freqs = [0.31, 0.67, 1.13, 1.79, 2.71];
        let amps = [0.250, 0.175, 0.125, 0.090, 0.060];
        let k = freqs.len() as f64;
        let components = freqs
            .iter()
            .zip(amps)
            .enumerate()
            .map(|(i, (&f, a))| {
                let i = i as f64 + 1.0;
                Sine {
                    freq_hz: f,
                    amplitude: a,
                    phase_rad: -std::f64::consts::PI * i * (i - 1.0) / k,
                }
            })
            .collect();
        Self {
            components,
            offset: 0.0,
            ramp_s: 1.0,
        }
    }

    /// Value at time `t` of an experiment lasting `duration` (the ramps shape both ends).
    pub fn value(&self, t: f64, duration: f64) -> f64 {
        let raw: f64 = self.offset
            + self
                .components
                .iter()
                .map(|c| c.amplitude * (std::f64::consts::TAU * c.freq_hz * t + c.phase_rad).sin())
                .sum::<f64>();
        raw * ramp_window(t, duration, self.ramp_s)
    }
}

/// Raised-cosine window: 0 → 1 over `ramp` at the start, 1 → 0 over `ramp` before `duration`.
pub fn ramp_window(t: f64, duration: f64, ramp: f64) -> f64 {
    if t < 0.0 || t > duration {
        return 0.0;
    }
    if ramp <= 0.0 {
        return 1.0;
    }
    let edge = |x: f64| {
        if x >= ramp {
            1.0
        } else {
            0.5 - 0.5 * (std::f64::consts::PI * x / ramp).cos()
        }
    };
    edge(t).min(edge(duration - t))
}
