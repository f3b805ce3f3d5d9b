//! Locating the disagreement: residual diagnostics of a fitted model on its identification data —
//! whiteness per residual group, cross-correlations (plain and Billings-style nonlinear) with inputs
//! and states, and conditional views (vs knee velocity, angle, torque, angle modulo the strongest
//! period, around knee reversals, and the lag between the gyro and the latent pivot rate).

use serde::{Deserialize, Serialize};

use super::diagnostics::{
    AnglePeriodogram, BinnedView, CrossCorrelation, LagScan, LjungBox, ReversalView,
    angle_periodogram, billings_tests, binned_view, cross_correlation, lag_scan, ljung_box,
    periodic_view, reversal_view,
};
use super::fit::{ModelFit, model_residuals};
use super::json::null_as_nan;
use super::library::{G_GYRO, G_KNEE, cogging_wavenumbers};
use crate::identify::{IdentifyError, Prepared};

/// Residual groups in report order.
pub const GROUP_NAMES: [&str; 5] = ["gyro", "accel_x", "accel_y", "pivot_torque", "knee_torque"];

/// Diagnostics of one fitted model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Effects of the model diagnosed.
    pub model: Vec<String>,
    /// Ljung–Box (20 lags) per residual group, in [`GROUP_NAMES`] order.
    pub whiteness: Vec<(String, LjungBox)>,
    /// RMS of each residual group (raw units).
    #[serde(deserialize_with = "null_as_nan")]
    pub rms: Vec<(String, f64)>,
    /// Knee-torque residual against inputs and states (lags ±50 samples).
    pub cross_correlations: Vec<CrossCorrelation>,
    /// Billings–Voon nonlinear correlations of the knee residual with q̇2 (lags 0…20).
    pub nonlinear_correlations: Vec<CrossCorrelation>,
    /// Knee residual vs q̇2, q2 and τ2 (20 equal-count bins).
    pub binned: Vec<BinnedView>,
    /// Angle-domain periodogram of the knee residual (periods 0.05–1.5 rad).
    pub periodogram: AnglePeriodogram,
    /// Knee residual vs q2 modulo the periodogram's best period.
    pub periodic: BinnedView,
    /// Knee residual around knee-velocity reversals (±50 samples).
    pub reversals: ReversalView,
    /// Gyro vs the latent pivot rate shifted by ±20 samples (Σ squared difference).
    pub stream_lag: LagScan,
}

/// Diagnose `model` on its data `p`.
pub fn locate(p: &Prepared, model: &ModelFit) -> Result<Diagnostics, IdentifyError> {
    let res = model_residuals(p, model)?;
    let n = res.len();
    let inner = |v: &[f64]| v[1..p.len() - 1].to_vec();
    let group = |g: usize| res.iter().map(|r| r[g]).collect::<Vec<f64>>();
    let knee = group(G_KNEE);
    let tau = inner(&p.tau2);
    let qd2 = inner(&p.qd2_w);
    let q2 = inner(&p.q2_w);
    let whiteness = (0..5)
        .map(|g| (GROUP_NAMES[g].to_string(), ljung_box(&group(g), 20)))
        .collect();
    let rms = (0..5)
        .map(|g| {
            let v = group(g);
            let m = (v.iter().map(|x| x * x).sum::<f64>() / n.max(1) as f64).sqrt();
            (GROUP_NAMES[g].to_string(), m)
        })
        .collect();
    let qdd1: Vec<f64> = (1..p.len() - 1)
        .map(|k| {
            (model.fit.q1[k + 1] - 2.0 * model.fit.q1[k] + model.fit.q1[k - 1]) / (p.ts * p.ts)
        })
        .collect();
    let cross_correlations = vec![
        cross_correlation("knee_torque", &knee, &tau, 50),
        cross_correlation("knee_velocity", &knee, &qd2, 50),
        cross_correlation("knee_angle", &knee, &q2, 50),
        cross_correlation("pivot_acceleration", &knee, &qdd1, 50),
    ];
    let nonlinear_correlations = billings_tests("knee_velocity", &knee, &qd2, 20);
    let binned = vec![
        binned_view("knee_velocity", &qd2, &knee, 20),
        binned_view("knee_angle", &q2, &knee, 20),
        binned_view("knee_torque", &tau, &knee, 20),
    ];
    let span = q2.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - q2.iter().copied().fold(f64::INFINITY, f64::min);
    let periodogram = angle_periodogram(&q2, &knee, &cogging_wavenumbers(span));
    let periodic = periodic_view("knee_angle", &q2, &knee, periodogram.best_period, 16);
    let reversals = reversal_view(&qd2, &knee, 50, 50);
    let gz = inner(&p.gz);
    let v: Vec<f64> = (1..p.len() - 1)
        .map(|k| (model.fit.q1[k + 1] - model.fit.q1[k - 1]) / (2.0 * p.ts))
        .collect();
    let gyro_mean = group(G_GYRO).iter().sum::<f64>() / n.max(1) as f64;
    let stream_lag = lag_scan(20, |l| {
        (20..n.saturating_sub(20))
            .map(|k| {
                let j = (k as i64 + l) as usize;
                (gz[j] - gyro_mean - v[k]).powi(2)
            })
            .sum()
    });
    Ok(Diagnostics {
        model: model
            .effects
            .iter()
            .map(|c| c.effect.id().to_string())
            .collect(),
        whiteness,
        rms,
        cross_correlations,
        nonlinear_correlations,
        binned,
        periodogram,
        periodic,
        reversals,
        stream_lag,
    })
}
