//! Settling an ambiguity by asking each effect whether it is still needed once the other is in.
//!
//! The decision ([`super::decide`], rule 4) calls two supported effects ambiguous when neither
//! leads the other firmly across the session. That has two causes with opposite answers:
//! - the two fit the *same* part of the residual (a current offset and an asymmetric Coulomb level
//!   under a sign-like law are one constant wherever the knee moves): whichever is added, the other
//!   is no longer needed, and the data cannot tell them apart;
//! - the two fit *different* parts and both are there (a knee spring and an IMU delay hidden
//!   together): each explains much of the residual alone, by unrelated routes, so their lead over
//!   each other varies from block to block, but each is still needed with the other in the model.
//!
//! The test tells them apart the way nested models are compared (a "type II" test): for each of
//! the two, the other is added to the model as the loop would add it, every candidate is scored
//! again, and the effect is *needed* when it is supported there by the same rules as any candidate
//! (rule 1: ΔBIC threshold, |θ|/σ, held-out χ², not contradicted where both joints move). An effect
//! needed given the other is named (the one ranked first when both are); when neither is, the
//! ambiguity stands.

use serde::{Deserialize, Serialize};

use super::decide::{HIGH_CONFIDENCE, Verdict};
use super::evidence::CandidateScore;
use super::fit::{ModelFit, held_out};
use super::json::null_as_nan;
use super::library::{Candidate, EffectId};
use super::workflow::{DiscrepancySettings, join_effect, score_candidates};
use crate::identify::{IdentifyError, Prepared};

/// One effect of an ambiguous pair, scored in the model that holds the other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GivenOther {
    /// The effect tested.
    pub effect: EffectId,
    /// The effect added to the model first.
    pub given: EffectId,
    /// Supported there (decision rule 1).
    pub needed: bool,
    /// Its ΔBIC there.
    #[serde(deserialize_with = "null_as_nan")]
    pub delta_bic: f64,
    /// Its calibrated ΔBIC threshold.
    #[serde(deserialize_with = "null_as_nan")]
    pub threshold: f64,
    /// |θ|/σ of its main parameter there.
    #[serde(deserialize_with = "null_as_nan")]
    pub z: f64,
    /// Confidence that it is needed given the other: BIC posterior against "not needed" ×
    /// bootstrap inclusion × share of the generic detectors' gain it explains (≤ 1), as rule 4
    /// computes it.
    #[serde(deserialize_with = "null_as_nan")]
    pub confidence: f64,
}

/// The test of one ambiguous pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AmbiguityTest {
    /// The verdict before the test (an ambiguity).
    pub ambiguous: Verdict,
    /// Each of the two, given the other (the first-ranked effect first).
    pub given_other: Vec<GivenOther>,
}

impl AmbiguityTest {
    /// The verdict after the test: the first effect needed given the other, else the ambiguity.
    pub fn verdict(&self) -> Verdict {
        self.given_other.iter().find(|g| g.needed).map_or_else(
            || self.ambiguous.clone(),
            |g| Verdict::Effect {
                effect: g.effect,
                confidence: g.confidence,
                high_confidence: g.confidence >= HIGH_CONFIDENCE,
            },
        )
    }
}

/// Score `x` in the model `model` + `y` (`y` fitted as the loop adds an effect, with the grid
/// setting it had among `candidates`).
fn given_other(
    (pd, pvd): (&Prepared, &Prepared),
    s: &DiscrepancySettings,
    model: &ModelFit,
    candidates: &[CandidateScore],
    (x, y): (EffectId, EffectId),
    seed: u64,
) -> Result<GivenOther, IdentifyError> {
    let setting = candidates
        .iter()
        .find(|c| c.effect == y)
        .and_then(|c| c.grid.as_ref().map(|g| g.1));
    let mut list = model.effects.clone();
    list.push(Candidate { effect: y, setting });
    let joined = join_effect(pd, pvd, &s.latent, model, &list)?;
    let held = held_out(&joined.pvd, &s.latent, &joined.fitted)?;
    let scores = score_candidates(&joined.pd, &joined.pvd, s, &joined.fitted, &held, seed)?;
    let generic = scores
        .iter()
        .filter(|c| !c.named && c.significant)
        .map(|c| c.delta_chi2)
        .fold(0.0, f64::max);
    let Some(c) = scores.iter().find(|c| c.effect == x) else {
        return Ok(GivenOther {
            effect: x,
            given: y,
            needed: false,
            delta_bic: f64::NAN,
            threshold: f64::NAN,
            z: f64::NAN,
            confidence: 0.0,
        });
    };
    let posterior = 1.0 / (1.0 + (-c.delta_bic / 2.0).exp());
    let explained = if generic > 0.0 {
        (c.delta_chi2 / generic).min(1.0)
    } else {
        1.0
    };
    Ok(GivenOther {
        effect: x,
        given: y,
        needed: c.named && c.significant,
        delta_bic: c.delta_bic,
        threshold: c.threshold,
        z: c.z,
        confidence: posterior * c.bootstrap_inclusion * explained,
    })
}

/// Test the ambiguity `verdict` (two effects) of an iteration with `candidates` on the model
/// `model`; `None` when `verdict` is no ambiguity of two.
pub fn test_ambiguity(
    data: (&Prepared, &Prepared),
    s: &DiscrepancySettings,
    model: &ModelFit,
    candidates: &[CandidateScore],
    verdict: &Verdict,
    seed: u64,
) -> Result<Option<AmbiguityTest>, IdentifyError> {
    let Verdict::Ambiguous { effects, .. } = verdict else {
        return Ok(None);
    };
    let [a, b] = effects[..] else {
        return Ok(None);
    };
    let given_other = vec![
        given_other(data, s, model, candidates, (a, b), seed)?,
        given_other(data, s, model, candidates, (b, a), seed.wrapping_add(1))?,
    ];
    Ok(Some(AmbiguityTest {
        ambiguous: verdict.clone(),
        given_other,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn given(effect: EffectId, other: EffectId, needed: bool, confidence: f64) -> GivenOther {
        GivenOther {
            effect,
            given: other,
            needed,
            delta_bic: 100.0,
            threshold: 10.0,
            z: 10.0,
            confidence,
        }
    }

    fn test_of(a_needed: bool, b_needed: bool) -> AmbiguityTest {
        use EffectId::{CurrentOffset, KneeSpring};
        AmbiguityTest {
            ambiguous: Verdict::Ambiguous {
                effects: vec![KneeSpring, CurrentOffset],
                posteriors: vec![0.6, 0.4],
                experiment: String::new(),
            },
            given_other: vec![
                given(KneeSpring, CurrentOffset, a_needed, 0.95),
                given(CurrentOffset, KneeSpring, b_needed, 0.5),
            ],
        }
    }

    fn named(v: &Verdict) -> Option<(EffectId, bool)> {
        match v {
            Verdict::Effect {
                effect,
                high_confidence,
                ..
            } => Some((*effect, *high_confidence)),
            _ => None,
        }
    }

    #[test]
    fn both_needed_names_the_first_ranked() {
        assert_eq!(
            named(&test_of(true, true).verdict()),
            Some((EffectId::KneeSpring, true))
        );
    }

    #[test]
    fn only_the_second_needed_names_it_with_its_own_confidence() {
        assert_eq!(
            named(&test_of(false, true).verdict()),
            Some((EffectId::CurrentOffset, false))
        );
    }

    #[test]
    fn neither_needed_keeps_the_ambiguity() {
        let t = test_of(false, false);
        assert_eq!(t.verdict(), t.ambiguous);
    }
}
