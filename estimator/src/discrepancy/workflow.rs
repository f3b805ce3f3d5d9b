//! The discrepancy loop: fit the baseline, score every candidate effect, decide, add the named
//! effect, re-identify, repeat; then compare baseline and final model on held-out data.

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::ambiguity::{AmbiguityTest, settle_ambiguity};
use super::decide::{
    HIGH_CONFIDENCE, Verdict, decide, largest_generic_gain, made_structure, rival,
};
use super::diagnostics::angle_periodogram;
use super::evidence::{
    COLLINEAR, CandidateScore, Parameter, block_gains, moving_support, preference_z, score,
};
use super::fit::{
    HeldOut, ModelFit, contains, fit_model, held_out, held_out_floor, model_residuals,
    refit_relinearized,
};
use super::json::null_as_nan;
use super::library::{Candidate, EffectId, G_KNEE, cogging_wavenumbers};
use super::locate::{Diagnostics, locate};
use super::residual_band::{ResidualBand, try_band};
use super::simulate::validate_model;
use crate::identify::latent::{LatentSettings, NR};
use crate::identify::physical::KnownGeometry;
use crate::identify::validate::{ChannelScore, ValidateSettings};
use crate::identify::{IdentifyError, Prepared};
use crate::model::leg::{BETA_NAMES, N_BETA};

/// Version tag of the JSON report.
pub const SCHEMA: &str = "leg-discrepancy/1";

/// Settings of the workflow.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscrepancySettings {
    /// Latent ML settings (the built-in gyro bias is always off: it is a candidate here).
    pub latent: LatentSettings,
    /// Most add-and-re-identify iterations.
    pub max_iterations: usize,
    /// Seed of the bootstrap.
    pub seed: u64,
    /// Validation simulation settings (simulation-space gaps).
    pub validate: ValidateSettings,
    /// Compute the residual diagnostics (locate) for the report.
    pub diagnostics: bool,
    /// Choose the Coulomb width of the model again after each effect added
    /// ([`super::friction`]; `leg discrepancy` with `--coulomb-smoothing auto`), instead of keeping
    /// the data's `coulomb_vs`.
    pub rechoose_coulomb: bool,
    /// With `rechoose_coulomb`: also choose the stick band again
    /// ([`super::friction::STICK_BANDS_RAD_S`]; `--stick-phase`).
    pub stick_phase: bool,
    /// Before ending in "unexplained residual", ask whether the joints merely stick
    /// ([`super::residual_band`]; not with `stick_phase` and `rechoose_coulomb`, whose band is
    /// chosen in the baseline and after every effect already). On by default; no command-line
    /// option switches it off.
    pub stick_band_on_residual: bool,
    /// The rig's masses and lengths: an effect whose model contradicts them
    /// ([`crate::identify::physical::contradiction`]) is not physical. `None`: not checked.
    pub geometry: Option<KnownGeometry>,
}

impl Default for DiscrepancySettings {
    fn default() -> Self {
        Self {
            latent: LatentSettings {
                gyro_bias: false,
                ..LatentSettings::default()
            },
            max_iterations: 4,
            seed: 1,
            validate: ValidateSettings::default(),
            diagnostics: true,
            rechoose_coulomb: false,
            stick_phase: false,
            stick_band_on_residual: true,
            geometry: None,
        }
    }
}

/// One iteration: the candidates scored against the current model and the decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iteration {
    /// 1-based.
    pub index: usize,
    /// Effects in the model being tested.
    pub model: Vec<EffectId>,
    /// ½χ² of the model on the identification data.
    #[serde(deserialize_with = "null_as_nan")]
    pub cost: f64,
    /// Held-out score of the model.
    pub held_out: HeldOut,
    /// Candidates, best ΔBIC first.
    pub candidates: Vec<CandidateScore>,
    /// What the evidence says.
    pub verdict: Verdict,
    /// When the candidates were ambiguous between two effects: each scored given the other
    /// ([`super::ambiguity`]); `verdict` is the outcome.
    #[serde(default)]
    pub ambiguity: Option<AmbiguityTest>,
}

/// An effect of the final model with its fitted parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedEffect {
    /// Effect id.
    pub effect: EffectId,
    /// Physical name.
    pub name: String,
    /// Grid parameter and value.
    #[serde(deserialize_with = "null_as_nan")]
    pub grid: Option<(String, f64)>,
    /// Fitted parameters (final model).
    pub parameters: Vec<Parameter>,
    /// Iteration that added it.
    pub iteration: usize,
    /// Confidence when it was named (scaled down when it left an unexplained residual).
    #[serde(deserialize_with = "null_as_nan")]
    pub confidence: f64,
    /// Its χ² gain when it was named.
    #[serde(deserialize_with = "null_as_nan")]
    pub delta_chi2: f64,
    /// Set when the residual still showed structure after it was added.
    pub partial: Option<String>,
}

/// Before/after gap of one signal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SignalGap {
    /// Σe² with the baseline model.
    #[serde(deserialize_with = "null_as_nan")]
    pub before: f64,
    /// Σe² with the final model.
    #[serde(deserialize_with = "null_as_nan")]
    pub after: f64,
    /// 100 (before − after)/before; for the model-space gaps, whose "after" can fall slightly
    /// below zero in one group (the floor's refit trades χ² between groups), `after` is taken as
    /// ≥ 0, so 100 % means "closed to the floor", and a gap that was no gap before (not above
    /// the floor's penalty for the total, not positive for a group) has no reduction (NaN, null
    /// in JSON).
    #[serde(deserialize_with = "null_as_nan")]
    pub reduction_percent: f64,
}

impl SignalGap {
    fn new(before: f64, after: f64) -> Self {
        Self {
            before,
            after,
            reduction_percent: 100.0 * (before - after) / before.abs().max(f64::MIN_POSITIVE),
        }
    }

    /// A gap closed from `before` to `after`; a gap of at most `penalty` before is no gap.
    fn gap(before: f64, after: f64, penalty: f64) -> Self {
        Self {
            before,
            after,
            // No gap before (a clean session): nothing to reduce, no percentage (null in JSON).
            reduction_percent: if before > penalty.max(0.0) {
                100.0 * (before - after.max(0.0)) / before
            } else {
                f64::NAN
            },
        }
    }
}

/// The gap between model and measurement on the held-out data, baseline vs final model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gaps {
    /// Model space: Σe² of each residual group (gyro, accel_x, accel_y, pivot_torque, knee_torque)
    /// with q1 re-estimated on the held-out data and β, θ fixed.
    pub residual_sse: Vec<(String, SignalGap)>,
    /// Per residual group: held-out χ² in excess of the noise floor, the final model's form
    /// refitted on the held-out data (see [`held_out_floor`]).
    pub residual_gap: Vec<(String, SignalGap)>,
    /// The headline: the total of `residual_gap`; a reduction only when the baseline's total
    /// exceeded [`Gaps::floor_penalty`].
    pub gap: SignalGap,
    /// Parameters refitted for the floor.
    #[serde(default)]
    pub floor_parameters: usize,
    /// k·ln n of the floor's refit: the smallest total that counts as a gap.
    #[serde(default, deserialize_with = "null_as_nan")]
    pub floor_penalty: f64,
    /// Simulation space: windowed open-loop simulation vs Hall, Σe² of q1, q2, q̇1, q̇2.
    pub simulation_sse: Vec<(String, SignalGap)>,
    /// Simulation window [s].
    #[serde(deserialize_with = "null_as_nan")]
    pub window_s: Option<f64>,
}

/// A fact about identifiability, stated with every report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identifiability {
    /// What.
    pub effect: String,
    /// Why it cannot be identified from these data.
    pub note: String,
}

/// Diagnostics before and after.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagnosticsPair {
    /// Of the baseline model.
    pub baseline: Diagnostics,
    /// Of the final model.
    pub r#final: Diagnostics,
}

/// The whole result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscrepancyReport {
    /// [`SCHEMA`].
    pub schema: String,
    /// Identification samples.
    pub samples: usize,
    /// Held-out samples.
    pub validation_samples: usize,
    /// β names.
    pub beta_names: Vec<String>,
    /// Baseline β̂.
    #[serde(deserialize_with = "null_as_nan")]
    pub beta_baseline: Vec<f64>,
    /// Final β̂ and σ.
    #[serde(deserialize_with = "null_as_nan")]
    pub beta_final: Vec<f64>,
    /// σ of the final β̂.
    #[serde(deserialize_with = "null_as_nan")]
    pub beta_final_sigma: Vec<f64>,
    /// The iterations.
    pub iterations: Vec<Iteration>,
    /// Effects of the final model.
    pub effects: Vec<FittedEffect>,
    /// The last verdict (why the loop stopped).
    pub final_verdict: Verdict,
    /// One-paragraph conclusion.
    pub conclusion: String,
    /// Held-out gaps.
    pub gaps: Gaps,
    /// Effects that these data cannot identify.
    pub unidentifiable: Vec<Identifiability>,
    /// Whole samples by which the IMU streams were shifted for an accepted IMU delay (included in
    /// the reported `imu_delay_s`).
    pub imu_shift_samples: i64,
    /// Coulomb width v_s of the final model [rad/s] (0: sign()); it differs from the baseline's only
    /// when the width is chosen again after each added effect.
    #[serde(default, deserialize_with = "null_as_nan")]
    pub coulomb_vs_final_rad_s: f64,
    /// The final model's own pivot width v_s [rad/s] (absent: the pivot shares the knee's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pivot_coulomb_vs_final_rad_s: Option<f64>,
    /// Stick band of the final model [rad/s] (0: none), see
    /// [`super::friction::STICK_BANDS_RAD_S`].
    #[serde(default, deserialize_with = "null_as_nan")]
    pub stick_band_final_rad_s: f64,
    /// The stick band tried before "unexplained residual" ([`super::residual_band`]; absent when
    /// the workflow did not end there or the band was not asked).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_band: Option<ResidualBand>,
    /// Residual diagnostics of the baseline and of the final model (identification data).
    pub diagnostics: Option<DiagnosticsPair>,
    /// Wall-clock time [s].
    #[serde(deserialize_with = "null_as_nan")]
    pub runtime_s: f64,
}

/// Score every candidate not yet in `model`.
pub fn score_candidates(
    p: &Prepared,
    pv: &Prepared,
    s: &DiscrepancySettings,
    model: &ModelFit,
    held: &HeldOut,
    seed: u64,
) -> Result<Vec<CandidateScore>, IdentifyError> {
    let base_res = model_residuals(p, model)?;
    let mut jobs: Vec<Vec<Candidate>> = Vec::new();
    for e in EffectId::NAMED.into_iter().chain(EffectId::GENERIC) {
        if contains(&model.effects, e) {
            continue;
        }
        let settings: Vec<Option<f64>> = match e.info().grid {
            Some(g) if !g.values.is_empty() => g.values.iter().map(|v| Some(*v)).collect(),
            Some(_) => cogging_candidates(p, &base_res),
            None => vec![None],
        };
        jobs.push(
            settings
                .into_iter()
                .map(|setting| Candidate { effect: e, setting })
                .collect(),
        );
    }
    let evaluate =
        |p: &Prepared, pv: &Prepared, with: &ModelFit, profiled: Option<f64>, j: usize| {
            let c = with.effects[with.effects.len() - 1];
            let with_res = model_residuals(p, with)?;
            let with_held = held_out(pv, &s.latent, with)?;
            let with_floor = held_out_floor(pv, &s.latent, with)?;
            let blocks = block_gains(&model.fit.weights, &base_res, &with_res);
            let moving = moving_support(p, &model.fit.weights, &base_res, &with_res);
            let sc = score(
                &c,
                model,
                with,
                &base_res,
                &with_res,
                held,
                &with_held,
                &with_floor,
                profiled,
                moving,
                s.geometry.as_ref(),
                seed.wrapping_add(j as u64),
            );
            Ok::<_, IdentifyError>((sc, blocks))
        };
    type Scored = (CandidateScore, Vec<f64>, ModelFit);
    let scored: Vec<Result<Scored, IdentifyError>> = jobs
        .par_iter()
        .enumerate()
        .map(|(j, grid)| {
            let with = best_on_grid(p, s, model, grid)?;
            let (sc, blocks) = evaluate(p, pv, &with, None, j)?;
            Ok((sc, blocks, with))
        })
        .collect();
    let mut out = Vec::with_capacity(scored.len());
    for r in scored {
        out.push(r?);
    }
    out.sort_by(|a, b| b.0.delta_bic.total_cmp(&a.0.delta_bic));
    if s.rechoose_coulomb {
        // The Coulomb width is a nuisance of the baseline: with the width chosen for the model
        // without the candidate, an effect that changes the friction near rest (an asymmetric
        // level, a breakaway peak) is judged against a transition bent to stand in for it. The
        // leading candidates are therefore scored again with the width re-optimized with them
        // (a profile likelihood, one more parameter counted), so the decision compares each at
        // its own best width.
        let lead: Vec<usize> = (0..out.len())
            .filter(|&i| out[i].0.named && out[i].0.significant)
            .take(PROFILED_NAMED)
            .chain((0..out.len()).find(|&i| !out[i].0.named && out[i].0.significant))
            .collect();
        let profiled: Vec<Result<(usize, Scored), IdentifyError>> = lead
            .par_iter()
            .map(|&i| {
                let (with, vs) = profile_width(p, s, &out[i].2)?;
                let (pw, pvw) = (p.with_coulomb_vs(vs), pv.with_coulomb_vs(vs));
                let (sc, blocks) = evaluate(&pw, &pvw, &with, Some(vs), 100 + i)?;
                Ok((i, (sc, blocks, with)))
            })
            .collect();
        for r in profiled {
            let (i, x) = r?;
            out[i] = x;
        }
        out.sort_by(|a, b| b.0.delta_bic.total_cmp(&a.0.delta_bic));
    }
    // The answer's lead must be firm over its runner-up: the best supported effect after it that
    // is not its alias (decision rule 4).
    let supported: Vec<usize> = (0..out.len())
        .filter(|&i| out[i].0.named && out[i].0.significant)
        .collect();
    let scores: Vec<&CandidateScore> = supported.iter().map(|&i| &out[i].0).collect();
    if let Some(r) = rival(&scores) {
        let (a, b) = (supported[0], supported[r]);
        let z = preference_z(&out[a].0, &out[b].0, &out[a].1, &out[b].1);
        out[a].0.preference_z = Some(z);
    }
    Ok(out.into_iter().map(|(sc, ..)| sc).collect())
}

/// Named candidates (by ΔBIC) whose Coulomb width is profiled, besides the best generic detector.
const PROFILED_NAMED: usize = 3;

/// Re-fit `with` over the Coulomb width around its current one: a search in log v_s with steps of
/// a factor 3, 3^½, 3^¼ (up to six warm-started fits; from sign() a step tries the family's
/// smallest width instead). Returns the best fit and its width.
fn profile_width(
    p: &Prepared,
    s: &DiscrepancySettings,
    with: &ModelFit,
) -> Result<(ModelFit, f64), IdentifyError> {
    let fit_at = |vs: f64| {
        fit_model(
            &p.with_coulomb_vs(vs),
            &s.latent,
            &with.effects,
            with.beta_lin,
            Some(with),
        )
    };
    let mut best = (with.clone(), p.coulomb_vs);
    let smallest = super::friction::COULOMB_WIDTHS_RAD_S
        .iter()
        .copied()
        .find(|w| *w > 0.0)
        .unwrap_or(0.003);
    let mut step = 3f64.ln();
    for _ in 0..3 {
        let x = best.1;
        let trials: Vec<f64> = if x > 0.0 {
            vec![x * (-step).exp(), x * step.exp()]
        } else {
            vec![smallest]
        };
        for vs in trials {
            let f = fit_at(vs)?;
            if f.fit.cost().is_finite() && f.fit.cost() < best.0.fit.cost() {
                best = (f, vs);
            }
        }
        step *= 0.5;
    }
    Ok(best)
}

/// Fit `model` + each candidate of `grid` (one effect at several shape-parameter values) and
/// return the best, after refining the shape parameter by successive halving of the grid step
/// around the best grid value (three rounds). Columns are linearized at the model's own β.
fn best_on_grid(
    p: &Prepared,
    s: &DiscrepancySettings,
    model: &ModelFit,
    grid: &[Candidate],
) -> Result<ModelFit, IdentifyError> {
    let fit_one = |c: Candidate| {
        let mut effects = model.effects.clone();
        effects.push(c);
        fit_model(p, &s.latent, &effects, model.beta_lin, Some(model))
    };
    let mut tried: Vec<(f64, ModelFit)> = Vec::new();
    for c in grid {
        let f = fit_one(*c)?;
        tried.push((c.setting.unwrap_or(f64::NAN), f));
    }
    let best_index = |t: &[(f64, ModelFit)]| {
        (0..t.len())
            .min_by(|a, b| t[*a].1.fit.cost().total_cmp(&t[*b].1.fit.cost()))
            .unwrap_or(0)
    };
    if grid.len() > 1 || grid.first().is_some_and(|c| c.setting.is_some()) {
        let effect = grid[0].effect;
        let mut values: Vec<f64> = grid.iter().filter_map(|c| c.setting).collect();
        values.sort_by(f64::total_cmp);
        let bi = best_index(&tried);
        let x0 = tried[bi].0;
        // Step: the distance to the nearest other grid value (cogging peaks: the scan step).
        let mut step = values
            .iter()
            .filter(|v| (**v - x0).abs() > 1e-12)
            .map(|v| (v - x0).abs())
            .fold(f64::INFINITY, f64::min);
        if effect == EffectId::Cogging || !step.is_finite() {
            step = cogging_step(p);
        }
        let mut x = x0;
        for _ in 0..3 {
            step *= 0.5;
            for cand in [x - step, x + step] {
                if cand > 0.0 {
                    let f = fit_one(Candidate {
                        effect,
                        setting: Some(cand),
                    })?;
                    tried.push((cand, f));
                }
            }
            x = tried[best_index(&tried)].0;
        }
    }
    let bi = best_index(&tried);
    Ok(tried.swap_remove(bi).1)
}

/// The wavenumber step of the cogging scan on `p`.
fn cogging_step(p: &Prepared) -> f64 {
    let span = p.q2_w.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - p.q2_w.iter().copied().fold(f64::INFINITY, f64::min);
    let w = cogging_wavenumbers(span);
    if w.len() > 1 { w[1] - w[0] } else { 0.1 }
}

/// The three strongest wavenumbers of the knee residual's angle-domain periodogram.
fn cogging_candidates(p: &Prepared, res: &[[f64; NR]]) -> Vec<Option<f64>> {
    let q2: Vec<f64> = p.q2_w[1..p.len() - 1].to_vec();
    let r: Vec<f64> = res.iter().map(|r| r[G_KNEE]).collect();
    let span = q2.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - q2.iter().copied().fold(f64::INFINITY, f64::min);
    let ws = cogging_wavenumbers(span);
    let pg = angle_periodogram(&q2, &r, &ws);
    let mut idx: Vec<usize> = (0..pg.power.len()).collect();
    idx.sort_by(|a, b| pg.power[*b].total_cmp(&pg.power[*a]));
    // Local maxima only, so the three are distinct peaks.
    let mut picks: Vec<f64> = Vec::new();
    for i in idx {
        let w = pg.wavenumbers[i];
        if picks.iter().all(|x| (x - w).abs() > 0.5) {
            picks.push(w);
        }
        if picks.len() == 3 {
            break;
        }
    }
    picks.into_iter().map(Some).collect()
}

/// Signals for plots of the baseline against the final model (`leg discrepancy --report`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Traces {
    /// Held-out time [s].
    pub t_val: Vec<f64>,
    /// Held-out Hall q1 [rad].
    pub q1_hall: Vec<f64>,
    /// Held-out Hall q2 [rad].
    pub q2_hall: Vec<f64>,
    /// Windowed open-loop simulation of the baseline: q1, q2 (NaN in failed windows) [rad].
    pub q1_sim_before: Vec<f64>,
    /// Baseline simulated q2.
    pub q2_sim_before: Vec<f64>,
    /// Final model simulated q1.
    pub q1_sim_after: Vec<f64>,
    /// Final model simulated q2.
    pub q2_sim_after: Vec<f64>,
    /// Identification time at the residual samples [s].
    pub t_id: Vec<f64>,
    /// Knee velocity and angle at the residual samples (wide-band optical).
    pub qd2: Vec<f64>,
    /// Knee angle at the residual samples.
    pub q2: Vec<f64>,
    /// Residuals (gyro, a_x, a_y, pivot, knee) of the baseline on the identification data.
    pub residual_before: Vec<[f64; NR]>,
    /// Residuals of the final model.
    pub residual_after: Vec<[f64; NR]>,
}

/// The loop's state before an effect joined the model, to go back to if it does not stay.
struct Before {
    model: ModelFit,
    pd: Prepared,
    pvd: Prepared,
    imu_shift: i64,
    held: HeldOut,
    /// The generic detectors' largest Δχ² in the iteration that added the effect.
    generic_gain: f64,
}

/// An effect that stays physical in the model it joins (step 5), with the data the loop goes on
/// with.
struct Accepted {
    /// The model with the effect, last.
    fitted: ModelFit,
    /// The effect's shape parameter, searched with the Coulomb width.
    grid: Option<(String, f64)>,
    /// Identification data: the Coulomb width chosen again, the IMU streams shifted.
    pd: Prepared,
    /// Held-out data, likewise.
    pvd: Prepared,
    /// Whole samples the IMU streams were shifted by (an IMU delay's).
    shift: i64,
}

/// Step 5 for candidate `best`: join it to `model` on `pd`/`pvd`, search its shape parameter and the
/// Coulomb width with it, and check that it stays physical and a leg of the rig. Ok(Err((why, z)))
/// when it does not (z: |θ|/σ of its main parameter there); the data are then untouched.
fn join_checked(
    pd: &Prepared,
    pvd: &Prepared,
    s: &DiscrepancySettings,
    model: &ModelFit,
    best: &CandidateScore,
) -> Result<Result<Accepted, (String, f64)>, IdentifyError> {
    let effect = best.effect;
    let (mut pd, mut pvd) = (pd.clone(), pvd.clone());
    let mut shift = 0;
    let joined = join_effect(&pd, &pvd, &s.latent, model, best.candidate())?;
    let mut fitted = joined.fitted;
    let mut list = joined.effects;
    if let Some((a, b, d)) = joined.shifted {
        (pd, pvd) = (a, b);
        shift = d;
    }
    let mut grid = best.grid.clone();
    if s.rechoose_coulomb {
        // The width and the new effect's shape parameter trade against each other (a sharper
        // Coulomb transition takes part of a Stribeck peak), so they are searched jointly: every
        // width of the family with every grid value, then the width refined at the best value.
        let last = list.len() - 1;
        if let Some(spec) = effect.info().grid {
            let mut best_fit: Option<(f64, f64)> = None;
            for &w in &super::friction::COULOMB_WIDTHS_RAD_S {
                let pw = pd.with_coulomb_vs(w);
                for &v in spec.values {
                    let mut trial = list.clone();
                    trial[last].setting = Some(v);
                    let f = fit_model(&pw, &s.latent, &trial, fitted.beta(), Some(&fitted))?;
                    let cost = f.fit.cost();
                    if cost.is_finite() && best_fit.is_none_or(|(c, _)| cost < c) {
                        best_fit = Some((cost, v));
                    }
                }
            }
            if let Some((_, v)) = best_fit {
                list[last].setting = Some(v);
                grid = Some((spec.name.to_string(), v));
            }
        }
        let c = super::friction::choose_coulomb_width_with(
            &pd,
            &s.latent,
            &list,
            fitted.beta(),
            &super::friction::COULOMB_WIDTHS_RAD_S,
            super::friction::stick_bands(s.stick_phase),
        )?;
        c.apply(&mut pd);
        c.apply(&mut pvd);
        fitted = refit_relinearized(&pd, &s.latent, &list, &fitted)?;
    }
    // The effect is added only if it stays physical in the model it joins: once its shape
    // parameter and the Coulomb width are searched with it (or β re-linearized), a fit that turns
    // implausible (a Stribeck "excess" below the Coulomb level) was the friction law's shape, not
    // the effect — a structured residual the library does not name. (An IMU delay's θ is only the
    // remainder after the whole-sample shift; its size was checked before.) The rig check applies
    // to every effect, the IMU delay's included: it judges β, not θ.
    let last = list.len() - 1;
    let (z, plausible, note) =
        super::evidence::plausibility(&list[last], fitted.theta(last), &fitted.theta_sigma(last));
    let why_not = if plausible || effect == EffectId::ImuDelay {
        super::evidence::rig_contradiction(model, &fitted, s.geometry.as_ref())
    } else {
        Some(note)
    };
    Ok(match why_not {
        Some(note) => Err((note, z)),
        None => Ok(Accepted {
            fitted,
            grid,
            pd,
            pvd,
            shift,
        }),
    })
}

/// A model with one effect more, fitted as the loop adds it.
struct Joined {
    /// The model.
    fitted: ModelFit,
    /// Its effects: the old model's and the new one, last.
    effects: Vec<Candidate>,
    /// An IMU delay's whole samples: the identification and held-out data with their IMU streams
    /// shifted by them, and the shift (`None`: the data are as they were).
    shifted: Option<(Prepared, Prepared, i64)>,
}

impl Joined {
    /// The identification and held-out data the model was fitted on: the shifted ones, else
    /// `pd`, `pvd`.
    fn data<'a>(&'a self, pd: &'a Prepared, pvd: &'a Prepared) -> (&'a Prepared, &'a Prepared) {
        self.shifted.as_ref().map_or((pd, pvd), |(a, b, _)| (a, b))
    }
}

/// Fit `model`'s effects plus `new` on `pd`, re-linearized at the new β; an IMU delay's whole
/// samples become a shift of the IMU streams of `pd` and `pvd`, its column takes the remainder.
fn join_effect(
    pd: &Prepared,
    pvd: &Prepared,
    latent: &LatentSettings,
    model: &ModelFit,
    new: Candidate,
) -> Result<Joined, IdentifyError> {
    let mut effects = model.effects.clone();
    effects.push(new);
    let first = fit_model(pd, latent, &effects, model.beta_lin, Some(model))?;
    // Re-linearize the β-dependent columns at the new β, so the model is self-consistent.
    let fitted = fit_model(pd, latent, &effects, first.beta(), Some(&first))?;
    if new.effect == EffectId::ImuDelay {
        // The delay column is first order in δ: apply the whole samples of δ̂ as a shift of the
        // IMU streams and let the column take the remainder.
        let d = (fitted.theta(effects.len() - 1)[0] / pd.ts).round() as i64;
        if d != 0 && (d.unsigned_abs() as usize) < pd.len() / 4 {
            let (pd, pvd) = (shift_imu(pd, d), shift_imu(pvd, d));
            let fresh = fit_model(&pd, latent, &effects, fitted.beta(), None)?;
            let fitted = fit_model(&pd, latent, &effects, fresh.beta(), Some(&fresh))?;
            return Ok(Joined {
                fitted,
                effects,
                shifted: Some((pd, pvd, d)),
            });
        }
    }
    Ok(Joined {
        fitted,
        effects,
        shifted: None,
    })
}

/// Run the workflow: identify on `p`, judge on `pv`.
pub fn run(
    p: &Prepared,
    pv: &Prepared,
    s: &DiscrepancySettings,
) -> Result<DiscrepancyReport, IdentifyError> {
    run_with_traces(p, pv, s, false).map(|(r, _)| r)
}

/// [`run`], also returning plot signals when `traces` is set.
pub fn run_with_traces(
    p: &Prepared,
    pv: &Prepared,
    s: &DiscrepancySettings,
    traces: bool,
) -> Result<(DiscrepancyReport, Option<Traces>), IdentifyError> {
    let start = Instant::now();
    let mut latent = s.latent.clone();
    latent.gyro_bias = false;
    let s = &DiscrepancySettings {
        latent,
        ..s.clone()
    };
    let mut baseline = fit_model(p, &s.latent, &[], crate::model::leg::Beta::zeros(), None)?;
    // The baseline has no columns; later β-dependent ones are linearized at its β.
    baseline.beta_lin = baseline.beta();
    let baseline_held = held_out(pv, &s.latent, &baseline)?;
    // The data the loop works on: an accepted IMU delay of whole samples shifts the IMU streams.
    let mut pd = p.clone();
    let mut pvd = pv.clone();
    let mut imu_shift = 0i64;
    let mut model = baseline.clone();
    let mut held = baseline_held.clone();
    let mut iterations = Vec::new();
    let mut effects: Vec<FittedEffect> = Vec::new();
    let mut final_verdict = Verdict::NoSignificantMissingEffect;
    // The loop's state before the last follow-up joined the model.
    let mut before_follow_up: Option<Before> = None;
    'iterations: for index in 1..=s.max_iterations {
        let candidates =
            score_candidates(&pd, &pvd, s, &model, &held, s.seed + 1000 * index as u64)?;
        let decided = decide(&candidates);
        // The ambiguity test's seeds sit between this iteration's (+0…) and the next's (+1000…).
        let ambiguity = settle_ambiguity(
            &decided,
            (s.seed + 1000 * index as u64).wrapping_add(500),
            |y, seed| {
                let new = candidates.iter().find(|c| c.effect == y).map_or(
                    Candidate {
                        effect: y,
                        setting: None,
                    },
                    CandidateScore::candidate,
                );
                let joined = join_effect(&pd, &pvd, &s.latent, &model, new)?;
                let (jp, jpv) = joined.data(&pd, &pvd);
                let held = held_out(jpv, &s.latent, &joined.fitted)?;
                score_candidates(jp, jpv, s, &joined.fitted, &held, seed)
            },
        )?;
        let verdict = ambiguity.as_ref().map_or(decided, AmbiguityTest::verdict);
        iterations.push(Iteration {
            index,
            model: model.effects.iter().map(|c| c.effect).collect(),
            cost: model.fit.cost(),
            held_out: held.clone(),
            candidates: candidates.clone(),
            verdict: verdict.clone(),
            ambiguity,
        });
        final_verdict = verdict.clone();
        if let Some(before) = before_follow_up.take()
            && let Some((detector, now)) =
                made_structure(before.generic_gain, &verdict, &candidates)
        {
            // A missing effect accounts for part of what the generic detectors find; a follow-up
            // after which they find more made structure instead of explaining it.
            let Some(added) = effects.pop() else { break };
            (model, pd, pvd, imu_shift, held) = (
                before.model,
                before.pd,
                before.pvd,
                before.imu_shift,
                before.held,
            );
            final_verdict = Verdict::UnexplainedResidual {
                detector,
                best_named: Some(added.effect),
                note: format!(
                    "{} was supported, but once it was added {} lowered χ² by {now:.1}, against \
                     {:.1} for the generic detectors before: it made structure rather than \
                     explaining it, and was taken out again",
                    added.effect.id(),
                    detector.id(),
                    before.generic_gain,
                ),
            };
            break;
        }
        let Verdict::Effect {
            effect, confidence, ..
        } = verdict
        else {
            break;
        };
        // The effects to try, in order: the answer; then, when the ambiguity test found each of
        // the two needed given the other, the other one, should the answer not stay physical in
        // the model it joins (below) — the evidence for the other did not rest on the answer.
        let mut tries: Vec<(EffectId, f64)> = vec![(effect, confidence)];
        tries.extend(
            iterations
                .last()
                .and_then(|it| it.ambiguity.as_ref())
                .and_then(|t| t.fallback(effect)),
        );
        for (attempt, &(effect, confidence)) in tries.iter().enumerate() {
            let last_try = attempt + 1 == tries.len();
            let Some(best) = candidates.iter().find(|c| c.effect == effect) else {
                break 'iterations;
            };
            let accepted = match join_checked(&pd, &pvd, s, &model, best)? {
                Ok(a) => a,
                // Another effect remains to try.
                Err(_) if !last_try => continue,
                Err((note, z)) => {
                    // An effect that settled an ambiguity was not the only evidence: the other one
                    // was supported too, so the data are left where the ambiguity left them.
                    if let Some(t) = iterations.last().and_then(|it| it.ambiguity.as_ref()) {
                        final_verdict = t.ambiguous.clone();
                        break 'iterations;
                    }
                    // Without a significant generic detector the candidate was the only evidence
                    // of a missing effect, and it turned out to be the friction law's shape, which
                    // is the baseline's, or a model that is no leg of the rig's: nothing is
                    // missing.
                    let Some(detector) = candidates
                        .iter()
                        .filter(|c| !c.named && c.significant)
                        .max_by(|a, b| a.delta_chi2.total_cmp(&b.delta_chi2))
                        .map(|c| c.effect)
                    else {
                        final_verdict = Verdict::NoSignificantMissingEffect;
                        break 'iterations;
                    };
                    final_verdict = Verdict::UnexplainedResidual {
                        detector,
                        best_named: Some(effect),
                        note: format!(
                            "{} was supported, but in the model it would join (its shape parameter \
                             and the Coulomb width refitted with it) it is not physical: {note} \
                             (|θ|/σ = {z:.1})",
                            effect.id()
                        ),
                    };
                    break 'iterations;
                }
            };
            let follow_up = !effects.is_empty();
            let before = Before {
                model: model.clone(),
                pd: std::mem::replace(&mut pd, accepted.pd),
                pvd: std::mem::replace(&mut pvd, accepted.pvd),
                imu_shift,
                held: held.clone(),
                generic_gain: largest_generic_gain(&candidates),
            };
            imu_shift += accepted.shift;
            let (fitted, grid) = (accepted.fitted, accepted.grid);
            effects.push(FittedEffect {
                effect,
                name: effect.info().name.to_string(),
                grid,
                parameters: Vec::new(),
                iteration: index,
                confidence,
                delta_chi2: best.delta_chi2,
                partial: None,
            });
            held = held_out(&pvd, &s.latent, &fitted)?;
            model = fitted;
            // A follow-up is judged once more in the next iteration (decide rule 5).
            before_follow_up = follow_up.then_some(before);
            if attempt > 0 {
                // The other of the pair joined: that is this iteration's answer.
                final_verdict = Verdict::Effect {
                    effect,
                    confidence,
                    high_confidence: confidence >= HIGH_CONFIDENCE,
                    alias: None,
                };
                if let Some(it) = iterations.last_mut() {
                    it.verdict = final_verdict.clone();
                }
            }
            if index == s.max_iterations {
                final_verdict = Verdict::IterationLimit;
            }
            break;
        }
    }
    // Before "unexplained residual": the joints may merely stick (the baseline's own friction force
    // at rest), which no library effect is.
    let mut residual_band = None;
    if s.stick_band_on_residual
        && !(s.stick_phase && s.rechoose_coulomb)
        && pd.stick_band_rad_s <= 0.0
        && matches!(final_verdict, Verdict::UnexplainedResidual { .. })
    {
        let seed = (s.seed + 1000 * (iterations.len() as u64 + 1)).wrapping_add(700);
        let (record, adopted) = try_band(
            &pd,
            &pvd,
            &s.latent,
            s.rechoose_coulomb,
            &model,
            |p, pv, m, h| score_candidates(p, pv, s, m, h, seed),
        )?;
        if let Some(a) = adopted {
            (pd, pvd, model, held) = (a.pd, a.pvd, a.model, a.held);
            final_verdict = Verdict::NoSignificantMissingEffect;
        }
        residual_band = Some(record);
    }
    let band_adopted = residual_band.as_ref().is_some_and(|b| b.adopted);
    // Final parameters of every effect from the final model.
    for (i, fe) in effects.iter_mut().enumerate() {
        let th = model.theta(i);
        let sd = model.theta_sigma(i);
        let c = Candidate {
            effect: fe.effect,
            setting: fe.grid.as_ref().map(|g| g.1),
        };
        let mut th = th.to_vec();
        if fe.effect == EffectId::ImuDelay {
            th[0] += imu_shift as f64 * pd.ts;
        }
        fe.parameters = super::evidence::parameters(&c, &th, &sd);
    }
    // A named effect after which the residual still shows structure explains only part of it: its
    // confidence is scaled by the share of the χ² gain it accounts for.
    // (With a stick band adopted the structure is explained: no effect was partial.)
    let partial_checks = if band_adopted {
        &[][..]
    } else {
        &iterations[..]
    };
    for (i, it) in partial_checks.iter().enumerate().skip(1) {
        if let Verdict::UnexplainedResidual { detector, .. } = &it.verdict
            && let Some(fe) = effects.iter_mut().find(|e| e.iteration == i)
            && let Some(g) = it.candidates.iter().find(|c| c.effect == *detector)
        {
            let share = fe.delta_chi2 / (fe.delta_chi2 + g.delta_chi2.max(0.0));
            fe.confidence *= share;
            fe.partial = Some(format!(
                "after adding it, {} still lowers χ² by {:.1}: it explains {:.0} % of the structure found",
                detector.id(),
                g.delta_chi2,
                100.0 * share
            ));
        }
    }
    let mut unidentifiable = vec![Identifiability {
        effect: "torque_constant_error".into(),
        note: "an error of the torque constant scales the measured knee torque and so every β by \
               the same factor; the motion predicted from the measured torque is unchanged, so no \
               session without a known mass or inertia can reveal it"
            .into(),
    }];
    unidentifiable.extend(absorbed(&iterations, &effects));
    let gaps = gaps(pv, &pvd, s, &baseline, &baseline_held, &model, &held)?;
    let diagnostics = if s.diagnostics {
        Some(DiagnosticsPair {
            baseline: locate(p, &baseline)?,
            r#final: locate(&pd, &model)?,
        })
    } else {
        None
    };
    let conclusion = conclude(&effects, &final_verdict, &gaps, residual_band.as_ref());
    let sigma = model.fit.estimate.sigma;
    let traces = if traces {
        let vb = validate_model(&baseline, pv, &s.validate);
        let vf = validate_model(&model, &pvd, &s.validate);
        let col = |v: &[[f64; 4]], i: usize| v.iter().map(|x| x[i]).collect::<Vec<f64>>();
        let inner = |v: &[f64]| v[1..p.len() - 1].to_vec();
        let mut residual_before = model_residuals(p, &baseline)?;
        let mut residual_after = model_residuals(&pd, &model)?;
        let m = residual_before.len().min(residual_after.len());
        residual_before.truncate(m);
        residual_after.truncate(m);
        let nv = pv.len().min(pvd.len());
        let cut = |mut v: Vec<f64>, n: usize| {
            v.truncate(n);
            v
        };
        Some(Traces {
            t_val: cut(pv.t.clone(), nv),
            q1_hall: cut(pv.q1_hall.clone(), nv),
            q2_hall: cut(pv.q2_hall.clone(), nv),
            q1_sim_before: cut(col(&vb.simulated, 0), nv),
            q2_sim_before: cut(col(&vb.simulated, 1), nv),
            q1_sim_after: cut(col(&vf.simulated, 0), nv),
            q2_sim_after: cut(col(&vf.simulated, 1), nv),
            t_id: cut(inner(&p.t), m),
            qd2: cut(inner(&p.qd2_w), m),
            q2: cut(inner(&p.q2_w), m),
            residual_before,
            residual_after,
        })
    } else {
        None
    };
    let report = DiscrepancyReport {
        schema: SCHEMA.to_string(),
        samples: p.len(),
        validation_samples: pv.len(),
        beta_names: BETA_NAMES.iter().map(|s| s.to_string()).collect(),
        beta_baseline: (0..N_BETA).map(|i| baseline.beta()[i]).collect(),
        beta_final: (0..N_BETA).map(|i| model.beta()[i]).collect(),
        beta_final_sigma: (0..N_BETA).map(|i| sigma[i]).collect(),
        iterations,
        effects,
        final_verdict,
        conclusion,
        gaps,
        diagnostics,
        imu_shift_samples: imu_shift,
        coulomb_vs_final_rad_s: pd.coulomb_vs,
        pivot_coulomb_vs_final_rad_s: pd.pivot_coulomb_vs,
        stick_band_final_rad_s: pd.stick_band_rad_s,
        residual_band,
        unidentifiable,
        runtime_s: start.elapsed().as_secs_f64(),
    };
    Ok((report, traces))
}

/// Effects that were supported on their own in an iteration but became collinear with the model
/// once another effect was added: the added effect absorbed them, and the data cannot tell the two
/// apart (e.g. a spring's preload and a current offset are the same constant torque).
fn absorbed(iterations: &[Iteration], effects: &[FittedEffect]) -> Vec<Identifiability> {
    let mut out: Vec<Identifiability> = Vec::new();
    for (i, it) in iterations.iter().enumerate().skip(1) {
        for c in it
            .candidates
            .iter()
            .filter(|c| c.named && c.collinearity > COLLINEAR)
        {
            let earlier = iterations[..i].iter().find_map(|e| {
                e.candidates
                    .iter()
                    .find(|x| x.effect == c.effect && x.significant)
                    .map(|x| (e.index, x.delta_bic))
            });
            let Some((j, bic)) = earlier else { continue };
            if out.iter().any(|o| o.effect == c.effect.id()) {
                continue;
            }
            let with: Vec<&FittedEffect> =
                effects.iter().filter(|e| e.iteration < it.index).collect();
            let names: Vec<&str> = with.iter().map(|e| e.effect.id()).collect();
            let experiment = with
                .last()
                .map(|e| c.effect.separating_experiment(e.effect))
                .unwrap_or_default();
            out.push(Identifiability {
                effect: c.effect.id().into(),
                note: format!(
                    "supported on its own in iteration {j} (ΔBIC {bic:.0}) but collinear with the \
                     model once {} was added (R² = {:.6}): these data cannot separate them. To \
                     separate: {experiment}",
                    names.join(" + "),
                    c.collinearity
                ),
            });
        }
    }
    out
}

const GROUPS: [&str; NR] = ["gyro", "accel_x", "accel_y", "pivot_torque", "knee_torque"];

fn gaps(
    pv: &Prepared,
    pv_final: &Prepared,
    s: &DiscrepancySettings,
    base: &ModelFit,
    base_held: &HeldOut,
    fin: &ModelFit,
    fin_held: &HeldOut,
) -> Result<Gaps, IdentifyError> {
    // The floor: the final model's form refitted on the held-out part (with its IMU shift). The
    // final model itself is one member of that form, so the floor is at most its own score: a
    // refit that ends above it (with a stick band the band's price depends on the Coulomb level,
    // which the Gauss–Newton steps do not see) has not found the form's best, and the final
    // model's score is the floor instead.
    let mut floor = held_out_floor(pv_final, &s.latent, fin)?;
    if fin_held.chi2() < floor.held.chi2() {
        floor.held = fin_held.clone();
    }
    let gb = base_held.gap(&floor.held);
    let gf = fin_held.gap(&floor.held);
    let vb = validate_model(base, pv, &s.validate);
    let vf = validate_model(fin, pv_final, &s.validate);
    let sim = |name: &str, a: ChannelScore, b: ChannelScore| {
        (name.to_string(), SignalGap::new(a.sse, b.sse))
    };
    Ok(Gaps {
        residual_sse: (0..NR)
            .map(|g| {
                (
                    GROUPS[g].to_string(),
                    SignalGap::new(base_held.group_sse[g], fin_held.group_sse[g]),
                )
            })
            .collect(),
        residual_gap: (0..NR)
            .map(|g| (GROUPS[g].to_string(), SignalGap::gap(gb[g], gf[g], 0.0)))
            .collect(),
        gap: SignalGap::gap(gb.iter().sum(), gf.iter().sum(), floor.penalty()),
        floor_parameters: floor.parameters,
        floor_penalty: floor.penalty(),
        simulation_sse: vec![
            sim("q1", vb.q1, vf.q1),
            sim("q2", vb.q2, vf.q2),
            sim("qd1", vb.qd1, vf.qd1),
            sim("qd2", vb.qd2, vf.qd2),
        ],
        window_s: vb.window_s,
    })
}

fn conclude(
    effects: &[FittedEffect],
    v: &Verdict,
    g: &Gaps,
    band: Option<&ResidualBand>,
) -> String {
    let named: Vec<String> = effects
        .iter()
        .map(|e| format!("{} ({:.0} %)", e.effect.id(), 100.0 * e.confidence))
        .collect();
    let head = if named.is_empty() {
        "No effect added to the model.".to_string()
    } else {
        format!("Added: {}.", named.join(", "))
    };
    let change = if g.gap.reduction_percent.is_finite() {
        format!("{:.1} % less", g.gap.reduction_percent)
    } else {
        "no gap to close".to_string()
    };
    let stick = match band {
        Some(b) if b.adopted => format!(
            " The structured residual the generic detectors found is the friction holding the \
             joints near rest: with a stick band of {} rad/s nothing is left.",
            b.stick_band_rad_s
        ),
        _ => String::new(),
    };
    format!(
        "{head}{stick} Then: {}. Held-out gap (χ² above the final model refitted on the held-out part) {:.4e} → {:.4e} ({change}).",
        v.describe(),
        g.gap.before,
        g.gap.after,
    )
}

/// `p` with its IMU streams advanced by `d` samples (d > 0: the IMU lags, so its sample k + d is
/// paired with the encoder and current sample k), both trimmed to the common samples.
pub fn shift_imu(p: &Prepared, d: i64) -> Prepared {
    let n = p.len();
    let a = d.unsigned_abs() as usize;
    let (imu, other) = if d >= 0 {
        (a..n, 0..n - a)
    } else {
        (0..n - a, a..n)
    };
    let i = |v: &Vec<f64>| v[imu.clone()].to_vec();
    let o = |v: &Vec<f64>| v[other.clone()].to_vec();
    Prepared {
        ts: p.ts,
        g: p.g,
        l_s: p.l_s,
        coulomb_vs: p.coulomb_vs,
        pivot_coulomb_vs: p.pivot_coulomb_vs,
        stick_band_rad_s: p.stick_band_rad_s,
        t: o(&p.t),
        tau2: o(&p.tau2),
        tau2_f: o(&p.tau2_f),
        q2: o(&p.q2),
        qd2: o(&p.qd2),
        qdd2: o(&p.qdd2),
        knee_cutoff: p.knee_cutoff,
        q2_w: o(&p.q2_w),
        qd2_w: o(&p.qd2_w),
        qdd2_w: o(&p.qdd2_w),
        knee_wide_filter: p.knee_wide_filter.clone(),
        narrow_filter: p.narrow_filter.clone(),
        q1_hall: o(&p.q1_hall),
        qd1_hall: o(&p.qd1_hall),
        qdd1_hall: o(&p.qdd1_hall),
        q2_hall: o(&p.q2_hall),
        qd2_hall: o(&p.qd2_hall),
        ax: i(&p.ax),
        ay: i(&p.ay),
        gz: i(&p.gz),
        qd1_imu: i(&p.qd1_imu),
        qdd1_imu: i(&p.qdd1_imu),
        s1_imu: i(&p.s1_imu),
        c1_imu: i(&p.c1_imu),
    }
}

#[cfg(test)]
mod tests {
    use std::sync::OnceLock;

    use serde_json::Value;

    use super::*;
    use crate::config::RigConfig;
    use crate::discrepancy::json::floats_to_null;
    use crate::discrepancy::study::{Case, Hidden, StudySettings, simulate_case};

    /// The workflow's report on short simulated sessions with hidden cogging (a named effect with a
    /// grid parameter, NaN σ of derived parameters, diagnostics), with one more iteration for every
    /// verdict kind the run did not reach and a partially explaining effect.
    fn sample_report() -> DiscrepancyReport {
        static REPORT: OnceLock<DiscrepancyReport> = OnceLock::new();
        REPORT.get_or_init(make_report).clone()
    }

    fn make_report() -> DiscrepancyReport {
        let rig = RigConfig::default();
        let s = StudySettings {
            seconds: 12.0,
            validation_seconds: 6.0,
            first_seed: 0,
            workflow: DiscrepancySettings {
                max_iterations: 2,
                diagnostics: true,
                ..DiscrepancySettings::default()
            },
            choose_coulomb: false,
            stick_phase: false,
        };
        let case = Case {
            hidden: vec![Hidden::Library(EffectId::Cogging)],
        };
        let (p, pv) = simulate_case(&rig, &case, &s, 3).expect("sessions");
        let mut r = run(&p, &pv, &s.workflow).expect("workflow");
        let template = r.iterations[0].clone();
        let verdicts = [
            Verdict::Effect {
                effect: EffectId::Backlash,
                confidence: 0.93,
                high_confidence: true,
                alias: None,
            },
            Verdict::Ambiguous {
                effects: vec![EffectId::AsymmetricCoulomb, EffectId::CurrentOffset],
                posteriors: vec![0.55, 0.45],
                experiment: EffectId::AsymmetricCoulomb
                    .separating_experiment(EffectId::CurrentOffset),
            },
            Verdict::NoSignificantMissingEffect,
            Verdict::UnexplainedResidual {
                detector: EffectId::ResidualVsKneeVelocity,
                best_named: Some(EffectId::StribeckFriction),
                note: "explains 30 %".into(),
            },
            Verdict::UnexplainedResidual {
                detector: EffectId::ResidualVsKneeAngle,
                best_named: None,
                note: "no library effect".into(),
            },
            Verdict::IterationLimit,
        ];
        for v in verdicts {
            let mut it = template.clone();
            it.index = r.iterations.len() + 1;
            it.verdict = v;
            r.iterations.push(it);
        }
        if let Some(e) = r.effects.first_mut() {
            e.partial = Some("explains 80 % of the structure found".into());
        }
        // Not the default, so a field read as its default would show.
        r.imu_shift_samples = -2;
        r.residual_band = Some(ResidualBand {
            stick_band_rad_s: 0.1,
            coulomb_vs_rad_s: 0.03,
            cost_gain: f64::NAN,
            verdict: Some(Verdict::NoSignificantMissingEffect),
            adopted: true,
        });
        r
    }

    #[test]
    fn a_report_reads_back_as_it_was_written() {
        let r = sample_report();
        // What the test needs the run to have produced.
        assert!(matches!(r.iterations[0].verdict, Verdict::Effect { .. }));
        assert!(r.effects.iter().any(|e| e.grid.is_some()));
        assert!(r.diagnostics.is_some());
        let text = serde_json::to_string_pretty(&r).expect("serializes");
        let written: Value = serde_json::from_str(&text).expect("JSON");
        assert!(
            floats_to_null(&mut written.clone()) > 1000,
            "a realistic report"
        );
        let back: DiscrepancyReport = serde_json::from_str(&text).expect("reads back");
        // NaN ≠ NaN, so `back == r` cannot hold: compare what is written again, and the Debug text
        // (which shows every float exactly, and NaN as NaN).
        assert_eq!(serde_json::to_value(&back).expect("serializes"), written);
        assert_eq!(format!("{back:?}"), format!("{r:?}"));
        // The undefined numbers of this run are nulls and come back as NaN.
        assert!(r.effects[0].parameters.iter().any(|p| p.sigma.is_nan()));
        let i = r.effects[0]
            .parameters
            .iter()
            .position(|p| p.sigma.is_nan())
            .expect("a NaN σ");
        assert!(written["effects"][0]["parameters"][i]["sigma"].is_null());
        assert!(back.effects[0].parameters[i].sigma.is_nan());
        assert_eq!(written["schema"], SCHEMA);
    }

    #[test]
    fn every_float_of_a_report_reads_null_as_nan() {
        // A float field without `deserialize_with = "null_as_nan"` fails to read null here.
        let r = sample_report();
        let mut v = serde_json::to_value(&r).expect("serializes");
        let n = floats_to_null(&mut v);
        assert!(n > 1000, "{n} floats");
        let back: DiscrepancyReport = serde_json::from_value(v.clone()).expect("reads nulls");
        assert!(back.runtime_s.is_nan() && back.gaps.gap.before.is_nan());
        assert_eq!(serde_json::to_value(&back).expect("serializes"), v);
    }
}
