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
use super::evidence::{block_chi2, block_gains, block_sum_se};
use super::fit::{ModelFit, fit_model};
use super::library::Candidate;
use crate::identify::latent::{ExtraColumns, LatentSettings, residuals};
use crate::identify::{IdentifyError, Prepared};
use crate::model::leg::{Beta, N_BETA};

/// The transition widths v_s [rad/s] the baseline chooses from: 0 (sign(), the thesis's law), and
/// tanh(q̇/v_s) from a transition within the encoders' velocity resolution to one across a good
/// part of a slow swing.
pub const COULOMB_WIDTHS_RAD_S: [f64; 6] = [0.0, 0.003, 0.01, 0.03, 0.1, 0.3];

/// The stick bands [rad/s] the friction law chooses from, at the chosen width: 0 (no stick phase:
/// the friction is a function of q̇ everywhere) and bands from about the sensors' velocity
/// resolution to the widest transition of [`COULOMB_WIDTHS_RAD_S`] (a soft dry-friction
/// constraint, such as MuJoCo's `frictionloss`, holds a joint over a velocity range that grows with
/// its load and shrinks with its inertia). While a joint's measured velocity (gyro for the pivot,
/// encoder for the knee) is inside the band, its friction holds the joint with any value up to its
/// Coulomb level (Karnopp's stick phase; [`crate::identify::latent::band_sample_cost`] says how a
/// band is paid for). Asked in the baseline with `--stick-phase`, and by default only before the
/// workflow would end in "unexplained residual" ([`super::residual_band`]).
pub const STICK_BANDS_RAD_S: [f64; 5] = [0.0, 0.01, 0.03, 0.1, 0.3];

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
    /// The laws the data cannot firmly reject in favour of the chosen one (indices into
    /// [`scores`](Self::scores), the chosen one first; see [`LawSpread`]). Empty where it was not
    /// worked out (a model with effects).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub law_set: Vec<usize>,
    /// σ of β1…β9 from the choice of law (see [`LawSpread`]); empty where it was not worked out.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub beta_sigma_law: Vec<f64>,
}

impl CoulombChoice {
    /// Give the chosen law to `p`.
    pub fn apply(&self, p: &mut Prepared) {
        p.coulomb_vs = self.coulomb_vs_rad_s;
        p.pivot_coulomb_vs = self.pivot_coulomb_vs_rad_s;
        p.stick_band_rad_s = self.stick_band_rad_s;
    }

    /// σ of β1…β9 from the choice of law ([`LawSpread`]), for the latent-q1 ML the choice was made
    /// with; `None` where it was not worked out.
    pub fn beta_sigma(&self) -> Option<Beta> {
        (self.beta_sigma_law.len() == N_BETA)
            .then(|| Beta::from_iterator(self.beta_sigma_law.iter().copied()))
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
/// added to `trials`.
fn choose_pivot_width(
    p: &Prepared,
    latent: &LatentSettings,
    knee_vs: f64,
    widths: &[f64],
    trials: &mut Trials,
) -> Result<(Option<f64>, f64), IdentifyError> {
    let band = p.stick_band_rad_s;
    let fit = |pivot: Option<f64>, trials: &mut Trials| {
        fit_law(
            p,
            latent,
            &[],
            Beta::zeros(),
            (knee_vs, pivot, band),
            trials,
        )
    };
    let (pl_shared, shared) = fit(None, trials)?;
    let shared_cost = shared.fit.cost();
    if !shared_cost.is_finite() {
        return Ok((None, shared_cost));
    }
    let mut best: Option<(f64, Prepared, ModelFit)> = None;
    for &w in widths.iter().filter(|w| **w != knee_vs) {
        let (pl, f) = fit(Some(w), trials)?;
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
/// (knee width, the pivot's own width or `None`, stick band) and add its score to `trials` (with
/// its [`LawTrial`] for the baseline, without `effects`); returns the data with that law and the
/// fit.
fn fit_law(
    p: &Prepared,
    latent: &LatentSettings,
    effects: &[Candidate],
    beta_lin: Beta,
    (vs, pivot, band): (f64, Option<f64>, f64),
    trials: &mut Trials,
) -> Result<(Prepared, ModelFit), IdentifyError> {
    let pl = Prepared {
        stick_band_rad_s: band,
        pivot_coulomb_vs: pivot,
        ..p.with_coulomb_vs(vs)
    };
    let f = fit_model(&pl, latent, effects, beta_lin, None)?;
    let score = WidthScore {
        coulomb_vs_rad_s: vs,
        pivot_coulomb_vs_rad_s: pivot,
        stick_band_rad_s: band,
        cost: f.fit.cost(),
    };
    let trial = if effects.is_empty() && f.fit.cost().is_finite() {
        let r = residuals(&pl, &ExtraColumns::none(), &f.fit.q1, &f.fit.globals)?;
        Some(LawTrial {
            beta: Beta::from_iterator(f.fit.globals.iter().copied().take(N_BETA)),
            block_chi2: block_chi2(&f.fit.weights, &r),
        })
    } else {
        None
    };
    trials.push(score, trial);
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
    let mut trials = Trials::with_capacity(2 * widths.len() + REFINE_STEPS + bands.len() + 1);
    let band = p.stick_band_rad_s;
    let score_law = |vs: f64, pivot: Option<f64>, band: f64, trials: &mut Trials| {
        let cost = fit_law(p, latent, effects, beta_lin, (vs, pivot, band), trials)?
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
    let score = |vs: f64, trials: &mut Trials| score_law(vs, pivot0, band, trials);
    for &vs in widths {
        score(vs, &mut trials)?;
    }
    let scores = &trials.scores;
    let best_index = (0..scores.len())
        .filter(|&i| scores[i].cost.is_finite())
        .min_by(|&a, &b| scores[a].cost.total_cmp(&scores[b].cost));
    let Some(i) = best_index else {
        return Ok(CoulombChoice {
            coulomb_vs_rad_s: p.coulomb_vs,
            pivot_coulomb_vs_rad_s: pivot0,
            stick_band_rad_s: band,
            scores: trials.scores,
            law_set: Vec::new(),
            beta_sigma_law: Vec::new(),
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
        let (mut fc, mut fd) = (score(c.exp(), &mut trials)?, score(d.exp(), &mut trials)?);
        for _ in 2..REFINE_STEPS {
            if fc < fd {
                (b, d, fd) = (d, c, fc);
                c = b - g * (b - a);
                fc = score(c.exp(), &mut trials)?;
            } else {
                (a, c, fc) = (c, d, fd);
                d = a + g * (b - a);
                fd = score(d.exp(), &mut trials)?;
            }
        }
    }
    // The law so far: the knee's width of least cost, with the pivot as it came.
    let mut law = trials
        .scores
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
            choose_pivot_width(p, latent, law.coulomb_vs_rad_s, widths, &mut trials)?;
        law.pivot_coulomb_vs_rad_s = pivot;
        law.cost = cost;
    }
    for &b in bands.iter().filter(|b| **b != band) {
        let c = score_law(
            law.coulomb_vs_rad_s,
            law.pivot_coulomb_vs_rad_s,
            b,
            &mut trials,
        )?;
        if c < law.cost {
            law.stick_band_rad_s = b;
            law.cost = c;
        }
    }
    let spread = LawSpread::of(&trials, &law);
    Ok(CoulombChoice {
        coulomb_vs_rad_s: law.coulomb_vs_rad_s,
        pivot_coulomb_vs_rad_s: law.pivot_coulomb_vs_rad_s,
        stick_band_rad_s: law.stick_band_rad_s,
        scores: trials.scores,
        law_set: spread.as_ref().map_or_else(Vec::new, |s| s.members.clone()),
        beta_sigma_law: spread.map_or_else(Vec::new, |s| s.beta_sigma.iter().copied().collect()),
    })
}

/// What a baseline fit under one law says beyond its cost, for [`LawSpread`].
struct LawTrial {
    /// β1…β9 of the fit.
    beta: Beta,
    /// Its weighted χ² per block of samples (see [`block_chi2`]).
    block_chi2: Vec<f64>,
}

/// Every law fitted while choosing: the scores, and for the baseline's fits their [`LawTrial`]
/// (`None` for a model with effects), in the same order ([`Trials::push`] adds both at once).
struct Trials {
    scores: Vec<WidthScore>,
    evidence: Vec<Option<LawTrial>>,
}

impl Trials {
    fn with_capacity(n: usize) -> Self {
        Self {
            scores: Vec::with_capacity(n),
            evidence: Vec::with_capacity(n),
        }
    }

    /// Add one fitted law: its score and what its fit says beyond it.
    fn push(&mut self, score: WidthScore, trial: Option<LawTrial>) {
        self.scores.push(score);
        self.evidence.push(trial);
    }
}

/// How much β depends on a choice of law that the data cannot make firmly.
///
/// The law is chosen from a family, and where the family does not hold the bench's law, or the
/// data barely tell its members apart, several members fit about as well and give different β: the
/// spread is an uncertainty of β that no covariance of the chosen fit contains (it is the bias of
/// one member against another). The set of members kept is a model confidence set (Hansen, Lunde
/// & Nason 2011) by pairwise test against the chosen law: a member stays unless the chosen law
/// beats it by more than [`PREFERENCE_Z`] standard errors, the error of their χ² difference taken
/// from its spread over blocks of samples, as the decision's firm-lead rule does. Only members at
/// the chosen stick band are compared, and none when a band is chosen (a band's cost is not a sum
/// over blocks, and the choice fits no other law at the chosen band). The σ of each β is the largest
/// distance of a member's β from the chosen one's, read as a 95 % half-width (divided by
/// [`PREFERENCE_Z`]); it is zero when the data reject every other member. It is measured on the
/// choice's fits, which (like the choice) estimate no gyro bias.
#[derive(Debug, Clone, PartialEq)]
pub struct LawSpread {
    /// Indices of the members in the scores, the chosen law first.
    pub members: Vec<usize>,
    /// σ of β1…β9 from the choice of law.
    pub beta_sigma: Beta,
}

impl LawSpread {
    /// The spread among `trials` around the chosen law `law`. `None` — not worked out — when the
    /// chosen law's fit has no [`LawTrial`] (a model with effects), when a stick band was chosen
    /// (no other law was fitted at it), or when the session has too few blocks for the test.
    fn of(trials: &Trials, law: &WidthScore) -> Option<Self> {
        if law.stick_band_rad_s > 0.0 {
            return None;
        }
        let same = |s: &WidthScore| {
            s.coulomb_vs_rad_s == law.coulomb_vs_rad_s
                && s.pivot_coulomb_vs_rad_s == law.pivot_coulomb_vs_rad_s
                && s.stick_band_rad_s == law.stick_band_rad_s
        };
        let chosen = (0..trials.scores.len())
            .filter(|&i| same(&trials.scores[i]) && trials.evidence[i].is_some())
            .min_by(|&a, &b| trials.scores[a].cost.total_cmp(&trials.scores[b].cost))?;
        let c = trials.evidence[chosen].as_ref()?;
        let c_cost = trials.scores[chosen].cost;
        let mut members = vec![chosen];
        let mut beta_sigma = Beta::zeros();
        for (i, (s, e)) in trials.scores.iter().zip(&trials.evidence).enumerate() {
            let Some(e) = e else { continue };
            // The chosen law itself (fitted again when the pivot's width is tried) is no other law.
            if same(s) || s.stick_band_rad_s != law.stick_band_rad_s || !s.cost.is_finite() {
                continue;
            }
            let d: Vec<f64> = e
                .block_chi2
                .iter()
                .zip(&c.block_chi2)
                .map(|(a, b)| a - b)
                .collect();
            let se = block_sum_se(&d);
            if !se.is_finite() {
                return None;
            }
            if 2.0 * (s.cost - c_cost) > PREFERENCE_Z * se {
                continue;
            }
            members.push(i);
            for j in 0..beta_sigma.len() {
                beta_sigma[j] = beta_sigma[j].max((e.beta[j] - c.beta[j]).abs() / PREFERENCE_Z);
            }
        }
        Some(Self {
            members,
            beta_sigma,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(vs: f64, band: f64, cost: f64) -> WidthScore {
        WidthScore {
            coulomb_vs_rad_s: vs,
            pivot_coulomb_vs_rad_s: None,
            stick_band_rad_s: band,
            cost,
        }
    }

    /// A trial whose block χ² are `blocks` and whose cost is half their sum.
    fn push(t: &mut Trials, vs: f64, band: f64, beta: f64, blocks: Vec<f64>) {
        t.push(
            score(vs, band, 0.5 * blocks.iter().sum::<f64>()),
            Some(LawTrial {
                beta: Beta::repeat(beta),
                block_chi2: blocks,
            }),
        );
    }

    #[test]
    fn the_law_set_keeps_what_the_blocks_cannot_reject_and_drops_what_they_firmly_do() {
        let mut t = Trials::with_capacity(4);
        push(&mut t, 0.1, 0.0, 1.0, vec![10.0; 20]);
        // Worse by 1 in χ², but block by block it wins as often as it loses: not rejected.
        let noisy = (0..20)
            .map(|k| if k % 2 == 0 { 16.0 } else { 4.1 })
            .collect();
        push(&mut t, 0.03, 0.0, 1.5, noisy);
        // Worse by 40 in χ², by the same amount in every block: firmly rejected.
        push(&mut t, 0.3, 0.0, 100.0, vec![12.0; 20]);
        // Another stick band is not compared, however close.
        push(&mut t, 0.1, 0.03, -50.0, vec![10.0; 20]);
        let chosen = t.scores[0];
        let s = LawSpread::of(&t, &chosen).expect("spread");
        assert_eq!(s.members, vec![0, 1]);
        for x in s.beta_sigma.iter() {
            assert!((x - 0.5 / PREFERENCE_Z).abs() < 1e-12, "{x}");
        }
    }

    #[test]
    fn the_chosen_law_fitted_again_is_not_another_law() {
        let mut t = Trials::with_capacity(3);
        push(&mut t, 0.1, 0.0, 1.0, vec![10.0; 20]);
        push(&mut t, 0.3, 0.0, 2.0, vec![12.0; 20]);
        // The pivot's shared refit: the same law, the same fit.
        push(&mut t, 0.1, 0.0, 1.0, vec![10.0; 20]);
        let s = LawSpread::of(&t, &t.scores[0]).expect("spread");
        assert_eq!(s.members, vec![0]);
        assert_eq!(s.beta_sigma, Beta::zeros());
    }

    #[test]
    fn no_spread_is_claimed_at_a_chosen_stick_band_or_without_blocks_to_test_on() {
        let mut t = Trials::with_capacity(2);
        push(&mut t, 0.1, 0.03, 1.0, vec![10.0; 20]);
        push(&mut t, 0.1, 0.0, 1.0, vec![10.5; 20]);
        assert_eq!(LawSpread::of(&t, &t.scores[0]), None);
        // One block: no standard error, so no test.
        let mut t = Trials::with_capacity(2);
        push(&mut t, 0.1, 0.0, 1.0, vec![10.0]);
        push(&mut t, 0.3, 0.0, 1.0, vec![10.5]);
        assert_eq!(LawSpread::of(&t, &t.scores[0]), None);
    }

    #[test]
    fn a_law_rejected_by_every_other_fit_has_no_spread_and_a_model_with_effects_none() {
        let mut t = Trials::with_capacity(2);
        push(&mut t, 0.0, 0.0, 1.0, vec![10.0; 20]);
        push(&mut t, 0.01, 0.0, 3.0, vec![11.0; 20]);
        let s = LawSpread::of(&t, &t.scores[0]).expect("spread");
        assert_eq!(s.members, vec![0]);
        assert_eq!(s.beta_sigma, Beta::zeros());
        // The same laws fitted with effects carry no trial: no spread is worked out.
        t.evidence.iter_mut().for_each(|e| *e = None);
        assert_eq!(LawSpread::of(&t, &t.scores[0]), None);
    }
}
