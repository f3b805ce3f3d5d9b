//! The last question before "unexplained residual": do the joints merely stick?
//!
//! Dry friction that holds a joint near rest (a constraint such as MuJoCo's `frictionloss`, a gear
//! with stiction) is, while the joint is held, whatever torque up to its Coulomb level keeps it
//! there — no function of q̇, so no width of the baseline's tanh family reproduces it, and the
//! generic detectors find a structured residual against knee velocity or angle. That is the
//! baseline's own friction force acting at rest, not a missing effect.
//!
//! A stick band in the baseline from the start (`--stick-phase`, [`super::friction`]) also frees
//! the samples near rest where a hidden effect (backlash, a Stribeck peak, an asymmetric level)
//! shows, and absorbs part of it. Here the band is asked only once the library has had its turn:
//! when the workflow would end in "unexplained residual", the friction law is chosen again with the
//! stick bands of [`STICK_BANDS_RAD_S`] (the band paid for in the likelihood by
//! [`crate::identify::latent::band_sample_cost`]). If a band is chosen and, with it, the decision
//! rules find nothing left — no named effect supported and no generic detector significant — the
//! model is complete with the band, and the verdict is "no significant missing effect". Otherwise
//! the model stays as it was and so does the verdict. So the band never names an effect, never
//! removes one and never changes a first answer: it can only turn "unexplained residual" into "no
//! significant missing effect" (where an effect was found not physical in the model it would have
//! joined, the band may explain what that effect stood in for).

use serde::{Deserialize, Serialize};

use super::decide::{Verdict, decide};
use super::evidence::CandidateScore;
use super::fit::{HeldOut, ModelFit, fit_model, held_out, refit_relinearized};
use super::friction::{COULOMB_WIDTHS_RAD_S, STICK_BANDS_RAD_S, choose_coulomb_width_with};
use super::json::null_as_nan;
use crate::identify::latent::LatentSettings;
use crate::identify::{IdentifyError, Prepared};

/// What the stick band tried before "unexplained residual" found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResidualBand {
    /// The band chosen [rad/s] (0: none fits better than the slip law alone).
    #[serde(deserialize_with = "null_as_nan")]
    pub stick_band_rad_s: f64,
    /// The knee's Coulomb width chosen with it [rad/s] (0: sign()).
    #[serde(deserialize_with = "null_as_nan")]
    pub coulomb_vs_rad_s: f64,
    /// Negative log-likelihood gained by the law with the band (the model before minus the model
    /// with it; the width chosen with the band included).
    #[serde(deserialize_with = "null_as_nan")]
    pub cost_gain: f64,
    /// The decision on the model with the band (absent when no band was chosen).
    #[serde(default)]
    pub verdict: Option<Verdict>,
    /// Whether the band joined the final model (`verdict` is "no significant missing effect").
    pub adopted: bool,
}

/// The model with the band, when it was adopted.
pub(super) struct Adopted {
    /// Identification data with the band's friction law.
    pub pd: Prepared,
    /// Held-out data with it.
    pub pvd: Prepared,
    /// The model refitted under it.
    pub model: ModelFit,
    /// Its held-out score.
    pub held: HeldOut,
}

/// Try a stick band on `model` (fitted on `pd`, held-out data `pvd`, with `latent`); `score`
/// scores every candidate against a model (the workflow's `score_candidates`). When the workflow
/// chooses the width again (`rechoose_coulomb`) the law is chosen again whole, bands included;
/// otherwise the width stays and only the band is chosen.
pub(super) fn try_band(
    pd: &Prepared,
    pvd: &Prepared,
    latent: &LatentSettings,
    rechoose_coulomb: bool,
    model: &ModelFit,
    score: impl FnOnce(
        &Prepared,
        &Prepared,
        &ModelFit,
        &HeldOut,
    ) -> Result<Vec<CandidateScore>, IdentifyError>,
) -> Result<(ResidualBand, Option<Adopted>), IdentifyError> {
    let (mut pb, mut pvb) = (pd.clone(), pvd.clone());
    if rechoose_coulomb {
        // The width (and, with no effect in the model, the pivot's own) chosen again with the
        // bands, as after every added effect.
        let c = choose_coulomb_width_with(
            pd,
            latent,
            &model.effects,
            model.beta(),
            &COULOMB_WIDTHS_RAD_S,
            &STICK_BANDS_RAD_S,
        )?;
        c.apply(&mut pb);
        c.apply(&mut pvb);
    } else {
        // The width is the user's: only the band is chosen, at that width.
        let mut best = (model.fit.cost(), 0.0);
        for &b in STICK_BANDS_RAD_S.iter().filter(|b| **b > 0.0) {
            let f = fit_model(
                &pd.with_stick_band(b),
                latent,
                &model.effects,
                model.beta(),
                Some(model),
            )?;
            if f.fit.cost() < best.0 {
                best = (f.fit.cost(), b);
            }
        }
        pb.stick_band_rad_s = best.1;
        pvb.stick_band_rad_s = best.1;
    }
    let mut record = ResidualBand {
        stick_band_rad_s: pb.stick_band_rad_s,
        coulomb_vs_rad_s: pb.coulomb_vs,
        cost_gain: f64::NAN,
        verdict: None,
        adopted: false,
    };
    if pb.stick_band_rad_s <= 0.0 {
        return Ok((record, None));
    }
    let fitted = refit_relinearized(&pb, latent, &model.effects, model)?;
    record.cost_gain = model.fit.cost() - fitted.fit.cost();
    let held = held_out(&pvb, latent, &fitted)?;
    let candidates = score(&pb, &pvb, &fitted, &held)?;
    let verdict = decide(&candidates);
    record.adopted = verdict == Verdict::NoSignificantMissingEffect && record.cost_gain > 0.0;
    record.verdict = Some(verdict);
    let adopted = record.adopted.then_some(Adopted {
        pd: pb,
        pvd: pvb,
        model: fitted,
        held,
    });
    Ok((record, adopted))
}
