//! The hidden-effect study: simulated sessions of the default rig with effects switched on that the
//! workflow is not told about, and a tally of what it names.
//!
//! Each case hides zero, one or two effects of the bench's effect catalogue (`[effects]` of the rig
//! file, at the strengths of `configs/rig.toml`'s defaults) or the out-of-library quadratic drag.
//! Run `r` of a case simulates a 30 s identification session (the default multisine, noise seed
//! `first_seed + r`) and a 20 s validation session with other multisine phases, both with the hidden
//! effects, and runs the workflow on them with the effect-free rig: nothing about the hidden effects
//! reaches the workflow except the data.

use std::collections::BTreeMap;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use super::decide::Verdict;
use super::library::EffectId;
use super::workflow::{DiscrepancySettings, run};
use crate::config::{EffectsConfig, RigConfig};
use crate::identify::dataset::simulate_session;
use crate::identify::physical::KnownGeometry;
use crate::identify::study::simulate_validation_session;
use crate::identify::{Dataset, IdentifyError, PrepSettings, Prepared};

/// An effect the bench can hide.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Hidden {
    /// A library effect.
    Library(EffectId),
    /// Quadratic knee drag (outside the library).
    QuadraticDrag,
}

impl Hidden {
    /// Label.
    pub fn label(self) -> String {
        match self {
            Hidden::Library(e) => e.id().to_string(),
            Hidden::QuadraticDrag => "quadratic_drag (out of library)".into(),
        }
    }
}

/// Switch `h` on in `e` (strengths as configured).
pub fn enable(e: &mut EffectsConfig, h: Hidden) {
    match h {
        Hidden::Library(id) => match id {
            EffectId::StribeckFriction => e.stribeck.enabled = true,
            EffectId::AsymmetricCoulomb => e.asymmetric_coulomb.enabled = true,
            EffectId::Cogging => e.cogging.enabled = true,
            EffectId::KneeSpring => e.knee_spring.enabled = true,
            EffectId::RotorInertia => e.rotor_inertia.enabled = true,
            EffectId::Backlash => e.backlash.enabled = true,
            EffectId::ImuDelay => e.imu_delay.enabled = true,
            EffectId::GyroBias => e.gyro_bias.enabled = true,
            EffectId::AccelMisalignment => e.accel_misalignment.enabled = true,
            EffectId::CurrentOffset => e.current_offset.enabled = true,
            _ => {}
        },
        Hidden::QuadraticDrag => e.quadratic_drag.enabled = true,
    }
}

/// One case of the study.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    /// Hidden effects (empty = clean).
    pub hidden: Vec<Hidden>,
}

impl Case {
    /// Label, e.g. `cogging + gyro_bias` or `clean`.
    pub fn label(&self) -> String {
        if self.hidden.is_empty() {
            "clean".into()
        } else {
            self.hidden
                .iter()
                .map(|h| h.label())
                .collect::<Vec<_>>()
                .join(" + ")
        }
    }
}

/// The default case list: clean, every library effect alone, two pairs, the drag.
pub fn default_cases() -> Vec<Case> {
    let mut v = vec![Case { hidden: vec![] }];
    for e in EffectId::NAMED {
        v.push(Case {
            hidden: vec![Hidden::Library(e)],
        });
    }
    v.push(Case {
        hidden: vec![
            Hidden::Library(EffectId::Cogging),
            Hidden::Library(EffectId::GyroBias),
        ],
    });
    v.push(Case {
        hidden: vec![
            Hidden::Library(EffectId::StribeckFriction),
            Hidden::Library(EffectId::CurrentOffset),
        ],
    });
    v.push(Case {
        hidden: vec![Hidden::QuadraticDrag],
    });
    v
}

/// Study settings.
#[derive(Debug, Clone, PartialEq)]
pub struct StudySettings {
    /// Identification session length [s].
    pub seconds: f64,
    /// Validation session length [s].
    pub validation_seconds: f64,
    /// Seed of run 0.
    pub first_seed: u64,
    /// Workflow settings.
    pub workflow: DiscrepancySettings,
    /// Choose the baseline's Coulomb width from each session ([`super::friction`], as `leg
    /// discrepancy` does by default) instead of using the bench's `simulation.coulomb_smoothing_rad_s`.
    pub choose_coulomb: bool,
    /// With `choose_coulomb`: also choose a stick band (`--stick-phase`).
    pub stick_phase: bool,
}

impl Default for StudySettings {
    fn default() -> Self {
        Self {
            seconds: 30.0,
            validation_seconds: 20.0,
            first_seed: 5000,
            workflow: DiscrepancySettings {
                diagnostics: false,
                ..DiscrepancySettings::default()
            },
            choose_coulomb: false,
            stick_phase: false,
        }
    }
}

/// Outcome of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunOutcome {
    /// Case label.
    pub case: String,
    /// Noise seed.
    pub seed: u64,
    /// Effects the workflow added, in order, with their confidence.
    pub named: Vec<(EffectId, f64)>,
    /// First iteration's verdict.
    pub first_verdict: Verdict,
    /// Final verdict.
    pub final_verdict: Verdict,
    /// Largest ΔBIC per candidate in the first iteration (for calibration).
    pub first_delta_bic: Vec<(EffectId, f64)>,
    /// The baseline's held-out gap (χ² above the floor, see `workflow::Gaps`).
    pub gap_before: f64,
    /// Held-out excess-χ² reduction, baseline → final [%].
    pub gap_reduction_percent: f64,
    /// Iterations run.
    pub iterations: usize,
    /// The baseline's Coulomb width v_s [rad/s] (0: sign()).
    pub coulomb_vs_rad_s: f64,
    /// The baseline's own pivot width v_s [rad/s] (absent: the knee's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pivot_coulomb_vs_rad_s: Option<f64>,
    /// The baseline's stick band [rad/s] (0: none).
    pub stick_band_rad_s: f64,
    /// The stick band that joined the model before "unexplained residual"
    /// ([`super::residual_band`]; 0: none).
    #[serde(default)]
    pub residual_band_rad_s: f64,
    /// The wide-band knee cut-off chosen on the identification data [Hz]
    /// (`identify::knee_cutoff`; NaN if the run failed before).
    pub knee_wide_cutoff_hz: f64,
    /// Wall-clock time [s].
    pub runtime_s: f64,
    /// Error, if the workflow failed.
    pub error: Option<String>,
    /// Every supported or contradicted named candidate of every iteration, with its gain where
    /// the joints move.
    pub supported: Vec<SupportedCandidate>,
}

/// A supported or contradicted named candidate of one iteration (see [`RunOutcome::supported`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SupportedCandidate {
    /// Iteration (1-based).
    pub iteration: usize,
    /// The effect.
    pub effect: EffectId,
    /// Its ΔBIC.
    pub delta_bic: f64,
    /// Contradicted where the joints move (not supported, see
    /// [`super::evidence::CandidateScore::contradicted`]).
    pub contradicted: bool,
    /// Its gain where the joints move ([`super::evidence::moving_support`]).
    pub moving: Option<super::evidence::MovingSupport>,
}

/// Rig and preprocessing for the study's sessions.
pub fn prep_for(rig: &RigConfig) -> PrepSettings {
    PrepSettings {
        coulomb_smoothing_rad_s: rig.simulation.coulomb_smoothing_rad_s,
        ..PrepSettings::default()
    }
}

/// Simulate one case (identification, validation) with the hidden effects on.
pub fn simulate_case(
    rig: &RigConfig,
    case: &Case,
    s: &StudySettings,
    seed: u64,
) -> Result<(Prepared, Prepared), IdentifyError> {
    let mut hidden = rig.clone();
    hidden.effects = EffectsConfig::default();
    for h in &case.hidden {
        enable(&mut hidden.effects, *h);
    }
    let prep = prep_for(rig);
    let rows = simulate_session(&hidden, s.seconds, seed, true)?;
    let p = Prepared::new(&Dataset::from_rows(&rows, rig)?, &prep)?;
    let vrows = simulate_validation_session(&hidden, s.validation_seconds, seed + 7_777_777)?;
    let pv = Prepared::new(
        &Dataset::from_rows(&vrows, rig)?,
        &prep.with_knee_cutoff_of(&p),
    )?;
    Ok((p, pv))
}

/// Run one case once.
pub fn run_once(rig: &RigConfig, case: &Case, s: &StudySettings, seed: u64) -> RunOutcome {
    let start = Instant::now();
    match simulate_case(rig, case, s, seed) {
        Ok((p, pv)) => analyse(rig, p, pv, s, &case.label(), seed, start),
        Err(e) => failed(&case.label(), seed, &e, start),
    }
}

/// Run the workflow on one prepared session (identification `p`, held-out `pv`) as the study
/// does: with `s.choose_coulomb` the baseline's Coulomb width is chosen from the session, as `leg
/// discrepancy` does by default. `label` names the case in the outcome; `started` is when the run
/// (including making its data) began.
pub fn analyse(
    rig: &RigConfig,
    mut p: Prepared,
    mut pv: Prepared,
    s: &StudySettings,
    label: &str,
    seed: u64,
    started: Instant,
) -> RunOutcome {
    let mut wf = s.workflow.clone();
    wf.validate.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
    wf.geometry = Some(KnownGeometry::from_params(&rig.leg.params()));
    wf.seed = seed;
    let mut result = Ok(());
    if s.choose_coulomb {
        let mut latent = wf.latent.clone();
        latent.gyro_bias = false;
        let bands = super::friction::stick_bands(s.stick_phase);
        result = super::friction::choose_and_apply(&mut p, &mut pv, &latent, bands).map(|c| {
            wf.rechoose_coulomb = true;
            wf.stick_phase = s.stick_phase;
            wf.validate.coulomb_smoothing_rad_s = super::friction::simulation_width(
                c.coulomb_vs_rad_s,
                wf.validate.coulomb_smoothing_rad_s,
            );
        });
    }
    match result.and_then(|()| run(&p, &pv, &wf)) {
        Ok(rep) => RunOutcome {
            case: label.to_string(),
            seed,
            named: rep
                .effects
                .iter()
                .map(|e| (e.effect, e.confidence))
                .collect(),
            first_verdict: rep
                .iterations
                .first()
                .map(|i| i.verdict.clone())
                .unwrap_or(Verdict::NoSignificantMissingEffect),
            final_verdict: rep.final_verdict.clone(),
            first_delta_bic: rep
                .iterations
                .first()
                .map(|i| {
                    i.candidates
                        .iter()
                        .map(|c| (c.effect, c.delta_bic))
                        .collect()
                })
                .unwrap_or_default(),
            gap_before: rep.gaps.gap.before,
            gap_reduction_percent: rep.gaps.gap.reduction_percent,
            iterations: rep.iterations.len(),
            coulomb_vs_rad_s: p.coulomb_vs,
            pivot_coulomb_vs_rad_s: p.pivot_coulomb_vs,
            stick_band_rad_s: p.stick_band_rad_s,
            residual_band_rad_s: rep
                .residual_band
                .as_ref()
                .filter(|b| b.adopted)
                .map_or(0.0, |b| b.stick_band_rad_s),
            knee_wide_cutoff_hz: p.knee_cutoff.cutoff_hz,
            runtime_s: started.elapsed().as_secs_f64(),
            error: None,
            supported: rep
                .iterations
                .iter()
                .flat_map(|it| {
                    it.candidates
                        .iter()
                        .filter(|c| c.named && (c.significant || c.contradicted))
                        .map(|c| SupportedCandidate {
                            iteration: it.index,
                            effect: c.effect,
                            delta_bic: c.delta_bic,
                            moving: c.moving,
                            contradicted: c.contradicted,
                        })
                })
                .collect(),
        },
        Err(e) => failed(label, seed, &e, started),
    }
}

/// The outcome of a run that failed with `e`.
pub fn failed(label: &str, seed: u64, e: &dyn std::fmt::Display, started: Instant) -> RunOutcome {
    RunOutcome {
        case: label.to_string(),
        seed,
        named: vec![],
        first_verdict: Verdict::NoSignificantMissingEffect,
        final_verdict: Verdict::NoSignificantMissingEffect,
        first_delta_bic: vec![],
        gap_before: f64::NAN,
        gap_reduction_percent: f64::NAN,
        iterations: 0,
        coulomb_vs_rad_s: f64::NAN,
        pivot_coulomb_vs_rad_s: None,
        stick_band_rad_s: f64::NAN,
        residual_band_rad_s: f64::NAN,
        knee_wide_cutoff_hz: f64::NAN,
        runtime_s: started.elapsed().as_secs_f64(),
        error: Some(e.to_string()),
        supported: Vec::new(),
    }
}

/// Summary of one case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseSummary {
    /// Label.
    pub case: String,
    /// Runs.
    pub runs: usize,
    /// Runs whose first named effect is a hidden one (single effects: the top-1 rate); for clean
    /// runs, those that end with "no significant missing effect".
    pub correct: usize,
    /// Runs that named every hidden effect within two iterations (pairs).
    pub all_named_within_two: usize,
    /// Runs that named something with high confidence.
    pub high_confidence_named: usize,
    /// Median held-out gap reduction [%].
    pub median_gap_reduction_percent: f64,
    /// Minimum held-out gap reduction [%].
    pub min_gap_reduction_percent: f64,
    /// First named effect (or verdict kind) → count.
    pub outcomes: BTreeMap<String, usize>,
}

/// The study's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyReport {
    /// Seeds per case.
    pub seeds: usize,
    /// Wall-clock time [s].
    pub wall_time_s: f64,
    /// Per case.
    pub cases: Vec<CaseSummary>,
    /// Every run.
    pub runs: Vec<RunOutcome>,
}

/// What a run's first answer was: the first named effect's id, or the verdict kind.
pub fn first_answer(r: &RunOutcome) -> String {
    if let Some((e, _)) = r.named.first() {
        return e.id().to_string();
    }
    if r.error.is_some() {
        return "error".into();
    }
    match &r.first_verdict {
        Verdict::NoSignificantMissingEffect => "none".into(),
        Verdict::UnexplainedResidual { .. } => "unexplained".into(),
        v => v.describe(),
    }
}

fn summarize(case: &Case, runs: &[RunOutcome]) -> CaseSummary {
    let truth: Vec<EffectId> = case
        .hidden
        .iter()
        .filter_map(|h| match h {
            Hidden::Library(e) => Some(*e),
            Hidden::QuadraticDrag => None,
        })
        .collect();
    let correct = runs
        .iter()
        .filter(|r| {
            if case.hidden.is_empty() {
                r.named.is_empty() && r.final_verdict == Verdict::NoSignificantMissingEffect
            } else {
                r.named.first().is_some_and(|(e, _)| truth.contains(e))
            }
        })
        .count();
    let all_two = runs
        .iter()
        .filter(|r| {
            !truth.is_empty()
                && truth
                    .iter()
                    .all(|t| r.named.iter().take(2).any(|(e, _)| e == t))
        })
        .count();
    let high = runs
        .iter()
        .filter(|r| {
            r.named
                .iter()
                .any(|(_, c)| *c >= super::decide::HIGH_CONFIDENCE)
        })
        .count();
    let mut gains: Vec<f64> = runs
        .iter()
        .map(|r| r.gap_reduction_percent)
        .filter(|g| g.is_finite())
        .collect();
    gains.sort_by(f64::total_cmp);
    let mut outcomes = BTreeMap::new();
    for r in runs {
        *outcomes.entry(first_answer(r)).or_insert(0) += 1;
    }
    CaseSummary {
        case: case.label(),
        runs: runs.len(),
        correct,
        all_named_within_two: all_two,
        high_confidence_named: high,
        median_gap_reduction_percent: gains.get(gains.len() / 2).copied().unwrap_or(f64::NAN),
        min_gap_reduction_percent: gains.first().copied().unwrap_or(f64::NAN),
        outcomes,
    }
}

/// Run `seeds` runs of every case (runs in parallel); `progress` gets the number of runs done.
pub fn run_study(
    rig: &RigConfig,
    cases: &[Case],
    seeds: usize,
    s: &StudySettings,
    progress: &(dyn Fn(usize) + Sync),
) -> StudyReport {
    let start = Instant::now();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let jobs: Vec<(usize, u64)> = (0..cases.len())
        .flat_map(|c| (0..seeds).map(move |r| (c, s.first_seed + r as u64)))
        .collect();
    let runs: Vec<RunOutcome> = jobs
        .par_iter()
        .map(|(c, seed)| {
            let r = run_once(rig, &cases[*c], s, *seed);
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            r
        })
        .collect();
    let summaries = cases
        .iter()
        .map(|c| {
            let label = c.label();
            let rs: Vec<RunOutcome> = runs.iter().filter(|r| r.case == label).cloned().collect();
            summarize(c, &rs)
        })
        .collect();
    StudyReport {
        seeds,
        wall_time_s: start.elapsed().as_secs_f64(),
        cases: summaries,
        runs,
    }
}

impl StudyReport {
    /// Confusion matrix (case → first answer → count) as a Markdown table.
    pub fn markdown(&self) -> String {
        let mut cols: Vec<String> = self
            .cases
            .iter()
            .flat_map(|c| c.outcomes.keys().cloned())
            .collect();
        cols.sort();
        cols.dedup();
        let mut s = String::new();
        s.push_str(&format!(
            "| hidden \\ first answer | {} | correct | gap reduction median (min) % |\n",
            cols.join(" | ")
        ));
        s.push_str(&format!("|---|{}---|---|\n", "---|".repeat(cols.len())));
        for c in &self.cases {
            let cells: Vec<String> = cols
                .iter()
                .map(|k| c.outcomes.get(k).map_or(String::new(), |n| n.to_string()))
                .collect();
            let gap = if c.median_gap_reduction_percent.is_finite() {
                format!(
                    "{:.0} ({:.0})",
                    c.median_gap_reduction_percent, c.min_gap_reduction_percent
                )
            } else {
                "— (no gap)".to_string()
            };
            s.push_str(&format!(
                "| {} | {} | {}/{} | {gap} |\n",
                c.case,
                cells.join(" | "),
                c.correct,
                c.runs,
            ));
        }
        s
    }
}

/// Per candidate, the distribution of its first-iteration ΔBIC over clean runs: the input of the
/// thresholds in [`super::calibration`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationRow {
    /// Candidate.
    pub effect: EffectId,
    /// Runs.
    pub runs: usize,
    /// Median ΔBIC.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
    /// The threshold currently in use.
    pub threshold: f64,
    /// Runs above the threshold.
    pub above: usize,
}

/// Calibration table from the clean runs of a study.
pub fn calibration_table(report: &StudyReport) -> Vec<CalibrationRow> {
    let clean: Vec<&RunOutcome> = report.runs.iter().filter(|r| r.case == "clean").collect();
    EffectId::NAMED
        .into_iter()
        .chain(EffectId::GENERIC)
        .map(|e| {
            let mut v: Vec<f64> = clean
                .iter()
                .filter_map(|r| r.first_delta_bic.iter().find(|(x, _)| *x == e).map(|x| x.1))
                .collect();
            v.sort_by(f64::total_cmp);
            let q = |f: f64| {
                if v.is_empty() {
                    f64::NAN
                } else {
                    v[((v.len() - 1) as f64 * f).round() as usize]
                }
            };
            let thr = super::calibration::threshold(e);
            CalibrationRow {
                effect: e,
                runs: v.len(),
                median: q(0.5),
                p95: q(0.95),
                max: q(1.0),
                threshold: thr,
                above: v.iter().filter(|x| **x > thr).count(),
            }
        })
        .collect()
}

/// The calibration table as Markdown.
pub fn calibration_markdown(rows: &[CalibrationRow]) -> String {
    let mut s = String::from(
        "| candidate | clean runs | median ΔBIC | 95th pct | max | threshold | runs above |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.0} | {} |\n",
            r.effect.id(),
            r.runs,
            r.median,
            r.p95,
            r.max,
            r.threshold,
            r.above
        ));
    }
    s
}
