//! Significance thresholds of the candidates, calibrated on sessions without hidden effects.
//!
//! A candidate is significant when its ΔBIC exceeds its threshold. BIC alone would use 0 (any
//! positive ΔBIC favours the larger model), but the residuals of a real identification are neither
//! white nor exactly Gaussian — the latent q1 and the filtered knee derivatives leave correlated
//! errors — and the simulated bench's gyro drifts (a random-walk bias) even in a "clean" session.
//! So each threshold is set above the largest ΔBIC that effect reached on clean sessions:
//! `leg study discrepancy --calibrate` runs clean sessions (noise seeds 90000…, disjoint from the
//! study's) and prints, per candidate, the median, 95th percentile and maximum of its ΔBIC. The
//! table below holds 1.5 × the maximum over 40 calibration runs, rounded up to 5, with a floor of
//! [`FLOOR`] (every candidate but two never exceeded −4 on clean data). docs/discrepancy.md
//! records the calibration run.

use super::library::EffectId;

/// Smallest threshold: ΔBIC = 10 is "very strong" evidence on the Kass–Raftery scale.
pub const FLOOR: f64 = 10.0;

/// ΔBIC threshold of `e`.
pub fn threshold(e: EffectId) -> f64 {
    let t: f64 = match e {
        EffectId::StribeckFriction => 45.0,
        EffectId::AsymmetricCoulomb => 10.0,
        EffectId::Cogging => 10.0,
        EffectId::KneeSpring => 10.0,
        EffectId::RotorInertia => 10.0,
        EffectId::Backlash => 10.0,
        EffectId::ImuDelay => 10.0,
        EffectId::GyroBias => 425.0,
        EffectId::AccelMisalignment => 10.0,
        EffectId::CurrentOffset => 10.0,
        EffectId::ResidualVsKneeVelocity => 10.0,
        EffectId::ResidualVsKneeAngle => 10.0,
    };
    t.max(FLOOR)
}
