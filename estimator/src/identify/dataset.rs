//! A session as column vectors, with the rig constants the estimators need.

use crate::bench::Bench;
use crate::config::RigConfig;
use crate::excitation::Multisine;
use crate::interchange::InterchangeRow;

use super::error::IdentifyError;

/// A session on a uniform time grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Sampling period T_s [s] (median of the time steps).
    pub ts: f64,
    /// Gravitational acceleration g [m/s²].
    pub g: f64,
    /// IMU distance from the pivot l_s [m].
    pub l_s: f64,
    /// Time [s].
    pub t: Vec<f64>,
    /// Knee torque [N·m].
    pub tau2: Vec<f64>,
    /// Knee angle from the optical encoder [rad].
    pub q2_opt: Vec<f64>,
    /// Pivot angle from the Hall encoder [rad] (benchmark only).
    pub q1_hall: Vec<f64>,
    /// Knee angle from the Hall encoder [rad] (benchmark only).
    pub q2_hall: Vec<f64>,
    /// Accelerometer x_s [m/s²].
    pub ax: Vec<f64>,
    /// Accelerometer y_s [m/s²].
    pub ay: Vec<f64>,
    /// Gyroscope z_s [rad/s].
    pub gz: Vec<f64>,
}

impl Dataset {
    /// Build from interchange rows and the rig (for l_s and g). Rejects sessions whose sampling is not
    /// uniform within 1 % (resample before identifying).
    pub fn from_rows(rows: &[InterchangeRow], rig: &RigConfig) -> Result<Self, IdentifyError> {
        if rows.len() < 3 {
            return Err(IdentifyError::Settings(format!(
                "session has {} rows; need at least 3",
                rows.len()
            )));
        }
        let mut dts: Vec<f64> = rows.windows(2).map(|w| w[1].t - w[0].t).collect();
        dts.sort_by(f64::total_cmp);
        let ts = dts[dts.len() / 2];
        if !(ts > 0.0) || dts[0] < 0.99 * ts || dts[dts.len() - 1] > 1.01 * ts {
            return Err(IdentifyError::Settings(format!(
                "session is not uniformly sampled: steps from {} s to {} s (median {} s)",
                dts[0],
                dts[dts.len() - 1],
                ts
            )));
        }
        let col = |f: fn(&InterchangeRow) -> f64| rows.iter().map(f).collect::<Vec<_>>();
        Ok(Self {
            ts,
            g: rig.leg.gravity_m_s2,
            l_s: rig.sensors.imu.distance_m,
            t: col(|r| r.t),
            tau2: col(|r| r.tau2),
            q2_opt: col(|r| r.q2_opt),
            q1_hall: col(|r| r.q1_hall),
            q2_hall: col(|r| r.q2_hall),
            ax: col(|r| r.ax),
            ay: col(|r| r.ay),
            gz: col(|r| r.gz),
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether the dataset has no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Samples `[start, end)` as a new dataset.
    pub fn slice(&self, start: usize, end: usize) -> Self {
        let end = end.min(self.len());
        let start = start.min(end);
        let s = |v: &Vec<f64>| v[start..end].to_vec();
        Self {
            ts: self.ts,
            g: self.g,
            l_s: self.l_s,
            t: s(&self.t),
            tau2: s(&self.tau2),
            q2_opt: s(&self.q2_opt),
            q1_hall: s(&self.q1_hall),
            q2_hall: s(&self.q2_hall),
            ax: s(&self.ax),
            ay: s(&self.ay),
            gz: s(&self.gz),
        }
    }

    /// Split at `fraction` of the samples: (identification part, validation part).
    pub fn split(&self, fraction: f64) -> (Self, Self) {
        let k = ((self.len() as f64) * fraction.clamp(0.0, 1.0)).round() as usize;
        (self.slice(0, k), self.slice(k, self.len()))
    }
}

/// Simulate `seconds` of the default multisine knee excitation on the bench (as `leg sim` does).
pub fn simulate_session(
    rig: &RigConfig,
    seconds: f64,
    seed: u64,
    noise: bool,
) -> Result<Vec<InterchangeRow>, IdentifyError> {
    let mut bench = Bench::with_noise(rig, seed, noise);
    let excitation = Multisine::default_knee_torque();
    let n = (seconds * rig.simulation.rate_hz).round() as usize;
    let mut rows = Vec::with_capacity(n);
    for _ in 0..n {
        let t = bench.time_s();
        let tau = excitation
            .value(t, seconds)
            .clamp(-rig.limits.knee_torque_nm, rig.limits.knee_torque_nm);
        let s = bench
            .step(tau)
            .map_err(|e| IdentifyError::Numerical(format!("bench: {e}")))?;
        rows.push(InterchangeRow::from(&s));
    }
    Ok(rows)
}
