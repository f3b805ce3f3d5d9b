//! Identification on the independent families: the IMU-only latent-q1 ML (`ml_latent`, the method
//! `leg identify` recommends) on the clean sessions of the matrix's design, each made 60 s long, with
//! the Coulomb width chosen from the session as `leg identify --coulomb-smoothing auto` does (with
//! `--stick-phase`, the stick band too). The error of every β against the generator's truth, and
//! whether the stated σ covers it.

use std::time::Instant;

use anyhow::{Context, Result};
use leg_estimator::discrepancy::friction::{
    COULOMB_WIDTHS_RAD_S, choose_coulomb_width, stick_bands,
};
use leg_estimator::identify::latent::LatentSettings;
use leg_estimator::identify::pivot_noise::ml_latent_at_chosen_pivot;
use leg_estimator::identify::{Dataset, Estimate, PrepSettings, Prepared};
use leg_estimator::model::leg::{BETA_NAMES, Beta, N_BETA};
use serde::Serialize;

use super::design::{Hidden, Row, Slice, design};
use super::generate::{Generator, leg_of, sparse_rig};

/// Length of every identification session [s].
pub const SECONDS: f64 = 60.0;

/// The friction law chosen: the knee's width, the pivot's own (if any), the stick band [rad/s].
type Law = (f64, Option<f64>, f64);

/// One identification.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdentifyRun {
    /// Index of the row among the design's clean rows.
    pub index: usize,
    /// The row (its length set to [`SECONDS`]).
    pub row: Row,
    /// The chosen Coulomb width [rad/s] (0: sign()).
    pub coulomb_vs_rad_s: f64,
    /// The pivot's own chosen width [rad/s] (absent: the knee's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pivot_coulomb_vs_rad_s: Option<f64>,
    /// The chosen stick band [rad/s] (0: none).
    pub stick_band_rad_s: f64,
    /// The wide-band knee cut-off chosen from the session [Hz] (`identify::knee_cutoff`).
    #[serde(default)]
    pub knee_wide_cutoff_hz: f64,
    /// The generator's β.
    pub beta_true: Vec<f64>,
    /// β̂.
    pub beta: Vec<f64>,
    /// σ(β̂) as stated by the estimator: its robust σ and the friction law's σ in quadrature.
    pub sigma: Vec<f64>,
    /// σ(β̂) from the Fisher matrix alone (what the estimator would state if the model were exact).
    pub sigma_model: Vec<f64>,
    /// The part of σ(β̂) from the choice of friction law (`friction::LawSpread`).
    #[serde(default)]
    pub sigma_law: Vec<f64>,
    /// Wall-clock time of the run, generation included [s].
    pub runtime_s: f64,
    /// Error, if the run failed.
    pub error: Option<String>,
}

impl IdentifyRun {
    /// 100 (β̂ − β)/β.
    pub fn error_percent(&self, j: usize) -> f64 {
        100.0 * (self.beta[j] - self.beta_true[j]) / self.beta_true[j]
    }

    /// |β̂ − β| / σ.
    pub fn z(&self, j: usize) -> f64 {
        (self.beta[j] - self.beta_true[j]).abs() / self.sigma[j]
    }

    /// |β̂ − β| / σ without the friction law's part (the robust σ alone).
    pub fn z_robust(&self, j: usize) -> f64 {
        let law = self.sigma_law.get(j).copied().unwrap_or(0.0);
        let law = if law.is_finite() { law } else { 0.0 };
        (self.beta[j] - self.beta_true[j]).abs()
            / (self.sigma[j].powi(2) - law.powi(2)).max(0.0).sqrt()
    }

    /// |β̂ − β| / σ_model.
    pub fn z_model(&self, j: usize) -> f64 {
        (self.beta[j] - self.beta_true[j]).abs() / self.sigma_model[j]
    }
}

/// The identification part of the matrix's result.
#[derive(Debug, Clone, Serialize)]
pub struct IdentifyReport {
    /// Wall-clock time [s].
    pub wall_time_s: f64,
    /// Parallel jobs.
    pub jobs: usize,
    /// The friction law could take a stick phase (`--stick-phase`).
    pub stick_phase: bool,
    /// Every run.
    pub runs: Vec<IdentifyRun>,
}

/// The clean rows of `slice`'s design, each [`SECONDS`] long.
pub fn rows(slice: Slice) -> Vec<Row> {
    design(slice)
        .into_iter()
        .filter(|r| r.hidden == Hidden::Clean)
        .map(|r| Row {
            seconds: SECONDS,
            ..r
        })
        .collect()
}

fn identify_one(
    generator: &Generator,
    index: usize,
    row: &Row,
    stick_phase: bool,
    dir: &std::path::Path,
) -> IdentifyRun {
    let started = Instant::now();
    let truth = leg_of(row.params);
    let beta_true: Vec<f64> = truth.leg.params().beta().iter().copied().collect();
    let seed = super::FIRST_SEED + 500 + index as u64;
    let result = (|| -> Result<(Law, f64, Estimate)> {
        let rows = generator.session(row, seed, dir)?;
        let ds = Dataset::from_rows(&rows, &sparse_rig(&truth)).context("reading the session")?;
        let prep = PrepSettings {
            coulomb_smoothing_rad_s: 0.0,
            ..PrepSettings::default()
        };
        let mut p = Prepared::new(&ds, &prep)?;
        let latent = LatentSettings::default();
        let choice =
            choose_coulomb_width(&p, &latent, &COULOMB_WIDTHS_RAD_S, stick_bands(stick_phase))?;
        choice.apply(&mut p);
        let law = (p.coulomb_vs, p.pivot_coulomb_vs, p.stick_band_rad_s);
        let e = ml_latent_at_chosen_pivot(&p, &latent)?;
        let e = match choice.beta_sigma() {
            Some(s) => e.with_law_sigma(s),
            None => e,
        };
        Ok((law, p.knee_cutoff.cutoff_hz, e))
    })();
    let nan = || vec![f64::NAN; N_BETA];
    let list = |b: &Beta| b.iter().copied().collect::<Vec<f64>>();
    let (
        (coulomb_vs_rad_s, pivot_coulomb_vs_rad_s, stick_band_rad_s),
        knee_wide_cutoff_hz,
        sigma_law,
        beta,
        sigma,
        sigma_model,
        error,
    ) = match result {
        Ok((v, knee, e)) => (
            v,
            knee,
            e.sigma_law.as_ref().map_or_else(nan, list),
            list(&e.beta),
            list(&e.sigma),
            e.sigma_model.as_ref().map_or_else(nan, list),
            None,
        ),
        Err(e) => (
            (f64::NAN, None, f64::NAN),
            f64::NAN,
            nan(),
            nan(),
            nan(),
            nan(),
            Some(format!("{e:#}")),
        ),
    };
    IdentifyRun {
        index,
        row: *row,
        coulomb_vs_rad_s,
        pivot_coulomb_vs_rad_s,
        stick_band_rad_s,
        knee_wide_cutoff_hz,
        beta_true,
        beta,
        sigma,
        sigma_model,
        sigma_law,
        runtime_s: started.elapsed().as_secs_f64(),
        error,
    }
}

/// Identify on every clean row of `slice` on `jobs` threads (the friction law with a stick phase
/// among its choices if `stick_phase`).
pub fn run_identify(
    slice: Slice,
    jobs: usize,
    stick_phase: bool,
    generator: &Generator,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<IdentifyReport> {
    let start = Instant::now();
    let rows = rows(slice);
    let runs = super::in_parallel(&rows, jobs, progress, |i, r, dir| {
        identify_one(generator, i, r, stick_phase, dir)
    })?;
    Ok(IdentifyReport {
        wall_time_s: start.elapsed().as_secs_f64(),
        jobs,
        stick_phase,
        runs,
    })
}

/// Target |error| per β [%] (β1–β5 0.3 %, β6–β7 2 %; none for the Coulomb levels β8–β9).
pub const TARGET_PERCENT: [Option<f64>; N_BETA] = [
    Some(0.3),
    Some(0.3),
    Some(0.3),
    Some(0.3),
    Some(0.3),
    Some(2.0),
    Some(2.0),
    None,
    None,
];

impl IdentifyReport {
    /// Per β: median and largest |error|, runs within the target, runs with |error| ≤ 3σ (the stated
    /// σ), and for comparison with |error| ≤ 3 × the robust σ alone (without the friction law's
    /// part) and 3σ_model (the Fisher σ).
    pub fn markdown(&self) -> String {
        let ok: Vec<&IdentifyRun> = self.runs.iter().filter(|r| r.error.is_none()).collect();
        let mut s = String::from(
            "| β | median \\|error\\| % | max \\|error\\| % | within target | \\|error\\| ≤ 3σ | \\|error\\| ≤ 3σ_robust | \\|error\\| ≤ 3σ_model |\n|---|---|---|---|---|---|---|\n",
        );
        for j in 0..N_BETA {
            let mut e: Vec<f64> = ok.iter().map(|r| r.error_percent(j).abs()).collect();
            e.sort_by(f64::total_cmp);
            let median = e.get(e.len() / 2).copied().unwrap_or(f64::NAN);
            let max = e.last().copied().unwrap_or(f64::NAN);
            let within = match TARGET_PERCENT[j] {
                Some(t) => format!(
                    "{}/{} (≤ {t} %)",
                    e.iter().filter(|x| **x <= t).count(),
                    e.len()
                ),
                None => "—".into(),
            };
            let covered = ok.iter().filter(|r| r.z(j) <= 3.0).count();
            let covered_robust = ok.iter().filter(|r| r.z_robust(j) <= 3.0).count();
            let covered_model = ok.iter().filter(|r| r.z_model(j) <= 3.0).count();
            let n = ok.len();
            s.push_str(&format!(
                "| β{} {} | {median:.3} | {max:.3} | {within} | {covered}/{n} | {covered_robust}/{n} | {covered_model}/{n} |\n",
                j + 1,
                BETA_NAMES[j],
            ));
        }
        s.push_str(&format!(
            "\n{} sessions of {SECONDS} s ({} failed) on {} jobs in {:.0} s\n",
            self.runs.len(),
            self.runs.len() - ok.len(),
            self.jobs,
            self.wall_time_s
        ));
        let lowered: Vec<f64> = ok
            .iter()
            .map(|r| r.knee_wide_cutoff_hz)
            .filter(|fc| *fc < PrepSettings::default().knee_wide_cutoff_hz)
            .collect();
        s.push_str(&format!(
            "the wide-band knee cut-off was lowered from {:.0} Hz in {} of {} sessions{}\n",
            PrepSettings::default().knee_wide_cutoff_hz,
            lowered.len(),
            ok.len(),
            if lowered.is_empty() {
                String::new()
            } else {
                format!(
                    " (to {})",
                    lowered
                        .iter()
                        .map(|fc| format!("{fc:.0} Hz"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        ));
        if self.stick_phase {
            let banded = ok.iter().filter(|r| r.stick_band_rad_s > 0.0).count();
            s.push_str(&format!(
                "a stick band was chosen in {banded} of {} sessions\n",
                ok.len()
            ));
        }
        s
    }
}
