//! Settling an ambiguity by asking each effect whether it is still needed once the other is in.
//!
//! The decision ([`super::decide`], rule 4) calls two supported effects ambiguous when neither
//! leads the other firmly across the session. That has two causes with opposite answers:
//! - the two fit the *same* part of the residual (a current offset and a knee spring's preload,
//!   on a session whose knee angle hardly varies): whichever is added, the other is no longer
//!   needed, and the data cannot tell them apart (a pair that is one torque wherever the knee
//!   moves, an *alias*, never gets here: [`EffectId::is_alias_of`], decision rule 4);
//! - the two fit *different* parts and both are there (a knee spring and an IMU delay hidden
//!   together): each explains much of the residual alone, by unrelated routes, so their lead over
//!   each other varies from block to block, but each is still needed with the other in the model.
//!
//! The test tells them apart the way nested models are compared (a "type II" test): for each of
//! the two, the other is added to the model as the loop would add it and every candidate is scored
//! again (the workflow supplies that as a function, so this module holds only the rule), and the
//! effect is *needed* when it is supported there by the same rules as any candidate
//! (rule 1: ΔBIC threshold, |θ|/σ, held-out χ², not contradicted where both joints move). An effect
//! needed given the other is named (the one ranked first when both are); when neither is, the
//! ambiguity stands.

use serde::{Deserialize, Serialize};

use super::decide::{HIGH_CONFIDENCE, Verdict, confidence_of};
use super::evidence::CandidateScore;
use super::json::null_as_nan;
use super::library::EffectId;

/// Offset of the second scoring's bootstrap seed from the first's: `score_candidates` seeds its
/// candidates `seed`, `seed` + 1, … (and their re-scorings from `seed` + 100), so the two scorings
/// share no stream.
pub const SECOND_SEED_OFFSET: u64 = 250;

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
    /// Confidence that it is needed given the other: rule 4's confidence in it among the
    /// candidates scored in the model that holds the other ([`confidence_of`]: its BIC posterior
    /// among the effects supported there and "nothing missing" × its bootstrap inclusion × the
    /// share of the generic detectors' gain it explains); 0 when it is not supported there.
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
    /// When each of the two was needed given the other, the one that is not `answer`, with its
    /// confidence: the effect to add should `answer` not stay physical in the model it joins (the
    /// workflow's step 5), as the evidence for it did not rest on `answer`. None otherwise.
    pub fn fallback(&self, answer: EffectId) -> Option<(EffectId, f64)> {
        let all_needed = self.given_other.iter().all(|g| g.needed);
        self.given_other
            .iter()
            .find(|g| all_needed && g.effect != answer)
            .map(|g| (g.effect, g.confidence))
    }

    /// The verdict after the test: the first effect needed given the other, else the ambiguity.
    pub fn verdict(&self) -> Verdict {
        self.given_other.iter().find(|g| g.needed).map_or_else(
            || self.ambiguous.clone(),
            |g| Verdict::Effect {
                effect: g.effect,
                confidence: g.confidence,
                high_confidence: g.confidence >= HIGH_CONFIDENCE,
                alias: None,
            },
        )
    }
}

/// How `x` fares among `scores`, the candidates scored in the model that holds `y`.
fn given_other(scores: &[CandidateScore], (x, y): (EffectId, EffectId)) -> GivenOther {
    let Some(c) = scores.iter().find(|c| c.effect == x) else {
        return GivenOther {
            effect: x,
            given: y,
            needed: false,
            delta_bic: f64::NAN,
            threshold: f64::NAN,
            z: f64::NAN,
            confidence: 0.0,
        };
    };
    GivenOther {
        effect: x,
        given: y,
        needed: c.named && c.significant,
        delta_bic: c.delta_bic,
        threshold: c.threshold,
        z: c.z,
        confidence: confidence_of(scores, x),
    }
}

/// Test the ambiguity `verdict` (two effects); `None` when `verdict` is no ambiguity of two.
/// `score_given(y, seed)` adds `y` to the model the candidates were scored on, as the loop adds an
/// effect, and scores every candidate again with bootstrap seed `seed` (`seed` for the first,
/// `seed` + [`SECOND_SEED_OFFSET`] for the second).
pub fn settle_ambiguity<E>(
    verdict: &Verdict,
    seed: u64,
    mut score_given: impl FnMut(EffectId, u64) -> Result<Vec<CandidateScore>, E>,
) -> Result<Option<AmbiguityTest>, E> {
    let Verdict::Ambiguous { effects, .. } = verdict else {
        return Ok(None);
    };
    let [a, b] = effects[..] else {
        return Ok(None);
    };
    let first = given_other(&score_given(b, seed)?, (a, b));
    let second = given_other(
        &score_given(a, seed.wrapping_add(SECOND_SEED_OFFSET))?,
        (b, a),
    );
    Ok(Some(AmbiguityTest {
        ambiguous: verdict.clone(),
        given_other: vec![first, second],
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discrepancy::decide::test_candidate as cand;

    #[test]
    fn each_effect_is_scored_in_the_model_that_holds_the_other() {
        use EffectId::{CurrentOffset, KneeSpring};
        let verdict = Verdict::Ambiguous {
            effects: vec![KneeSpring, CurrentOffset],
            posteriors: vec![0.6, 0.4],
            experiment: String::new(),
        };
        let mut calls = Vec::new();
        // Given the spring the offset is still supported; given the offset the spring is not.
        let t = settle_ambiguity(&verdict, 7, |y, seed| {
            calls.push((y, seed));
            Ok::<_, ()>(match y {
                KneeSpring => vec![cand(CurrentOffset, 400.0, 1, true)],
                _ => vec![cand(KneeSpring, 12.0, 1, false)],
            })
        })
        .unwrap()
        .unwrap();
        assert_eq!(
            calls,
            [(CurrentOffset, 7), (KneeSpring, 7 + SECOND_SEED_OFFSET)]
        );
        assert!(!t.given_other[0].needed && t.given_other[1].needed);
        assert_eq!(
            t.given_other[1].confidence,
            confidence_of(&[cand(CurrentOffset, 400.0, 1, true)], CurrentOffset)
        );
        assert_eq!(named(&t.verdict()).map(|n| n.0), Some(CurrentOffset));
        // No ambiguity, no test, no scoring.
        let none = settle_ambiguity(&Verdict::NoSignificantMissingEffect, 7, |_, _| {
            Err::<Vec<CandidateScore>, ()>(())
        });
        assert_eq!(none, Ok(None));
    }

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

    #[test]
    fn the_other_effect_is_a_fallback_only_when_both_were_needed() {
        use EffectId::{CurrentOffset, KneeSpring};
        let t = test_of;
        assert_eq!(
            t(true, true).fallback(KneeSpring),
            Some((CurrentOffset, 0.5))
        );
        assert_eq!(
            t(true, true).fallback(CurrentOffset),
            Some((KneeSpring, 0.95))
        );
        assert_eq!(t(true, false).fallback(KneeSpring), None);
        assert_eq!(t(false, true).fallback(CurrentOffset), None);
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
