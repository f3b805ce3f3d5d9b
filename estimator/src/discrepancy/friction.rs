//! The baseline's Coulomb friction law, chosen from the session instead of taken from a setting.
//!
//! The thesis model writes Coulomb friction as F_c·sign(q̇); the simulated bench (and any model that
//! must be differentiable at rest) uses F_c·tanh(q̇/v_s). How sharp a real joint's transition is
//! depends on its bearings, seals, lubrication and the current loop's dither, and nothing in the rig
//! states it — `simulation.coulomb_smoothing_rad_s` is a setting of the simulated bench, not a fact
//! about a leg. The width is therefore part of the baseline, chosen by evidence: the textbook model
//! is fitted (latent-q1 ML) once per width of a small fixed family spanning sign() to a broad
//! transition, and the width whose fit explains the identification data best (the least weighted
//! χ²: every member has the same parameters, so the likelihood alone decides) is the baseline's.
//!
//! The two joints need not share the law: the pivot turns in a plain bearing and is never driven,
//! the knee sits behind a gear and a motor, and a dry-friction constraint acts through each joint's
//! own inertia (MuJoCo's `frictionloss` is one: how wide its transition is depends on the inertia).
//! Once the knee's width is chosen — the knee's torque row carries most of the evidence — the
//! pivot may take another width of the family, when that fits firmly better than sharing the
//! knee's. That is decided once, on the baseline: the library's effects act at the knee or in the
//! sensors, so when the width is chosen again after an effect, the pivot keeps its own.
//!
//! Whether a joint *sticks* is the other thing a real bench varies: dry friction that holds a joint
//! at rest against any torque below its level (a constraint, as MuJoCo's `frictionloss` and a real
//! gear with stiction do) is no function of q̇ at all. At the chosen width the baseline therefore
//! also tries a stick band ([`STICK_BANDS_RAD_S`]): inside it the friction takes whatever value up
//! to F_c holds the joint (Karnopp's model), and the band is paid for in the likelihood by the
//! density it spreads over ±F_c ([`crate::identify::latent::band_sample_cost`]), so it wins only
//! where the joint really is held.
//!
//! A shape outside these — a breakaway peak above the Coulomb level (Stribeck), an asymmetric
//! level — stays a missing effect for the library to name.

use serde::{Deserialize, Serialize};

use super::decide::PREFERENCE_Z;
use super::evidence::{block_gains, block_sum_se};
use super::fit::{ModelFit, fit_model};
use super::library::Candidate;
use crate::identify::latent::{ExtraColumns, LatentSettings, residuals};
use crate::identify::{IdentifyError, Prepared};
use crate::model::leg::Beta;

/// The transition widths v_s [rad/s] the baseline chooses from: 0 (sign(), the thesis's law), and
/// tanh(q̇/v_s) from a transition within the encoders' velocity resolution to one across a good
/// part of a slow swing.
pub const COULOMB_WIDTHS_RAD_S: [f64; 6] = [0.0, 0.003, 0.01, 0.03, 0.1, 0.3];

/// The stick bands [rad/s] the baseline chooses from, at the chosen width: 0 (no stick phase: the
/// friction is a function of q̇ everywhere) and bands from about the sensors' velocity resolution
/// to a slow creep. While a joint's measured velocity (gyro for the pivot, encoder for the knee) is
/// inside the band, its friction holds the joint with any value up to its Coulomb level (Karnopp's
/// stick phase; [`crate::identify::latent::band_sample_cost`] says how a band is paid for).
pub const STICK_BANDS_RAD_S: [f64; 4] = [0.0, 0.01, 0.03, 0.1];

/// The stick bands the law is chosen among: [`STICK_BANDS_RAD_S`] with a stick phase
/// (`--stick-phase`), none (the data's own band only) without.
pub fn stick_bands(stick_phase: bool) -> &'static [f64] {
    if stick_phase { &STICK_BANDS_RAD_S } else { &[] }
}

/// One friction law tried and how well the baseline with it fits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WidthScore {
    /// v_s [rad/s] (0: sign()).
    pub coulomb_vs_rad_s: f64,
    /// The pivot's own v_s [rad/s] (absent: the knee's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pivot_coulomb_vs_rad_s: Option<f64>,
    /// Stick band [rad/s] (0: none).
    #[serde(default)]
    pub stick_band_rad_s: f64,
    /// Negative log-likelihood of the baseline fit with it (½ weighted χ² plus the stick band's
    /// cost).
    pub cost: f64,
}

/// The friction law chosen, and the scores it was chosen from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoulombChoice {
    /// The chosen v_s [rad/s] (0: sign()): the knee's, and the pivot's unless it has its own.
    pub coulomb_vs_rad_s: f64,
    /// The pivot's own v_s [rad/s], when one fits firmly better than the knee's (see
    /// `choose_pivot_width`; absent: the pivot shares the knee's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pivot_coulomb_vs_rad_s: Option<f64>,
    /// The chosen stick band [rad/s] (0: none).
    #[serde(default)]
    pub stick_band_rad_s: f64,
    /// Every law tried: the width family in order, the refinement's, then the stick bands at the
    /// chosen width.
    pub scores: Vec<WidthScore>,
}

impl CoulombChoice {
    /// Give the chosen law to `p`.
    pub fn apply(&self, p: &mut Prepared) {
        p.coulomb_vs = self.coulomb_vs_rad_s;
        p.pivot_coulomb_vs = self.pivot_coulomb_vs_rad_s;
        p.stick_band_rad_s = self.stick_band_rad_s;
    }

    /// The law as text, e.g. `sign(q̇)` or `tanh(q̇/v_s rad/s), stuck (|F| ≤ F_c) while |q̇| < b rad/s`.
    pub fn law(&self) -> String {
        joint_friction_law(
            self.coulomb_vs_rad_s,
            self.pivot_coulomb_vs_rad_s,
            self.stick_band_rad_s,
        )
    }
}

/// A Coulomb law as text.
pub fn law(vs: f64) -> String {
    if vs > 0.0 {
        format!("tanh(q̇/{vs} rad/s)")
    } else {
        "sign(q̇)".into()
    }
}

/// A Coulomb law with its stick band as text.
pub fn friction_law(vs: f64, band: f64) -> String {
    joint_friction_law(vs, None, band)
}

/// A Coulomb law with the pivot's own width (if any) and the stick band as text, e.g.
/// `knee tanh(q̇/0.1 rad/s), pivot sign(q̇)`.
pub fn joint_friction_law(vs: f64, pivot_vs: Option<f64>, band: f64) -> String {
    let widths = match pivot_vs {
        Some(pv) if pv != vs => format!("knee {}, pivot {}", law(vs), law(pv)),
        _ => law(vs),
    };
    if band > 0.0 {
        format!("{widths}, stuck (|F| ≤ F_c) while |q̇| < {band} rad/s")
    } else {
        widths
    }
}

/// Choose the width (and, among `bands`, the stick band) on the identification data `p` and give
/// the law to `p` and `pv` (the held-out data); returns the choice. What `leg discrepancy
/// --coulomb-smoothing auto`, `leg identify --coulomb-smoothing auto` and the study with
/// `choose_coulomb` do (with `--stick-phase`: `bands` = [`STICK_BANDS_RAD_S`], else none).
pub fn choose_and_apply(
    p: &mut Prepared,
    pv: &mut Prepared,
    latent: &LatentSettings,
    bands: &[f64],
) -> Result<CoulombChoice, IdentifyError> {
    let choice = choose_coulomb_width(p, latent, &COULOMB_WIDTHS_RAD_S, bands)?;
    choice.apply(p);
    choice.apply(pv);
    Ok(choice)
}

/// The Coulomb width a validation simulation of a model with width `model_vs` integrates with: the
/// model's own, or `fallback` (the rig's smoothing) when the model's law is sign(), which an
/// open-loop integration cannot take.
pub fn simulation_width(model_vs: f64, fallback: f64) -> f64 {
    if model_vs > 0.0 { model_vs } else { fallback }
}

/// The pivot's own width at the knee's `knee_vs`, for the baseline on `p` (at `p`'s stick band): the
/// width of `widths` that fits best, kept only if it beats sharing the knee's width firmly — its
/// Δχ² over the shared fit exceeds the BIC price ln n of the extra parameter by
/// [`PREFERENCE_Z`] standard errors, the error taken from the spread of the χ² gain over 0.5 s
/// blocks (as the firm-lead rule of the decision does, so that correlated residuals do not buy a
/// width). Returns the width (`None`: the knee's) and the cost of the law chosen; the fits are
/// added to `scores`.
fn choose_pivot_width(
    p: &Prepared,
    latent: &LatentSettings,
    knee_vs: f64,
    widths: &[f64],
    scores: &mut Vec<WidthScore>,
) -> Result<(Option<f64>, f64), IdentifyError> {
    let band = p.stick_band_rad_s;
    let fit = |pivot: Option<f64>, scores: &mut Vec<WidthScore>| {
        fit_law(
            p,
            latent,
            &[],
            Beta::zeros(),
            (knee_vs, pivot, band),
            scores,
        )
    };
    let (pl_shared, shared) = fit(None, scores)?;
    let shared_cost = shared.fit.cost();
    if !shared_cost.is_finite() {
        return Ok((None, shared_cost));
    }
    let mut best: Option<(f64, Prepared, ModelFit)> = None;
    for &w in widths.iter().filter(|w| **w != knee_vs) {
        let (pl, f) = fit(Some(w), scores)?;
        let c = f.fit.cost();
        if c.is_finite() && best.as_ref().is_none_or(|b| c < b.2.fit.cost()) {
            best = Some((w, pl, f));
        }
    }
    let Some((w, pl_own, own)) = best else {
        return Ok((None, shared_cost));
    };
    let none = ExtraColumns::none();
    let r_shared = residuals(&pl_shared, &none, &shared.fit.q1, &shared.fit.globals)?;
    let r_own = residuals(&pl_own, &none, &own.fit.q1, &own.fit.globals)?;
    let se = block_sum_se(&block_gains(&shared.fit.weights, &r_shared, &r_own));
    let price = (p.len().max(2) as f64).ln();
    let gain = 2.0 * (shared_cost - own.fit.cost()) - price;
    if gain > PREFERENCE_Z * se {
        Ok((Some(w), own.fit.cost()))
    } else {
        Ok((None, shared_cost))
    }
}

/// Fit the model with `effects` (β-dependent columns linearized at `beta_lin`) on `p` under the law
/// (knee width, the pivot's own width or `None`, stick band) and add its score to `scores`;
/// returns the data with that law and the fit.
fn fit_law(
    p: &Prepared,
    latent: &LatentSettings,
    effects: &[Candidate],
    beta_lin: Beta,
    (vs, pivot, band): (f64, Option<f64>, f64),
    scores: &mut Vec<WidthScore>,
) -> Result<(Prepared, ModelFit), IdentifyError> {
    let pl = Prepared {
        stick_band_rad_s: band,
        pivot_coulomb_vs: pivot,
        ..p.with_coulomb_vs(vs)
    };
    let f = fit_model(&pl, latent, effects, beta_lin, None)?;
    scores.push(WidthScore {
        coulomb_vs_rad_s: vs,
        pivot_coulomb_vs_rad_s: pivot,
        stick_band_rad_s: band,
        cost: f.fit.cost(),
    });
    Ok((pl, f))
}

/// Golden-section steps of the refinement between the best width's neighbours.
const REFINE_STEPS: usize = 8;

/// Fit the baseline on `p` with every width of `widths` (ascending) at `p`'s stick band and pivot
/// width, refine the best one between its neighbours (golden-section search in log v_s,
/// [`REFINE_STEPS`] fits; a best width of 0 is kept as sign()), then — for the baseline, without
/// `effects` — give the pivot each other width of `widths` of its own (kept only when it fits
/// firmly better, see `choose_pivot_width`), then fit the other stick bands of `bands` (e.g.
/// [`STICK_BANDS_RAD_S`]; empty: `p`'s band only) at those widths; the law of least negative
/// log-likelihood is chosen. Every fit is in the scores.
pub fn choose_coulomb_width(
    p: &Prepared,
    latent: &LatentSettings,
    widths: &[f64],
    bands: &[f64],
) -> Result<CoulombChoice, IdentifyError> {
    choose_coulomb_width_with(p, latent, &[], Beta::zeros(), widths, bands)
}

/// [`choose_coulomb_width`] for the model with `effects` (β-dependent columns linearized at
/// `beta_lin`): the workflow chooses the width again after each effect it adds, since a friction
/// effect (Stribeck) changes which transition fits best.
pub fn choose_coulomb_width_with(
    p: &Prepared,
    latent: &LatentSettings,
    effects: &[Candidate],
    beta_lin: Beta,
    widths: &[f64],
    bands: &[f64],
) -> Result<CoulombChoice, IdentifyError> {
    let mut scores = Vec::with_capacity(2 * widths.len() + REFINE_STEPS + bands.len() + 1);
    let band = p.stick_band_rad_s;
    let score_law = |vs: f64, pivot: Option<f64>, band: f64, scores: &mut Vec<WidthScore>| {
        let cost = fit_law(p, latent, effects, beta_lin, (vs, pivot, band), scores)?
            .1
            .fit
            .cost();
        Ok::<_, IdentifyError>(if cost.is_finite() {
            cost
        } else {
            f64::INFINITY
        })
    };
    let pivot0 = p.pivot_coulomb_vs;
    let score = |vs: f64, scores: &mut Vec<WidthScore>| score_law(vs, pivot0, band, scores);
    for &vs in widths {
        score(vs, &mut scores)?;
    }
    let best_index = (0..scores.len())
        .filter(|&i| scores[i].cost.is_finite())
        .min_by(|&a, &b| scores[a].cost.total_cmp(&scores[b].cost));
    let Some(i) = best_index else {
        return Ok(CoulombChoice {
            coulomb_vs_rad_s: p.coulomb_vs,
            pivot_coulomb_vs_rad_s: pivot0,
            stick_band_rad_s: band,
            scores,
        });
    };
    let best = scores[i].coulomb_vs_rad_s;
    if best > 0.0 {
        // Between the neighbours (the smallest positive width's lower neighbour: a third of it).
        let lo = if i > 0 && widths[i - 1] > 0.0 {
            widths[i - 1]
        } else {
            best / 3.0
        };
        let hi = widths.get(i + 1).copied().unwrap_or(best * 3.0);
        let (mut a, mut b) = (lo.ln(), hi.ln());
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
        let (mut fc, mut fd) = (score(c.exp(), &mut scores)?, score(d.exp(), &mut scores)?);
        for _ in 2..REFINE_STEPS {
            if fc < fd {
                (b, d, fd) = (d, c, fc);
                c = b - g * (b - a);
                fc = score(c.exp(), &mut scores)?;
            } else {
                (a, c, fc) = (c, d, fd);
                d = a + g * (b - a);
                fd = score(d.exp(), &mut scores)?;
            }
        }
    }
    // The law so far: the knee's width of least cost, with the pivot as it came.
    let mut law = scores
        .iter()
        .filter(|s| s.cost.is_finite())
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .copied()
        .unwrap_or(WidthScore {
            coulomb_vs_rad_s: best,
            pivot_coulomb_vs_rad_s: pivot0,
            stick_band_rad_s: band,
            cost: f64::INFINITY,
        });
    if effects.is_empty() {
        let (pivot, cost) =
            choose_pivot_width(p, latent, law.coulomb_vs_rad_s, widths, &mut scores)?;
        law.pivot_coulomb_vs_rad_s = pivot;
        law.cost = cost;
    }
    for &b in bands.iter().filter(|b| **b != band) {
        let c = score_law(
            law.coulomb_vs_rad_s,
            law.pivot_coulomb_vs_rad_s,
            b,
            &mut scores,
        )?;
        if c < law.cost {
            law.stick_band_rad_s = b;
            law.cost = c;
        }
    }
    Ok(CoulombChoice {
        coulomb_vs_rad_s: law.coulomb_vs_rad_s,
        pivot_coulomb_vs_rad_s: law.pivot_coulomb_vs_rad_s,
        stick_band_rad_s: law.stick_band_rad_s,
        scores,
    })
}
