//! Pre-flight check: before any torque is sent, the experiment is simulated on the rig's nominal model
//! (noise-free sensors, no unmodelled effects) with its controller in the loop, and refused if the predicted
//! torque request, knee angle, knee speed, pivot angle or pivot speed break the rig's limits.

use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;

use super::control::{ControlState, KneeController};
use super::spec::ExperimentSpec;

/// One predicted limit violation (the first instant of each kind).
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    /// Quantity.
    pub what: &'static str,
    /// Config key of the limit.
    pub key: &'static str,
    /// Peak predicted value.
    pub value: f64,
    /// The limit.
    pub limit: f64,
    /// First time the limit is crossed [s].
    pub t_s: f64,
}

/// Peaks of the predicted motion.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Prediction {
    /// Peak |τ2| requested [N·m].
    pub max_torque_nm: f64,
    /// Lowest and highest knee angle [rad].
    pub knee_range_rad: [f64; 2],
    /// Peak |q̇2| [rad/s].
    pub max_knee_speed_rad_s: f64,
    /// Peak |q1| [rad].
    pub max_pivot_angle_rad: f64,
    /// Peak |q̇1| [rad/s].
    pub max_pivot_speed_rad_s: f64,
    /// Violations, empty when the experiment is safe.
    pub violations: Vec<Violation>,
}

/// Why an experiment was refused.
#[derive(Debug, thiserror::Error)]
pub enum PreflightError {
    /// A limit would be broken.
    #[error("experiment `{name}` refused: {}", describe(.violations))]
    Refused {
        /// Experiment name.
        name: String,
        /// What would happen.
        violations: Vec<Violation>,
    },
    /// The simulation itself failed.
    #[error("experiment `{name}` refused: its simulation diverged ({cause})")]
    Diverged {
        /// Experiment name.
        name: String,
        /// Cause (part of the message).
        cause: leg_estimator::bench::BenchError,
    },
}

fn describe(v: &[Violation]) -> String {
    v.iter()
        .map(|x| {
            format!(
                "predicted {} {:.3} at t = {:.2} s breaks {} = {}",
                x.what, x.value, x.t_s, x.key, x.limit
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Simulate `spec` on `rig`'s nominal model and return the predicted peaks and violations.
pub fn predict(spec: &ExperimentSpec, rig: &RigConfig) -> Result<Prediction, PreflightError> {
    predict_with_progress(spec, rig, &mut |_| {})
}

/// [`predict`], telling `progress` the fraction simulated (0…1) about a hundred times on the way.
pub fn predict_with_progress(
    spec: &ExperimentSpec,
    rig: &RigConfig,
    progress: &mut dyn FnMut(f64),
) -> Result<Prediction, PreflightError> {
    let mut nominal = rig.clone();
    nominal.effects = Default::default();
    let mut bench = Bench::with_noise(&nominal, 0, false);
    let ctl = KneeController::new(spec, nominal.leg.params().beta(), nominal.leg.gravity_m_s2);
    let l = &rig.limits;
    let n = (spec.duration_s * nominal.simulation.rate_hz).ceil() as usize;
    let mut p = Prediction {
        knee_range_rad: [f64::INFINITY, f64::NEG_INFINITY],
        ..Prediction::default()
    };
    let mut seen = [false; 6];
    let mut flag = |i: usize, what, key, value: f64, limit: f64, t_s, out: &mut Vec<Violation>| {
        if !seen[i] {
            seen[i] = true;
            out.push(Violation {
                what,
                key,
                value,
                limit,
                t_s,
            });
        }
    };
    let mut violations = Vec::new();
    let every = (n / 100).max(1);
    for k in 0..=n {
        if k % every == 0 {
            progress(k as f64 / n.max(1) as f64);
        }
        let t = bench.time_s();
        let st = bench.state();
        let x = ControlState {
            q: [st.q[0], st.q[1]],
            qd: [st.qd[0], st.qd[1]],
        };
        let tau = ctl.torque(t, &x);
        let (q1, q2, qd1, qd2) = (x.q[0], x.q[1], x.qd[0], x.qd[1]);
        p.max_torque_nm = p.max_torque_nm.max(tau.abs());
        p.knee_range_rad = [p.knee_range_rad[0].min(q2), p.knee_range_rad[1].max(q2)];
        p.max_knee_speed_rad_s = p.max_knee_speed_rad_s.max(qd2.abs());
        p.max_pivot_angle_rad = p.max_pivot_angle_rad.max(q1.abs());
        p.max_pivot_speed_rad_s = p.max_pivot_speed_rad_s.max(qd1.abs());
        if tau.abs() > l.knee_torque_nm {
            flag(
                0,
                "knee torque",
                "limits.knee_torque_nm",
                tau.abs(),
                l.knee_torque_nm,
                t,
                &mut violations,
            );
        }
        if q2 > l.knee_angle_max_rad {
            flag(
                1,
                "knee angle",
                "limits.knee_angle_max_rad",
                q2,
                l.knee_angle_max_rad,
                t,
                &mut violations,
            );
        }
        if q2 < l.knee_angle_min_rad {
            flag(
                2,
                "knee angle",
                "limits.knee_angle_min_rad",
                q2,
                l.knee_angle_min_rad,
                t,
                &mut violations,
            );
        }
        if qd2.abs() > l.knee_speed_rad_s {
            flag(
                3,
                "knee speed",
                "limits.knee_speed_rad_s",
                qd2.abs(),
                l.knee_speed_rad_s,
                t,
                &mut violations,
            );
        }
        if q1.abs() > l.pivot_angle_rad {
            flag(
                4,
                "pivot angle",
                "limits.pivot_angle_rad",
                q1.abs(),
                l.pivot_angle_rad,
                t,
                &mut violations,
            );
        }
        if qd1.abs() > l.pivot_speed_rad_s {
            flag(
                5,
                "pivot speed",
                "limits.pivot_speed_rad_s",
                qd1.abs(),
                l.pivot_speed_rad_s,
                t,
                &mut violations,
            );
        }
        bench.step(tau).map_err(|cause| PreflightError::Diverged {
            name: spec.name.clone(),
            cause,
        })?;
    }
    // Report peaks, not first-crossing values.
    for v in &mut violations {
        v.value = match v.key {
            "limits.knee_torque_nm" => p.max_torque_nm,
            "limits.knee_angle_max_rad" => p.knee_range_rad[1],
            "limits.knee_angle_min_rad" => p.knee_range_rad[0],
            "limits.knee_speed_rad_s" => p.max_knee_speed_rad_s,
            "limits.pivot_angle_rad" => p.max_pivot_angle_rad,
            _ => p.max_pivot_speed_rad_s,
        };
    }
    p.violations = violations;
    Ok(p)
}

/// Simulate and refuse on any violation.
pub fn check(spec: &ExperimentSpec, rig: &RigConfig) -> Result<Prediction, PreflightError> {
    check_with_progress(spec, rig, &mut |_| {})
}

/// [`check`] with the progress of [`predict_with_progress`].
pub fn check_with_progress(
    spec: &ExperimentSpec,
    rig: &RigConfig,
    progress: &mut dyn FnMut(f64),
) -> Result<Prediction, PreflightError> {
    let p = predict_with_progress(spec, rig, progress)?;
    if p.violations.is_empty() {
        Ok(p)
    } else {
        Err(PreflightError::Refused {
            name: spec.name.clone(),
            violations: p.violations,
        })
    }
}
