//! Monte Carlo known-truth study: many simulated sessions of the default rig, every method on each,
//! relative β errors against the bench's true β and validation SSEs on a separate session per run.
//!
//! Run `r` identifies on `simulate_session(rig, seconds, first_seed + r, true)` (the default multisine
//! knee excitation, realistic sensor noise; the seed changes only the noise) and validates on a
//! second simulated session whose multisine has the same frequencies and amplitudes but random phases
//! drawn from the run's seed, so the validation trajectory differs from the identification one.
//! Runs are independent and spread over threads with rayon.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use super::dataset::{Dataset, simulate_session};
use super::error::IdentifyError;
use super::method::Method;
use super::prepare::Prepared;
use super::run::{relative_errors, run_method};
use super::settings::IdentifySettings;
use super::validate::{ValidateSettings, validate};
use crate::bench::Bench;
use crate::config::RigConfig;
use crate::excitation::Multisine;
use crate::interchange::InterchangeRow;
use crate::model::leg::N_BETA;

/// Settings of the study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudySettings {
    /// Number of Monte Carlo runs.
    pub runs: usize,
    /// Length of each identification session [s].
    pub seconds: f64,
    /// Length of each validation session [s].
    pub validation_seconds: f64,
    /// Seed of run 0 (run r uses `first_seed + r`).
    pub first_seed: u64,
    /// Methods to run (default: [`Method::ALL`]).
    pub methods: Vec<Method>,
    /// Estimator settings.
    pub identify: IdentifySettings,
    /// Validation settings.
    pub validate: ValidateSettings,
}

impl StudySettings {
    /// The study of `docs/identification-methods.md` for `rig`: 100 runs of 30 s, 20 s validation sessions,
    /// every method, the estimators' and the validation's Coulomb shape matched to the bench's
    /// tanh(q̇/v_s).
    pub fn for_rig(rig: &RigConfig) -> Self {
        let mut identify = IdentifySettings::default();
        identify.prep.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
        let validate = ValidateSettings {
            coulomb_smoothing_rad_s: rig.simulation.coulomb_smoothing_rad_s,
            ..ValidateSettings::default()
        };
        Self {
            runs: 100,
            seconds: 30.0,
            validation_seconds: 20.0,
            first_seed: 1000,
            methods: Method::ALL.to_vec(),
            identify,
            validate,
        }
    }
}

/// One method on one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodRun {
    /// The method.
    pub method: Method,
    /// (β̂ − β)/|β| per parameter (`None` when the estimator failed).
    pub rel_error: Option<[f64; N_BETA]>,
    /// Reported σ(β̂)/|β| per parameter.
    pub rel_sigma: Option<[f64; N_BETA]>,
    /// Validation Σe² of (q1, q2, q̇1, q̇2) against the Hall benchmark.
    pub sse: Option<[f64; 4]>,
    /// Validation windows that diverged.
    pub failed_windows: usize,
    /// Estimator runtime [s].
    pub runtime_s: f64,
    /// The estimator's error, if it failed.
    pub error: Option<String>,
}

/// One Monte Carlo run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunResult {
    /// Noise seed of the identification session.
    pub seed: u64,
    /// Results per method, in the order of [`StudySettings::methods`].
    pub methods: Vec<MethodRun>,
}

/// Mean and standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Spread {
    /// Sample mean.
    pub mean: f64,
    /// Sample standard deviation (n − 1).
    pub std: f64,
}

impl Spread {
    fn of(x: &[f64]) -> Self {
        let n = x.len();
        if n == 0 {
            return Self {
                mean: f64::NAN,
                std: f64::NAN,
            };
        }
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        Self {
            mean,
            std: var.sqrt(),
        }
    }
}

fn median(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Summary of one method over all runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodSummary {
    /// The method.
    pub method: Method,
    /// Runs where the estimator returned an estimate.
    pub ok: usize,
    /// Runs where it failed.
    pub failed: usize,
    /// Bias (mean) and spread (std) of the relative error of β1…β9.
    pub rel_error: [Spread; N_BETA],
    /// Mean reported σ(β̂)/|β| of β1…β9 (compare with the observed spread).
    pub mean_rel_sigma: [f64; N_BETA],
    /// Mean validation Σe² of (q1, q2, q̇1, q̇2).
    pub sse_mean: [f64; 4],
    /// Median validation Σe² of (q1, q2, q̇1, q̇2).
    pub sse_median: [f64; 4],
    /// Total validation windows that diverged.
    pub failed_windows: usize,
    /// Median estimator runtime [s].
    pub median_runtime_s: f64,
}

/// The study's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyReport {
    /// Runs performed.
    pub runs: usize,
    /// Identification session length [s].
    pub seconds: f64,
    /// Validation session length [s].
    pub validation_seconds: f64,
    /// Validation window W [s] (`None` = one open-loop run).
    pub window_s: Option<f64>,
    /// Worker threads used.
    pub threads: usize,
    /// Wall-clock time of the whole study [s].
    pub wall_time_s: f64,
    /// Per-method summaries.
    pub summaries: Vec<MethodSummary>,
    /// Every run.
    pub results: Vec<RunResult>,
}

/// The validation session of a run: the default knee multisine with phases drawn from `seed`.
pub fn simulate_validation_session(
    rig: &RigConfig,
    seconds: f64,
    seed: u64,
) -> Result<Vec<InterchangeRow>, IdentifyError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x005e_ed0f_ba1d);
    let mut excitation = Multisine::default_knee_torque();
    for c in &mut excitation.components {
        c.phase_rad = rng.random_range(0.0..std::f64::consts::TAU);
    }
    let mut bench = Bench::with_noise(rig, seed, true);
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

/// One run: identify with every method, validate each estimate.
pub fn run_one(rig: &RigConfig, s: &StudySettings, run: usize) -> Result<RunResult, IdentifyError> {
    let seed = s.first_seed + run as u64;
    let truth = rig.leg.params().beta();
    let rows = simulate_session(rig, s.seconds, seed, true)?;
    let p = Prepared::new(&Dataset::from_rows(&rows, rig)?, &s.identify.prep)?;
    let vrows = simulate_validation_session(rig, s.validation_seconds, seed + 7_777_777)?;
    let pv = Prepared::new(
        &Dataset::from_rows(&vrows, rig)?,
        &s.identify.prep.with_knee_cutoff_of(&p),
    )?;
    let methods = s
        .methods
        .iter()
        .map(|&m| match run_method(m, &p, &s.identify) {
            Ok(e) => {
                let v = validate(&e.beta, &pv, &s.validate);
                let ok = v.windows > v.failed_windows;
                MethodRun {
                    method: m,
                    rel_error: Some(relative_errors(&e.beta, &truth)),
                    rel_sigma: Some(std::array::from_fn(|i| e.sigma[i] / truth[i].abs())),
                    sse: ok.then_some([v.q1.sse, v.q2.sse, v.qd1.sse, v.qd2.sse]),
                    failed_windows: v.failed_windows,
                    runtime_s: e.runtime_s,
                    error: None,
                }
            }
            Err(err) => MethodRun {
                method: m,
                rel_error: None,
                rel_sigma: None,
                sse: None,
                failed_windows: 0,
                runtime_s: f64::NAN,
                error: Some(err.to_string()),
            },
        })
        .collect();
    Ok(RunResult { seed, methods })
}

/// Run the study; `progress(done, total)` is called after each finished run (from worker threads).
pub fn run_study(
    rig: &RigConfig,
    s: &StudySettings,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<StudyReport, IdentifyError> {
    let start = Instant::now();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: Result<Vec<RunResult>, IdentifyError> = (0..s.runs)
        .into_par_iter()
        .map(|r| {
            let out = run_one(rig, s, r);
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(d, s.runs);
            out
        })
        .collect();
    let results = results?;
    let summaries = s
        .methods
        .iter()
        .enumerate()
        .map(|(j, &m)| summarize(m, results.iter().map(|r| &r.methods[j])))
        .collect();
    Ok(StudyReport {
        runs: s.runs,
        seconds: s.seconds,
        validation_seconds: s.validation_seconds,
        window_s: s
            .validate
            .window_s
            .is_finite()
            .then_some(s.validate.window_s),
        threads: rayon::current_num_threads(),
        wall_time_s: start.elapsed().as_secs_f64(),
        summaries,
        results,
    })
}

fn summarize<'a>(method: Method, runs: impl Iterator<Item = &'a MethodRun>) -> MethodSummary {
    let runs: Vec<&MethodRun> = runs.collect();
    let ok: Vec<&&MethodRun> = runs.iter().filter(|r| r.rel_error.is_some()).collect();
    let rel_error = std::array::from_fn(|i| {
        Spread::of(
            &ok.iter()
                .filter_map(|r| r.rel_error.map(|e| e[i]))
                .collect::<Vec<_>>(),
        )
    });
    let mean_rel_sigma = std::array::from_fn(|i| {
        Spread::of(
            &ok.iter()
                .filter_map(|r| r.rel_sigma.map(|e| e[i]))
                .collect::<Vec<_>>(),
        )
        .mean
    });
    let sse: Vec<[f64; 4]> = ok.iter().filter_map(|r| r.sse).collect();
    let col = |c: usize| sse.iter().map(|v| v[c]).collect::<Vec<_>>();
    let runtimes: Vec<f64> = ok.iter().map(|r| r.runtime_s).collect();
    MethodSummary {
        method,
        ok: ok.len(),
        failed: runs.len() - ok.len(),
        rel_error,
        mean_rel_sigma,
        sse_mean: std::array::from_fn(|c| Spread::of(&col(c)).mean),
        sse_median: std::array::from_fn(|c| median(&col(c))),
        failed_windows: ok.iter().map(|r| r.failed_windows).sum(),
        median_runtime_s: median(&runtimes),
    }
}

impl StudyReport {
    /// The report as markdown tables: β bias ± spread, reported σ, validation SSEs.
    pub fn markdown(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let beta_head = (1..=N_BETA).map(|i| format!("β{i}")).collect::<Vec<_>>();
        let _ = writeln!(
            o,
            "Relative β error (β̂ − β)/β over {} runs, mean ± std [%]:\n",
            self.runs
        );
        let _ = writeln!(o, "| method | ok | {} |", beta_head.join(" | "));
        let _ = writeln!(o, "|---|---|{}", "---|".repeat(N_BETA));
        for s in &self.summaries {
            let cells: Vec<String> = s
                .rel_error
                .iter()
                .map(|e| format!("{:+.3} ± {:.3}", 100.0 * e.mean, 100.0 * e.std))
                .collect();
            let _ = writeln!(
                o,
                "| {} | {}/{} | {} |",
                s.method.label(),
                s.ok,
                s.ok + s.failed,
                cells.join(" | ")
            );
        }
        let _ = writeln!(o, "\nMean reported σ(β̂)/β [%]:\n");
        let _ = writeln!(o, "| method | {} |", beta_head.join(" | "));
        let _ = writeln!(o, "|---|{}", "---|".repeat(N_BETA));
        for s in &self.summaries {
            let cells: Vec<String> = s
                .mean_rel_sigma
                .iter()
                .map(|e| format!("{:.3}", 100.0 * e))
                .collect();
            let _ = writeln!(o, "| {} | {} |", s.method.label(), cells.join(" | "));
        }
        let w = self
            .window_s
            .map_or("one open-loop run".to_string(), |w| format!("W = {w} s"));
        let _ = writeln!(
            o,
            "\nValidation Σe² against the Hall benchmark ({} s sessions, {w}), mean / median:\n",
            self.validation_seconds
        );
        let _ = writeln!(
            o,
            "| method | Σe²(q1) | Σe²(q2) | Σe²(q̇1) | Σe²(q̇2) | failed windows | median runtime [s] |"
        );
        let _ = writeln!(o, "|---|---|---|---|---|---|---|");
        for s in &self.summaries {
            let c = |i: usize| format!("{:.4} / {:.4}", s.sse_mean[i], s.sse_median[i]);
            let _ = writeln!(
                o,
                "| {} | {} | {} | {} | {} | {} | {:.3} |",
                s.method.label(),
                c(0),
                c(1),
                c(2),
                c(3),
                s.failed_windows,
                s.median_runtime_s
            );
        }
        o
    }
}
