//! Excitation design: choose the Fourier coefficients of a knee-angle reference so that the leg's regressor
//! along the predicted motion is well conditioned, while the pre-flight prediction stays inside the rig's
//! limits (with a margin). The criterion is the condition number of the stacked regressor (both rows, pivot
//! row included) after scaling each column to unit norm, or D-optimality (−log det of the information
//! matrix of the same scaled regressor) — the two criteria FloBaRoID and BIRDy offer.
//!
//! The search is a seeded random multi-start followed by a Nelder–Mead simplex on the coefficients; each
//! evaluation simulates the experiment on the nominal model with the controller in the loop.

use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::model::PlanarChain;
use leg_estimator::model::leg::{Leg, N_BETA};
use nalgebra::{DMatrix, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::control::{ControlState, KneeController};
use super::spec::{Excitation, ExperimentSpec, Mode, PositionControl, Segments};

/// Which optimality criterion to minimize.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Criterion {
    /// Condition number of the column-normalized regressor.
    Condition,
    /// −log det of the column-normalized information matrix (per sample).
    DOptimal,
}

/// Design settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignOptions {
    /// Number of harmonics L.
    pub harmonics: usize,
    /// Fundamental frequency [Hz].
    pub base_freq_hz: f64,
    /// Experiment duration [s].
    pub duration_s: f64,
    /// Ramp time [s].
    pub ramp_s: f64,
    /// Fraction of each limit the predicted motion may use (e.g. 0.8).
    pub limit_margin: f64,
    /// Criterion.
    pub criterion: Criterion,
    /// Cost evaluations allowed.
    pub evaluations: usize,
    /// Seed of the random starts.
    pub seed: u64,
}

/// The result of a design.
#[derive(Debug, Clone)]
pub struct Design {
    /// The experiment (position mode, Fourier reference).
    pub spec: ExperimentSpec,
    /// Condition number of the column-normalized regressor.
    pub condition: f64,
    /// Criterion value.
    pub cost: f64,
    /// Evaluations used.
    pub evaluations: usize,
}

/// Errors of the design.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    /// No candidate stayed inside the limits.
    #[error(
        "no excitation within {margin:.0} % of the rig's limits was found in {evaluations} evaluations"
    )]
    Infeasible {
        /// The margin in percent.
        margin: f64,
        /// Evaluations used.
        evaluations: usize,
    },
    /// Bad options.
    #[error("invalid design option: {0}")]
    Options(String),
}

fn make_spec(o: &DesignOptions, x: &[f64]) -> ExperimentSpec {
    let l = o.harmonics;
    ExperimentSpec {
        name: "designed-fourier".into(),
        duration_s: o.duration_s,
        ramp_s: o.ramp_s,
        mode: Mode::Position,
        excitation: Excitation::Fourier {
            base_freq_hz: o.base_freq_hz,
            a: x[..l].to_vec(),
            b: x[l..].to_vec(),
            offset: 0.0,
        },
        position: PositionControl::default(),
        segments: Segments::default(),
    }
}

/// Evaluate a candidate: (criterion value, condition number), or None when it breaks the scaled limits.
fn evaluate(o: &DesignOptions, rig: &RigConfig, x: &[f64]) -> Option<(f64, f64)> {
    let spec = make_spec(o, x);
    let mut nominal = rig.clone();
    nominal.effects = Default::default();
    nominal.simulation.substeps = 2;
    let beta = nominal.leg.params().beta();
    let g = nominal.leg.gravity_m_s2;
    let ctl = KneeController::new(&spec, beta, g);
    let leg = Leg::new(g);
    let mut bench = Bench::with_noise(&nominal, 0, false);
    let lim = &rig.limits;
    let m = o.limit_margin;
    let n = (o.duration_s * nominal.simulation.rate_hz) as usize;
    let every = (nominal.simulation.rate_hz / 50.0).max(1.0) as usize; // regressor rows at 50 Hz
    let mut rows: Vec<[f64; N_BETA]> = Vec::with_capacity(2 * n / every + 2);
    for k in 0..n {
        let t = bench.time_s();
        let s = bench.state();
        let x = ControlState {
            q: [s.q[0], s.q[1]],
            qd: [s.qd[0], s.qd[1]],
        };
        let tau = ctl.torque(t, &x);
        if tau.abs() > m * lim.knee_torque_nm
            || s.q[1] > m * lim.knee_angle_max_rad
            || s.q[1] < m * lim.knee_angle_min_rad
            || s.qd[1].abs() > m * lim.knee_speed_rad_s
            || s.q[0].abs() > m * lim.pivot_angle_rad
            || s.qd[0].abs() > m * lim.pivot_speed_rad_s
        {
            return None;
        }
        let sample = bench.step(tau).ok()?;
        if k % every == 0 {
            let z = leg.regressor(
                &s.q,
                &s.qd,
                &Vector2::new(sample.truth.qdd[0], sample.truth.qdd[1]),
            );
            for r in 0..2 {
                let mut row = [0.0; N_BETA];
                for (c, v) in row.iter_mut().enumerate() {
                    *v = z[(r, c)];
                }
                rows.push(row);
            }
        }
    }
    let mut z = DMatrix::from_fn(rows.len(), N_BETA, |r, c| rows[r][c]);
    for mut col in z.column_iter_mut() {
        let nrm = col.norm();
        if nrm > 0.0 {
            col /= nrm;
        }
    }
    let sv = z.clone().svd(false, false).singular_values;
    let (smax, smin) = (sv.max(), sv.min());
    let cond = if smin > 0.0 {
        smax / smin
    } else {
        f64::INFINITY
    };
    let cost = match o.criterion {
        Criterion::Condition => cond,
        Criterion::DOptimal => -sv.iter().map(|s| (s * s).max(1e-300).ln()).sum::<f64>(),
    };
    cost.is_finite().then_some((cost, cond))
}

/// Design a Fourier knee-angle excitation for `rig`.
pub fn design(o: &DesignOptions, rig: &RigConfig) -> Result<Design, DesignError> {
    if o.harmonics == 0 || o.harmonics > 20 {
        return Err(DesignError::Options(format!(
            "harmonics must be 1..=20, got {}",
            o.harmonics
        )));
    }
    if !(o.base_freq_hz > 0.0
        && o.duration_s > 2.0 * o.ramp_s
        && o.limit_margin > 0.0
        && o.limit_margin <= 1.0)
    {
        return Err(DesignError::Options(
            "need base_freq_hz > 0, duration_s > 2·ramp_s and 0 < margin ≤ 1".into(),
        ));
    }
    if !(o.duration_s <= super::spec::MAX_DURATION_S) {
        return Err(DesignError::Options(format!(
            "duration_s must be at most {} s (the longest experiment), got {}",
            super::spec::MAX_DURATION_S,
            o.duration_s
        )));
    }
    let dim = 2 * o.harmonics;
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let mut evals = 0usize;
    let f = |x: &[f64], evals: &mut usize| {
        *evals += 1;
        evaluate(o, rig, x).map_or(f64::INFINITY, |(c, _)| c)
    };
    // Random starts: coefficient scale s·(ω_f l) so each harmonic's angle amplitude is ~s.
    let wf = std::f64::consts::TAU * o.base_freq_hz;
    let mut best: Option<(Vec<f64>, f64)> = None;
    let starts = (o.evaluations / 5).max(4);
    let mut scale = 0.25;
    for _ in 0..starts {
        let x: Vec<f64> = (0..dim)
            .map(|i| {
                let l = (i % o.harmonics) as f64 + 1.0;
                rng.random_range(-1.0..1.0) * scale * wf * l / (o.harmonics as f64).sqrt()
            })
            .collect();
        let c = f(&x, &mut evals);
        if c.is_finite() {
            if best.as_ref().is_none_or(|b| c < b.1) {
                best = Some((x, c));
            }
        } else {
            scale *= 0.9;
        }
    }
    let Some((x0, _)) = best else {
        return Err(DesignError::Infeasible {
            margin: o.limit_margin * 100.0,
            evaluations: evals,
        });
    };
    let budget = o.evaluations.saturating_sub(evals);
    let x = nelder_mead(&x0, budget, &mut |x| f(x, &mut evals));
    let (cost, condition) = evaluate(o, rig, &x).ok_or(DesignError::Infeasible {
        margin: o.limit_margin * 100.0,
        evaluations: evals,
    })?;
    Ok(Design {
        spec: make_spec(o, &x),
        condition,
        cost,
        evaluations: evals,
    })
}

/// A plain Nelder–Mead simplex minimizer (standard coefficients), infeasible points cost +∞.
fn nelder_mead(x0: &[f64], budget: usize, f: &mut impl FnMut(&[f64]) -> f64) -> Vec<f64> {
    let n = x0.len();
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(n + 1);
    simplex.push((x0.to_vec(), f(x0)));
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] = if x[i].abs() > 1e-9 { x[i] * 1.15 } else { 0.02 };
        let c = f(&x);
        simplex.push((x, c));
    }
    let mut used = n + 1;
    while used + 2 <= budget {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let centroid: Vec<f64> = (0..n)
            .map(|j| simplex[..n].iter().map(|p| p.0[j]).sum::<f64>() / n as f64)
            .collect();
        let worst = simplex[n].clone();
        let along = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|j| centroid[j] + t * (worst.0[j] - centroid[j]))
                .collect()
        };
        let xr = along(-1.0);
        let fr = f(&xr);
        used += 1;
        if fr < simplex[0].1 {
            let xe = along(-2.0);
            let fe = f(&xe);
            used += 1;
            simplex[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < simplex[n - 1].1 {
            simplex[n] = (xr, fr);
        } else {
            let xc = along(0.5);
            let fc = f(&xc);
            used += 1;
            if fc < worst.1 {
                simplex[n] = (xc, fc);
            } else {
                let best = simplex[0].0.clone();
                for p in simplex.iter_mut().skip(1) {
                    p.0 = (0..n).map(|j| best[j] + 0.5 * (p.0[j] - best[j])).collect();
                    p.1 = f(&p.0);
                    used += 1;
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex.swap_remove(0).0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nelder_mead_minimizes_a_quadratic() {
        let x = nelder_mead(&[1.0, -2.0, 0.5], 600, &mut |x| {
            (x[0] - 0.3).powi(2) + 2.0 * (x[1] + 0.1).powi(2) + (x[2] - 1.0).powi(2)
        });
        assert!(
            (x[0] - 0.3).abs() < 1e-3 && (x[1] + 0.1).abs() < 1e-3 && (x[2] - 1.0).abs() < 1e-3,
            "{x:?}"
        );
    }
}
