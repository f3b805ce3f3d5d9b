//! The decision: from the scored candidates to a statement — a named effect with a confidence,
//! an ambiguity with an experiment that would resolve it, no significant missing effect, or a
//! residual the library does not explain.
//!
//! Rules, applied to the candidates of one iteration:
//! 1. A named effect is *supported* when its ΔBIC exceeds its calibrated threshold, its main
//!    parameter is significant (|θ|/σ ≥ 4) and physically plausible, it is not collinear with the
//!    model, it lowers the held-out χ², and it is not *contradicted* where both joints move (it
//!    raises χ² there, [`MovingSupport::contradicts`](super::evidence::MovingSupport::contradicts)).
//! 2. No supported effect: "unexplained residual" if a generic detector is significant or a
//!    named effect was contradicted (that one is the best partial candidate), else "no
//!    significant missing effect".
//! 3. Otherwise the supported effect with the largest ΔBIC is the answer, unless a generic detector
//!    explains more than twice its χ² gain — then the named effect explains too little of what is
//!    there, and the verdict is "unexplained residual" (naming the best partial candidate).
//! 4. Confidence = (BIC posterior of the answer among the supported effects and "nothing") ×
//!    (bootstrap inclusion probability) × (share of the generic detectors' gain it explains, ≤ 1).
//!    If the runner-up holds a posterior above [`AMBIGUOUS_POSTERIOR`], or the answer's lead over
//!    it is not firm across the session (its [`preference_z`](super::evidence::preference_z) below
//!    [`PREFERENCE_Z`]), the verdict is "ambiguous" with an experiment that separates the two.
//!    The workflow then tests each of the two given the other (the `ambiguity` module) before it
//!    reports the ambiguity. A supported *alias* of the answer
//!    ([`EffectId::is_alias_of`]: the same torque wherever the knee moves) is no rival: the data
//!    cannot choose between the two, whatever their ΔBIC says about the friction law's shape near
//!    the reversals. The answer is named with the alias beside it, and the two share the pair's
//!    posterior evenly, so such a naming is never high-confidence; the runner-up that decides an
//!    ambiguity is then the best supported effect that is not an alias.
//! 5. Across two iterations ([`made_structure`]): a follow-up (an effect added to a model that
//!    already holds one) after which the next iteration ends in "unexplained residual", with its
//!    detector gaining more than any generic detector did before the follow-up joined, made
//!    structure rather than explaining it; the workflow takes it out again.

use serde::{Deserialize, Serialize};

use super::evidence::CandidateScore;
use super::json::null_as_nan;
use super::library::EffectId;

/// Posterior of the runner-up above which the verdict is ambiguous.
pub const AMBIGUOUS_POSTERIOR: f64 = 0.1;
/// Lead of the answer over the runner-up, in standard errors estimated over blocks of the session
/// (Vuong's statistic), below which the two are ambiguous: the two-sided 5 % point of the normal.
pub const PREFERENCE_Z: f64 = 1.96;
/// A named effect must explain at least this share of the best generic detector's χ² gain.
pub const MIN_EXPLAINED: f64 = 0.5;
/// Confidence from which a naming counts as high-confidence.
pub const HIGH_CONFIDENCE: f64 = 0.9;

/// What one iteration concludes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Verdict {
    /// A named effect, to be added to the model.
    Effect {
        /// The effect.
        effect: EffectId,
        /// Confidence in [0, 1].
        #[serde(deserialize_with = "null_as_nan")]
        confidence: f64,
        /// confidence ≥ [`HIGH_CONFIDENCE`].
        high_confidence: bool,
        /// A supported alias of the effect ([`EffectId::is_alias_of`]), which the data cannot tell
        /// from it; the effect's confidence is then at most half the pair's posterior.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        alias: Option<EffectId>,
    },
    /// Two effects explain the data about equally well.
    Ambiguous {
        /// The candidates, best first.
        effects: Vec<EffectId>,
        /// Their posteriors.
        #[serde(deserialize_with = "null_as_nan")]
        posteriors: Vec<f64>,
        /// An experiment that would separate them.
        experiment: String,
    },
    /// Nothing in the library or the generic detectors is significant.
    NoSignificantMissingEffect,
    /// The residual has structure that no named effect explains.
    UnexplainedResidual {
        /// The generic detector that sees it.
        detector: EffectId,
        /// The best (insufficient) named candidate, if any was supported.
        best_named: Option<EffectId>,
        /// Explanation.
        note: String,
    },
    /// The loop stopped at its iteration limit with effects still being added.
    IterationLimit,
}

impl Verdict {
    /// One-line description.
    pub fn describe(&self) -> String {
        match self {
            Verdict::Effect {
                effect,
                confidence,
                alias,
                ..
            } => format!(
                "{} (confidence {:.0} %{})",
                effect.id(),
                100.0 * confidence,
                alias.map_or(String::new(), |a| format!("; or its alias {}", a.id()))
            ),
            Verdict::Ambiguous { effects, .. } => format!(
                "ambiguous {{{}}}",
                effects
                    .iter()
                    .map(|e| e.id())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Verdict::NoSignificantMissingEffect => "no significant missing effect".into(),
            Verdict::UnexplainedResidual { detector, .. } => {
                format!("unexplained residual ({})", detector.id())
            }
            Verdict::IterationLimit => "iteration limit reached".into(),
        }
    }
}

/// The supported named effects of `candidates` (rule 1), in their order.
fn supported(candidates: &[CandidateScore]) -> Vec<&CandidateScore> {
    candidates
        .iter()
        .filter(|c| c.named && c.significant)
        .collect()
}

/// The index in `supported` (sorted, best first) of the answer's runner-up: the best supported
/// effect after the first that is not an alias of it (rule 4; the workflow's `preference_z` is
/// taken against it too).
pub(crate) fn rival(supported: &[&CandidateScore]) -> Option<usize> {
    let top = supported.first()?;
    (1..supported.len()).find(|&i| !top.effect.is_alias_of(supported[i].effect))
}

/// The significant generic detector of largest Δχ², if any.
fn best_generic(candidates: &[CandidateScore]) -> Option<&CandidateScore> {
    candidates
        .iter()
        .filter(|c| !c.named && c.significant)
        .max_by(|a, b| a.delta_chi2.total_cmp(&b.delta_chi2))
}

/// BIC posterior of each of `supported` among them and "nothing missing" (rule 4).
fn posteriors(supported: &[&CandidateScore]) -> Vec<f64> {
    let b0 = supported
        .iter()
        .map(|c| c.delta_bic)
        .fold(f64::MIN, f64::max);
    let weights: Vec<f64> = supported
        .iter()
        .map(|c| ((c.delta_bic - b0) / 2.0).exp())
        .collect();
    let z: f64 = weights.iter().sum::<f64>() + (-b0 / 2.0).exp();
    weights.iter().map(|w| w / z).collect()
}

/// The share of the best significant generic detector's χ² gain that `c` explains (≤ 1; 1 without
/// one).
fn share_explained(c: &CandidateScore, generic: Option<&CandidateScore>) -> f64 {
    generic.map_or(1.0, |g| (c.delta_chi2 / g.delta_chi2.max(1e-12)).min(1.0))
}

/// Rule 4's confidence in `effect` among `candidates`: its BIC posterior among the supported
/// effects and "nothing missing" × its bootstrap inclusion × the share of the generic detectors'
/// gain it explains; 0 when it is not supported.
pub fn confidence_of(candidates: &[CandidateScore], effect: EffectId) -> f64 {
    let supported = supported(candidates);
    let Some(i) = supported.iter().position(|c| c.effect == effect) else {
        return 0.0;
    };
    let c = supported[i];
    posteriors(&supported)[i] * c.bootstrap_inclusion * share_explained(c, best_generic(candidates))
}

/// Decide from candidates sorted by ΔBIC (best first).
pub fn decide(candidates: &[CandidateScore]) -> Verdict {
    let supported = supported(candidates);
    let generic = best_generic(candidates);
    let contradicted = candidates
        .iter()
        .filter(|c| c.named && c.contradicted)
        .max_by(|a, b| a.delta_bic.total_cmp(&b.delta_bic));
    let Some(top) = supported.first() else {
        return match (generic, contradicted) {
            (Some(g), _) => Verdict::UnexplainedResidual {
                detector: g.effect,
                best_named: contradicted.map(|c| c.effect),
                note: format!(
                    "a smooth function of one variable lowers χ² by {:.1} (ΔBIC {:.1}) but no library effect is supported",
                    g.delta_chi2, g.delta_bic
                ),
            },
            (None, Some(c)) => {
                // The residual has structure (the candidate's ΔBIC is significant), but not the
                // candidate's: the best generic detector is reported as where to look.
                let detector = candidates
                    .iter()
                    .filter(|g| !g.named)
                    .max_by(|a, b| a.delta_chi2.total_cmp(&b.delta_chi2))
                    .map_or(c.effect, |g| g.effect);
                let (gain, se) = c
                    .moving
                    .map_or((f64::NAN, f64::NAN), |m| (m.gain, m.gain_se));
                Verdict::UnexplainedResidual {
                    detector,
                    best_named: Some(c.effect),
                    note: format!(
                        "{} lowers χ² by {:.1} (ΔBIC {:.1}), but where both joints move it raises it \
                         (gain {gain:.1} ± {se:.1}): what it fits is near the reversals, where no \
                         library effect explains it",
                        c.effect.id(),
                        c.delta_chi2,
                        c.delta_bic
                    ),
                }
            }
            (None, None) => Verdict::NoSignificantMissingEffect,
        };
    };
    let explained = share_explained(top, generic);
    if explained < MIN_EXPLAINED
        && let Some(g) = generic
    {
        return Verdict::UnexplainedResidual {
            detector: g.effect,
            best_named: Some(top.effect),
            note: format!(
                "the best library effect, {}, explains {:.0} % of what a generic function of the same data explains",
                top.effect.id(),
                100.0 * explained
            ),
        };
    }
    // BIC posteriors among the supported effects and "nothing missing".
    let post = posteriors(&supported);
    let alias = (1..supported.len()).find(|&i| top.effect.is_alias_of(supported[i].effect));
    if let Some(r) = rival(&supported) {
        let unfirm = top.preference_z.is_some_and(|z| z < PREFERENCE_Z);
        if post[r] > AMBIGUOUS_POSTERIOR || unfirm {
            return Verdict::Ambiguous {
                effects: vec![top.effect, supported[r].effect],
                posteriors: vec![post[0], post[r]],
                experiment: top.effect.separating_experiment(supported[r].effect),
            };
        }
    }
    // An alias shares the pair's posterior evenly: the session holds no evidence between them.
    let posterior = alias.map_or(post[0], |a| 0.5 * (post[0] + post[a]));
    let confidence = posterior * top.bootstrap_inclusion * explained;
    Verdict::Effect {
        effect: top.effect,
        confidence,
        high_confidence: confidence >= HIGH_CONFIDENCE,
        alias: alias.map(|a| supported[a].effect),
    }
}

/// The largest Δχ² of the generic detectors among `candidates` (0 without any).
pub fn largest_generic_gain(candidates: &[CandidateScore]) -> f64 {
    candidates
        .iter()
        .filter(|c| !c.named)
        .map(|c| c.delta_chi2)
        .fold(0.0, f64::max)
}

/// Rule 5, on the iteration after a follow-up (an effect added to a model that already had one)
/// joined the model: `generic_before` is the generic detectors' largest Δχ² in the iteration that
/// added it, `verdict` and `candidates` are this iteration's. A missing effect accounts for part
/// of what the detectors find, so once it is in they find less. If this iteration ends in
/// "unexplained residual" and its detector gains more than any did before, the follow-up made
/// structure rather than explaining it: returns that detector and its Δχ² now.
pub fn made_structure(
    generic_before: f64,
    verdict: &Verdict,
    candidates: &[CandidateScore],
) -> Option<(EffectId, f64)> {
    let Verdict::UnexplainedResidual { detector, .. } = verdict else {
        return None;
    };
    let now = candidates
        .iter()
        .find(|c| c.effect == *detector)?
        .delta_chi2;
    (now > generic_before).then_some((*detector, now))
}

#[cfg(test)]
/// A candidate with ΔBIC from Δχ² at `k` parameters over 30 000 samples, every check passed
/// (for the tests of this module and of `ambiguity`).
pub(crate) fn test_candidate(
    effect: EffectId,
    delta_chi2: f64,
    k: usize,
    significant: bool,
) -> CandidateScore {
    let n: f64 = 30_000.0;
    CandidateScore {
        effect,
        name: effect.info().name.into(),
        named: effect.is_named(),
        grid: None,
        parameters: vec![],
        k,
        delta_chi2,
        delta_bic: delta_chi2 - k as f64 * n.ln(),
        delta_aicc: delta_chi2 - 2.0 * k as f64,
        threshold: 10.0,
        heldout_delta_chi2: 1.0,
        heldout_gain: 0.9,
        bootstrap_inclusion: 1.0,
        collinearity: 0.0,
        z: 50.0,
        plausible: true,
        plausibility_note: String::new(),
        significant,
        coulomb_vs_rad_s: None,
        preference_z: None,
        moving: None,
        contradicted: false,
    }
}

#[cfg(test)]
mod tests {
    use super::test_candidate as cand;
    use super::*;

    /// The detector and the best partial candidate of an "unexplained residual" verdict.
    fn unexplained(v: &Verdict) -> (EffectId, Option<EffectId>) {
        match v {
            Verdict::UnexplainedResidual {
                detector,
                best_named,
                ..
            } => (*detector, *best_named),
            other => panic!("not an unexplained residual: {other:?}"),
        }
    }

    fn sorted(mut v: Vec<CandidateScore>) -> Vec<CandidateScore> {
        v.sort_by(|a, b| b.delta_bic.total_cmp(&a.delta_bic));
        v
    }

    #[test]
    fn nothing_significant_means_no_missing_effect() {
        let c = sorted(vec![
            cand(EffectId::Cogging, 5.0, 3, false),
            cand(EffectId::ResidualVsKneeAngle, 20.0, 14, false),
        ]);
        assert_eq!(decide(&c), Verdict::NoSignificantMissingEffect);
    }

    #[test]
    fn a_clear_winner_is_named_with_high_confidence() {
        let c = sorted(vec![
            cand(EffectId::CurrentOffset, 5000.0, 1, true),
            cand(EffectId::KneeSpring, 4000.0, 2, true),
            cand(EffectId::ResidualVsKneeAngle, 5010.0, 14, true),
        ]);
        match decide(&c) {
            Verdict::Effect {
                effect,
                confidence,
                high_confidence,
                alias,
            } => {
                assert_eq!(effect, EffectId::CurrentOffset);
                assert!(confidence > 0.99 && high_confidence);
                assert_eq!(alias, None);
            }
            v => panic!("{v:?}"),
        }
    }

    #[test]
    fn two_close_candidates_are_ambiguous_with_an_experiment() {
        let c = sorted(vec![
            cand(EffectId::KneeSpring, 3000.0, 1, true),
            cand(EffectId::CurrentOffset, 2999.0, 1, true),
        ]);
        match decide(&c) {
            Verdict::Ambiguous {
                effects,
                experiment,
                ..
            } => {
                assert_eq!(effects, vec![EffectId::KneeSpring, EffectId::CurrentOffset]);
                assert!(experiment.contains("drive disabled"), "{experiment}");
            }
            v => panic!("{v:?}"),
        }
    }

    #[test]
    fn an_alias_is_named_beside_the_answer_and_halves_its_confidence() {
        // ΔBIC decisive for the offset (the friction law's shape near the reversals), and the
        // lead firm: still the data cannot choose between aliases.
        let c = sorted(vec![
            cand(EffectId::CurrentOffset, 9000.0, 1, true),
            cand(EffectId::AsymmetricCoulomb, 3000.0, 1, true),
        ]);
        let Verdict::Effect {
            effect,
            confidence,
            high_confidence,
            alias,
        } = decide(&c)
        else {
            panic!("not a named effect");
        };
        assert_eq!(effect, EffectId::CurrentOffset);
        assert_eq!(alias, Some(EffectId::AsymmetricCoulomb));
        assert!((confidence - 0.5).abs() < 0.01, "{confidence}");
        assert!(!high_confidence);
        // Even when their lead is not firm, aliases are no ambiguity.
        let mut c = sorted(vec![
            cand(EffectId::AsymmetricCoulomb, 3000.0, 1, true),
            cand(EffectId::CurrentOffset, 2999.0, 1, true),
        ]);
        c[0].preference_z = Some(0.3);
        assert!(matches!(
            decide(&c),
            Verdict::Effect {
                effect: EffectId::AsymmetricCoulomb,
                alias: Some(EffectId::CurrentOffset),
                ..
            }
        ));
    }

    #[test]
    fn beside_an_alias_the_runner_up_is_the_best_effect_that_is_not_one() {
        let c = sorted(vec![
            cand(EffectId::CurrentOffset, 3000.0, 1, true),
            cand(EffectId::AsymmetricCoulomb, 2999.5, 1, true),
            cand(EffectId::KneeSpring, 2999.0, 1, true),
        ]);
        match decide(&c) {
            Verdict::Ambiguous {
                effects,
                posteriors,
                ..
            } => {
                assert_eq!(effects, vec![EffectId::CurrentOffset, EffectId::KneeSpring]);
                assert!(posteriors[1] > AMBIGUOUS_POSTERIOR, "{posteriors:?}");
            }
            v => panic!("{v:?}"),
        }
    }

    #[test]
    fn a_lead_that_is_not_firm_across_the_session_is_ambiguous() {
        let mut a = cand(EffectId::CurrentOffset, 3040.0, 1, true);
        let b = cand(EffectId::KneeSpring, 3000.0, 1, true);
        // Decisive by BIC alone (posterior of b ≈ e⁻²⁰) ...
        assert!(matches!(
            decide(&sorted(vec![a.clone(), b.clone()])),
            Verdict::Effect { .. }
        ));
        // ... but the 40 of χ² are within 1.5 standard errors over the session's blocks.
        a.preference_z = Some(1.5);
        match decide(&sorted(vec![a.clone(), b.clone()])) {
            Verdict::Ambiguous { effects, .. } => {
                assert_eq!(effects, vec![EffectId::CurrentOffset, EffectId::KneeSpring])
            }
            v => panic!("{v:?}"),
        }
        a.preference_z = Some(6.0);
        assert!(matches!(
            decide(&sorted(vec![a, b])),
            Verdict::Effect { .. }
        ));
    }

    #[test]
    fn a_named_effect_explaining_little_of_a_generic_gain_is_unexplained() {
        let c = sorted(vec![
            cand(EffectId::StribeckFriction, 800.0, 2, true),
            cand(EffectId::ResidualVsKneeVelocity, 5000.0, 15, true),
        ]);
        assert_eq!(
            unexplained(&decide(&c)),
            (
                EffectId::ResidualVsKneeVelocity,
                Some(EffectId::StribeckFriction)
            )
        );
    }

    #[test]
    fn a_named_effect_contradicted_where_the_joints_move_is_an_unexplained_residual() {
        let mut c = cand(EffectId::Cogging, 200.0, 3, false);
        c.contradicted = true;
        let v = decide(&sorted(vec![
            c,
            cand(EffectId::ResidualVsKneeVelocity, 30.0, 14, false),
        ]));
        assert_eq!(
            unexplained(&v),
            (EffectId::ResidualVsKneeVelocity, Some(EffectId::Cogging))
        );
        // Without it the same candidates say nothing is missing.
        let v = decide(&sorted(vec![
            cand(EffectId::Cogging, 200.0, 3, false),
            cand(EffectId::ResidualVsKneeVelocity, 30.0, 14, false),
        ]));
        assert_eq!(v, Verdict::NoSignificantMissingEffect);
    }

    #[test]
    fn a_follow_up_after_which_the_detectors_find_more_made_structure() {
        let before = sorted(vec![
            cand(EffectId::RotorInertia, 1000.0, 1, true),
            cand(EffectId::ResidualVsKneeAngle, 1600.0, 14, true),
            cand(EffectId::ResidualVsKneeVelocity, 1300.0, 15, true),
        ]);
        let generic = largest_generic_gain(&before);
        assert_eq!(generic, 1600.0);
        let after = |gain: f64| {
            sorted(vec![
                cand(EffectId::Cogging, 5.0, 3, false),
                cand(EffectId::ResidualVsKneeVelocity, gain, 15, true),
            ])
        };
        // The detector finds more than before the follow-up: it made structure.
        let rose = after(3000.0);
        assert_eq!(
            made_structure(generic, &decide(&rose), &rose),
            Some((EffectId::ResidualVsKneeVelocity, 3000.0))
        );
        // It finds less: the follow-up explained part of what was there.
        let fell = after(900.0);
        assert!(matches!(decide(&fell), Verdict::UnexplainedResidual { .. }));
        assert_eq!(made_structure(generic, &decide(&fell), &fell), None);
        // Nothing left to find: no judgement.
        let clean = sorted(vec![cand(
            EffectId::ResidualVsKneeVelocity,
            3000.0,
            15,
            false,
        )]);
        assert_eq!(decide(&clean), Verdict::NoSignificantMissingEffect);
        assert_eq!(made_structure(generic, &decide(&clean), &clean), None);
    }

    #[test]
    fn only_a_generic_detector_means_unexplained() {
        let c = sorted(vec![
            cand(EffectId::Cogging, 5.0, 3, false),
            cand(EffectId::ResidualVsKneeVelocity, 900.0, 15, true),
        ]);
        assert!(matches!(
            decide(&c),
            Verdict::UnexplainedResidual {
                best_named: None,
                ..
            }
        ));
    }

    #[test]
    fn bootstrap_doubt_lowers_the_confidence() {
        let mut a = cand(EffectId::Cogging, 300.0, 3, true);
        a.bootstrap_inclusion = 0.6;
        match decide(&[a]) {
            Verdict::Effect {
                confidence,
                high_confidence,
                ..
            } => {
                assert!((confidence - 0.6).abs() < 0.01, "{confidence}");
                assert!(!high_confidence);
            }
            v => panic!("{v:?}"),
        }
    }
}
