//! Reproduction of the thesis's Table 3.3: Monte Carlo identification of the 3-link walker of
//! section 3.4 (parameters (3.80), T_s = 0.01 s, T = 0.68 s) under the four noise cases of Table 3.2,
//! for the MLE, WLS-FCD, HEKF and RLS.
//!
//! What is measured and what is estimated (section 3.4): the absolute stance-leg angle q1ᵃ is measured
//! with white Gaussian noise of known variance σ²_q1 (the thesis skips the distance-meter conversion
//! and measures q1ᵃ directly, (3.78)–(3.79)); the relative angles q2ʳ, q3ʳ are noise-free; both motor
//! torques are measured with noise of variance σ²_u = 0.1. The unknowns are β1…β8 of (3.81).
//!
//! Score: every estimate β̂ is simulated open loop from the true initial state with the true torque
//! sequence over the experiment (RK4, 10 sub-steps per period), and the summed squared simulation
//! error Σ_k Σ_j (q̂_j(t_k) − q_j(t_k))² over the N = 69 samples t_k = 0, 0.01, …, 0.68 s and the
//! three angles is recorded. A run *fails* for a method when the estimator fails (singular normal
//! equations, diverging filter) or the simulation of its β̂ does (D not positive definite,
//! non-finite or exploding state). The thesis does not spell its error out; this is the reading
//! documented in `docs/identification-methods.md`.
//!
//! * [`experiment`] — the excitation, the true trajectory, the simulation error;
//! * [`estimators`] — the four estimators.

pub mod estimators;
pub mod experiment;

use std::time::Instant;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::Serialize;

use crate::identify::IdentifyError;
use crate::model::walker::{N_WALKER_BETA, WalkerBeta};
use estimators::{Measurements, WalkerEstimate, WalkerEstimatorSettings};
use experiment::Experiment;

/// One noise case of Table 3.2 with its WLS-FCD settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Case {
    /// Name ("Case 1" …).
    pub name: &'static str,
    /// Variance of the absolute-angle noise σ²_q1 [rad²].
    pub sigma2_q1: f64,
    /// Variance of each motor-torque noise σ²_u [N²·m²].
    pub sigma2_u: f64,
    /// Half-power frequency of the 5th-order Butterworth, normalized to Nyquist.
    pub half_power: f64,
    /// Central-difference half-width n_cd.
    pub n_cd: usize,
}

/// The four cases of Table 3.2.
pub const CASES: [Case; 4] = [
    Case {
        name: "Case 1",
        sigma2_q1: 1e-10,
        sigma2_u: 0.1,
        half_power: 1.0,
        n_cd: 2,
    },
    Case {
        name: "Case 2",
        sigma2_q1: 1e-8,
        sigma2_u: 0.1,
        half_power: 0.5,
        n_cd: 3,
    },
    Case {
        name: "Case 3",
        sigma2_q1: 1e-6,
        sigma2_u: 0.1,
        half_power: 0.25,
        n_cd: 5,
    },
    Case {
        name: "Case 4",
        sigma2_q1: 1e-4,
        sigma2_u: 0.1,
        half_power: 0.1,
        n_cd: 7,
    },
];

/// The methods of Table 3.3, in its order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum WalkerMethod {
    /// Maximum likelihood (3.3).
    Mle,
    /// WLS with filtered central differences.
    WlsFcd,
    /// Hybrid EKF with augmented state.
    Hekf,
    /// Recursive least squares.
    Rls,
}

impl WalkerMethod {
    /// All methods in Table 3.3's order.
    pub const ALL: [WalkerMethod; 4] = [
        WalkerMethod::Mle,
        WalkerMethod::WlsFcd,
        WalkerMethod::Hekf,
        WalkerMethod::Rls,
    ];

    /// Table label.
    pub fn label(self) -> &'static str {
        match self {
            WalkerMethod::Mle => "MLE",
            WalkerMethod::WlsFcd => "WLS-FCD",
            WalkerMethod::Hekf => "HEKF",
            WalkerMethod::Rls => "RLS",
        }
    }

    /// Run the estimator.
    pub fn estimate(
        self,
        m: &Measurements,
        s: &WalkerEstimatorSettings,
    ) -> Result<WalkerEstimate, IdentifyError> {
        match self {
            WalkerMethod::Mle => estimators::mle(m, s),
            WalkerMethod::WlsFcd => estimators::wls_fcd(m, s),
            WalkerMethod::Hekf => estimators::hekf(m, s),
            WalkerMethod::Rls => estimators::rls(m, s),
        }
    }
}

/// Table 3.3 as printed in the thesis: (mean, variance, failed simulations) per method (in
/// [`WalkerMethod::ALL`] order) and case, out of 1000 runs per case.
pub const THESIS_TABLE33: [[(f64, f64, usize); 4]; 4] = [
    [
        (1.242, 0.009, 0),
        (1.231, 0.010, 0),
        (1.195, 0.011, 0),
        (1.149, 2.567, 2),
    ],
    [
        (1.753, 0.016, 0),
        (1.884, 0.055, 0),
        (2.480, 5.023, 0),
        (6e4, 1.9e12, 132),
    ],
    [
        (6.804, 455.9, 25),
        (214.1, 1e7, 228),
        (1e3, 2e8, 246),
        (196.1, 2.98e6, 160),
    ],
    [
        (1.245, 0.009, 0),
        (0.5952, 0.0279, 0),
        (0.5136, 0.1169, 0),
        (7.1788, 173.1557, 4),
    ],
];

/// Settings of the study.
#[derive(Debug, Clone, PartialEq)]
pub struct Table33Settings {
    /// Monte Carlo runs per case.
    pub runs: usize,
    /// Sampling period T_s [s].
    pub ts: f64,
    /// Samples per experiment (69: t = 0 … 0.68 s).
    pub samples: usize,
    /// Seed of the first run (case c, run r uses `first_seed + 1_000_000 c + r`).
    pub first_seed: u64,
    /// Estimator settings other than the per-case filter and n_cd.
    pub estimators: WalkerEstimatorSettings,
    /// Cases to run.
    pub cases: Vec<Case>,
}

impl Default for Table33Settings {
    fn default() -> Self {
        Self {
            runs: 200,
            ts: 0.01,
            samples: 69,
            first_seed: 33,
            estimators: WalkerEstimatorSettings::default(),
            cases: CASES.to_vec(),
        }
    }
}

/// Statistics of one method in one case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodStats {
    /// The method.
    pub method: WalkerMethod,
    /// Runs that failed (estimator or simulation).
    pub failed: usize,
    /// Sample mean of the summed squared simulation error over the successful runs [rad²].
    pub mean: f64,
    /// Sample variance of it [rad⁴].
    pub variance: f64,
    /// Median of it [rad²].
    pub median: f64,
    /// Mean relative error (β̂ − β)/β of β1…β8 over the successful runs.
    pub mean_rel_error: [f64; N_WALKER_BETA],
    /// Median |relative error| of β1…β8.
    pub median_abs_rel_error: [f64; N_WALKER_BETA],
    /// Median estimator runtime [s].
    pub median_runtime_s: f64,
}

/// Result of one case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseResult {
    /// The case.
    pub case: Case,
    /// Runs.
    pub runs: usize,
    /// Per method, in [`WalkerMethod::ALL`] order.
    pub methods: Vec<MethodStats>,
    /// Summed squared simulation error of the true β (the integration floor) [rad²].
    pub true_beta_sse: f64,
}

/// The whole study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table33Report {
    /// Per case.
    pub cases: Vec<CaseResult>,
    /// Worker threads.
    pub threads: usize,
    /// Wall-clock time [s].
    pub wall_time_s: f64,
}

/// One run's measurements: the true trajectory with noise of `case` drawn from `seed`.
pub fn measure(exp: &Experiment, case: &Case, seed: u64) -> Measurements {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (sq, su) = (
        case.sigma2_q1.max(0.0).sqrt(),
        case.sigma2_u.max(0.0).sqrt(),
    );
    let mut n = move || -> f64 { StandardNormal.sample(&mut rng) };
    let mut m = Measurements {
        ts: exp.ts,
        q1: Vec::with_capacity(exp.len()),
        q2: Vec::with_capacity(exp.len()),
        q3: Vec::with_capacity(exp.len()),
        u: Vec::with_capacity(exp.len()),
        sigma2_q1: case.sigma2_q1,
        sigma2_u: case.sigma2_u,
    };
    for (q, u) in exp.q.iter().zip(&exp.u) {
        m.q1.push(q[0] + sq * n());
        m.q2.push(q[1]);
        m.q3.push(q[2]);
        m.u.push([u[0] + su * n(), u[1] + su * n()]);
    }
    m
}

/// Outcome of one method on one run: (SSE, relative β errors, runtime), or `None` on failure.
type Outcome = Option<(f64, [f64; N_WALKER_BETA], f64)>;

fn run_once(
    exp: &Experiment,
    case: &Case,
    s: &WalkerEstimatorSettings,
    seed: u64,
    methods: &[WalkerMethod],
) -> Vec<Outcome> {
    let m = measure(exp, case, seed);
    methods
        .iter()
        .map(|meth| {
            let start = Instant::now();
            let est = meth.estimate(&m, s).ok()?;
            let rt = start.elapsed().as_secs_f64();
            let sse = exp.simulation_sse(&est.beta)?;
            Some((sse, rel_errors(&est.beta, &exp.beta), rt))
        })
        .collect()
}

fn rel_errors(b: &WalkerBeta, truth: &WalkerBeta) -> [f64; N_WALKER_BETA] {
    std::array::from_fn(|i| (b[i] - truth[i]) / truth[i].abs())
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

/// Run `runs` Monte Carlo runs of `case` (in parallel) with every method.
pub fn run_case(
    exp: &Experiment,
    case: &Case,
    case_index: usize,
    s: &Table33Settings,
) -> CaseResult {
    let mut est = s.estimators.clone();
    est.half_power = case.half_power;
    est.n_cd = case.n_cd;
    let methods = WalkerMethod::ALL;
    let outcomes: Vec<Vec<Outcome>> = (0..s.runs)
        .into_par_iter()
        .map(|r| {
            let seed = s.first_seed + 1_000_000 * case_index as u64 + r as u64;
            run_once(exp, case, &est, seed, &methods)
        })
        .collect();
    let stats = methods
        .iter()
        .enumerate()
        .map(|(j, &method)| {
            let ok: Vec<&(f64, [f64; N_WALKER_BETA], f64)> =
                outcomes.iter().filter_map(|o| o[j].as_ref()).collect();
            let sse: Vec<f64> = ok.iter().map(|o| o.0).collect();
            let n = sse.len();
            let mean = if n > 0 {
                sse.iter().sum::<f64>() / n as f64
            } else {
                f64::NAN
            };
            let variance = if n > 1 {
                sse.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64
            } else {
                f64::NAN
            };
            MethodStats {
                method,
                failed: s.runs - n,
                mean,
                variance,
                median: median(&sse),
                mean_rel_error: std::array::from_fn(|i| {
                    ok.iter().map(|o| o.1[i]).sum::<f64>() / n.max(1) as f64
                }),
                median_abs_rel_error: std::array::from_fn(|i| {
                    median(&ok.iter().map(|o| o.1[i].abs()).collect::<Vec<_>>())
                }),
                median_runtime_s: median(&ok.iter().map(|o| o.2).collect::<Vec<_>>()),
            }
        })
        .collect();
    CaseResult {
        case: *case,
        runs: s.runs,
        methods: stats,
        true_beta_sse: exp.simulation_sse(&exp.beta).unwrap_or(f64::NAN),
    }
}

/// Run every case of `s`.
pub fn run_table33(s: &Table33Settings) -> Result<Table33Report, IdentifyError> {
    if s.samples < 20 || !(s.ts > 0.0) {
        return Err(IdentifyError::Settings(format!(
            "walker study: need ≥ 20 samples and T_s > 0, got {} and {}",
            s.samples, s.ts
        )));
    }
    let start = Instant::now();
    let exp = Experiment::thesis(s.ts, s.samples);
    let cases = s
        .cases
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let idx = CASES.iter().position(|k| k == c).unwrap_or(i);
            run_case(&exp, c, idx, s)
        })
        .collect();
    Ok(Table33Report {
        cases,
        threads: rayon::current_num_threads(),
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}

/// Formats one table cell from our statistics and the thesis's (mean, variance, failures).
type CellFormat<'a> = dyn Fn(&MethodStats, (f64, f64, usize)) -> String + 'a;

fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        "—".into()
    } else if x != 0.0 && (x.abs() >= 1e4 || x.abs() < 1e-3) {
        format!("{x:.2e}")
    } else {
        format!("{x:.4}")
    }
}

impl Table33Report {
    /// Markdown: per method, mean / variance / failures per case, ours next to the thesis's.
    pub fn markdown(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let runs = self.cases.first().map_or(0, |c| c.runs);
        let _ = writeln!(
            o,
            "Summed squared simulation error Σe² [rad²], {runs} runs per case here vs 1000 in the thesis; \
             each cell: ours (thesis).\n"
        );
        let names: Vec<&str> = self.cases.iter().map(|c| c.case.name).collect();
        let _ = writeln!(o, "| method | statistic | {} |", names.join(" | "));
        let _ = writeln!(o, "|---|---|{}", "---|".repeat(names.len()));
        for (j, m) in WalkerMethod::ALL.iter().enumerate() {
            let cell = |f: &CellFormat<'_>| {
                self.cases
                    .iter()
                    .map(|c| {
                        let ci = CASES.iter().position(|k| *k == c.case);
                        let th = ci.map_or((f64::NAN, f64::NAN, 0), |i| THESIS_TABLE33[j][i]);
                        f(&c.methods[j], th)
                    })
                    .collect::<Vec<_>>()
                    .join(" | ")
            };
            let _ = writeln!(
                o,
                "| {} | mean | {} |",
                m.label(),
                cell(&|s, t| format!("{} ({})", fmt_num(s.mean), fmt_num(t.0)))
            );
            let _ = writeln!(
                o,
                "| | variance | {} |",
                cell(&|s, t| format!("{} ({})", fmt_num(s.variance), fmt_num(t.1)))
            );
            let _ = writeln!(o, "| | median | {} |", cell(&|s, _| fmt_num(s.median)));
            let _ = writeln!(
                o,
                "| | failed | {} |",
                cell(&|s, t| format!("{}/{} ({}/1000)", s.failed, runs, t.2))
            );
        }
        let _ = writeln!(o, "\nMedian |relative error| of β1…β8 [%]:\n");
        let _ = writeln!(
            o,
            "| case | method | {} |",
            (1..=N_WALKER_BETA)
                .map(|i| format!("β{i}"))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(o, "|---|---|{}", "---|".repeat(N_WALKER_BETA));
        for c in &self.cases {
            for s in &c.methods {
                let _ = writeln!(
                    o,
                    "| {} | {} | {} |",
                    c.case.name,
                    s.method.label(),
                    s.median_abs_rel_error
                        .iter()
                        .map(|e| format!("{:.2}", 100.0 * e))
                        .collect::<Vec<_>>()
                        .join(" | ")
                );
            }
        }
        let _ = writeln!(
            o,
            "\nΣe² of the true β (integration floor): {}; median runtimes per run [ms]: {}",
            fmt_num(self.cases.first().map_or(f64::NAN, |c| c.true_beta_sse)),
            WalkerMethod::ALL
                .iter()
                .enumerate()
                .map(|(j, m)| {
                    let t = median(
                        &self
                            .cases
                            .iter()
                            .map(|c| c.methods[j].median_runtime_s)
                            .collect::<Vec<_>>(),
                    );
                    format!("{} {:.2}", m.label(), 1e3 * t)
                })
                .collect::<Vec<_>>()
                .join(", ")
        );
        o
    }
}
