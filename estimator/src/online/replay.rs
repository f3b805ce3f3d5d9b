//! Running a filter offline over a session and scoring it against the Hall benchmark.
//!
//! The reference for q1 is the pivot Hall encoder itself (quantized to 2π/2^bits). The reference for
//! q̇1 is the Hall angle low-passed with a zero-phase Butterworth (default 4th order, 15 Hz) and
//! differentiated by central differences (default half-width 2 samples) — not the gyroscope, which is
//! one of the filter's own inputs. Scores skip an initial settling time (default 1 s) so the start-up
//! transient from the initial guess does not dominate.

use crate::identify::diff::central_difference;
use crate::identify::filter::lowpass;
use crate::interchange::InterchangeRow;

use super::error::OnlineError;
use super::estimate::Estimate;
use super::filter::OnlineFilter;
use super::measurement::Measurement;
use super::params::FilterParams;
use super::settings::FilterSettings;

/// Settings of the reference and the scoring.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplaySettings {
    /// Samples before this time after the first row are not scored [s].
    pub settle_s: f64,
    /// Cut-off of the zero-phase low-pass applied to the Hall angle before differentiating [Hz].
    pub ref_cutoff_hz: f64,
    /// Order of that Butterworth low-pass.
    pub ref_order: usize,
    /// Central-difference half-width for the q̇1 reference [samples].
    pub ref_n_cd: usize,
}

impl Default for ReplaySettings {
    fn default() -> Self {
        Self {
            settle_s: 1.0,
            ref_cutoff_hz: 15.0,
            ref_order: 4,
            ref_n_cd: 2,
        }
    }
}

/// The Hall benchmark of a session: q1 as measured and q̇1 from its filtered central differences.
#[derive(Debug, Clone, PartialEq)]
pub struct HallReference {
    /// Pivot angle from the Hall encoder [rad].
    pub q1: Vec<f64>,
    /// Pivot rate from the filtered Hall angle [rad/s].
    pub qd1: Vec<f64>,
}

/// Median sampling period of the rows [s].
pub fn median_period(rows: &[InterchangeRow]) -> Option<f64> {
    if rows.len() < 2 {
        return None;
    }
    let mut d: Vec<f64> = rows.windows(2).map(|w| w[1].t - w[0].t).collect();
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2]).filter(|t| *t > 0.0)
}

/// The Hall reference of `rows`.
pub fn hall_reference(
    rows: &[InterchangeRow],
    settings: &ReplaySettings,
) -> Result<HallReference, OnlineError> {
    let ts = median_period(rows)
        .ok_or_else(|| OnlineError::Settings("session too short or not increasing in t".into()))?;
    let q1: Vec<f64> = rows.iter().map(|r| r.q1_hall).collect();
    let filtered = lowpass(&q1, settings.ref_order, settings.ref_cutoff_hz, 1.0 / ts)
        .map_err(|e| OnlineError::Settings(format!("Hall reference: {e}")))?;
    let qd1 = central_difference(&filtered, settings.ref_n_cd, ts);
    Ok(HallReference { q1, qd1 })
}

/// The filter's estimates over a session, one per row.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Track {
    /// Estimates in row order.
    pub estimates: Vec<Estimate>,
}

impl Track {
    /// q1 estimates [rad].
    pub fn q1(&self) -> Vec<f64> {
        self.estimates.iter().map(|e| e.q[0]).collect()
    }

    /// q̇1 estimates [rad/s].
    pub fn qd1(&self) -> Vec<f64> {
        self.estimates.iter().map(|e| e.qd[0]).collect()
    }

    /// Re-initializations after numerical failures over the session.
    pub fn resets(&self) -> u32 {
        self.estimates.last().map_or(0, |e| e.resets)
    }
}

/// Run a filter over `rows` (torque `tau2`, encoder, IMU), one step per row. `params.dt` must match the
/// session's sampling period within 1 %.
pub fn run(
    rows: &[InterchangeRow],
    params: &FilterParams,
    settings: &FilterSettings,
) -> Result<Track, OnlineError> {
    if let Some(ts) = median_period(rows)
        && (ts - params.dt).abs() > 0.01 * params.dt
    {
        return Err(OnlineError::Settings(format!(
            "session sampled every {ts} s but the filter's period is {} s",
            params.dt
        )));
    }
    let mut f = OnlineFilter::new(params, settings)?;
    let estimates = rows
        .iter()
        .map(|r| f.step(r.tau2, &Measurement::from_row(r)))
        .collect();
    Ok(Track { estimates })
}

/// Root-mean-square errors of q1 and q̇1 over the scored samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmse {
    /// q1 RMSE [rad] (NaN if an estimate was not finite).
    pub q1_rad: f64,
    /// q̇1 RMSE [rad/s].
    pub qd1_rad_s: f64,
    /// Largest |q1 error| [rad].
    pub q1_max_abs_rad: f64,
    /// Number of scored samples.
    pub samples: usize,
}

/// RMSE of (`q1`, `qd1`) against (`ref_q1`, `ref_qd1`) from index `start` on.
pub fn rmse(q1: &[f64], qd1: &[f64], ref_q1: &[f64], ref_qd1: &[f64], start: usize) -> Rmse {
    let n = q1.len().min(qd1.len()).min(ref_q1.len()).min(ref_qd1.len());
    let start = start.min(n);
    let (mut s1, mut s2, mut mx, mut bad) = (0.0, 0.0, 0.0f64, false);
    for k in start..n {
        let e1 = q1[k] - ref_q1[k];
        let e2 = qd1[k] - ref_qd1[k];
        s1 += e1 * e1;
        s2 += e2 * e2;
        if e1.is_finite() {
            mx = mx.max(e1.abs());
        } else {
            bad = true;
        }
    }
    if bad {
        mx = f64::NAN;
    }
    let m = (n - start).max(1) as f64;
    Rmse {
        q1_rad: (s1 / m).sqrt(),
        qd1_rad_s: (s2 / m).sqrt(),
        q1_max_abs_rad: mx,
        samples: n - start,
    }
}

/// Index of the first scored sample of `rows` under `settings`.
pub fn settle_index(rows: &[InterchangeRow], settings: &ReplaySettings) -> usize {
    let t0 = rows.first().map_or(0.0, |r| r.t);
    rows.iter()
        .position(|r| r.t - t0 >= settings.settle_s)
        .unwrap_or(rows.len())
}

/// Run a filter over a session and score it against the Hall reference.
pub fn score_against_hall(
    rows: &[InterchangeRow],
    reference: &HallReference,
    params: &FilterParams,
    settings: &FilterSettings,
    replay: &ReplaySettings,
) -> Result<(Track, Rmse), OnlineError> {
    let track = run(rows, params, settings)?;
    let r = rmse(
        &track.q1(),
        &track.qd1(),
        &reference.q1,
        &reference.qd1,
        settle_index(rows, replay),
    );
    Ok((track, r))
}
