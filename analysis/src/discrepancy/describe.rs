//! How `leg discrepancy` words candidates, verdicts and models, in its printed summary and its HTML
//! report alike.

use leg_estimator::discrepancy::Verdict;
use leg_estimator::discrepancy::ambiguity::AmbiguityTest;
use leg_estimator::discrepancy::evidence::{CandidateScore, Parameter};

/// The parameter that best summarizes a candidate: a derived amplitude when there is one (cogging),
/// else the first linear parameter.
pub fn main_parameter(c: &CandidateScore) -> Option<&Parameter> {
    c.parameters
        .iter()
        .find(|p| p.name.contains("amplitude"))
        .or(c.parameters.first())
}

/// `value ± σ` with σ omitted when it is not finite.
pub fn value_sigma(p: &Parameter) -> String {
    if p.sigma.is_finite() {
        format!("{:.5} ± {:.5}", p.value, p.sigma)
    } else {
        format!("{:.5}", p.value)
    }
}

/// One line describing a verdict, with its details (experiment, note).
pub fn verdict_detail(v: &Verdict) -> String {
    match v {
        Verdict::Effect {
            effect,
            high_confidence,
            alias,
            ..
        } => format!(
            "{}{}{}",
            v.describe(),
            if *high_confidence {
                ", high confidence"
            } else {
                ""
            },
            alias.map_or(String::new(), |a| format!(
                "; the two are one torque wherever the knee moves, to separate them: {}",
                effect.separating_experiment(a)
            ))
        ),
        Verdict::Ambiguous {
            posteriors,
            experiment,
            ..
        } => format!(
            "{} (posteriors {}); to separate them: {experiment}",
            v.describe(),
            posteriors
                .iter()
                .map(|p| format!("{p:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Verdict::UnexplainedResidual { note, .. } => format!("{}: {note}", v.describe()),
        _ => v.describe(),
    }
}

/// How an ambiguity was tested: each effect given the other, and what that settled.
pub fn ambiguity_detail(t: &AmbiguityTest) -> String {
    let parts: Vec<String> = t
        .given_other
        .iter()
        .map(|g| {
            format!(
                "given {}, {} is {}needed (ΔBIC {:.1} against {:.1}, |θ|/σ {:.1}, confidence {:.2})",
                g.given.id(),
                g.effect.id(),
                if g.needed { "" } else { "not " },
                g.delta_bic,
                g.threshold,
                g.z,
                g.confidence
            )
        })
        .collect();
    format!("{}: {}", t.ambiguous.describe(), parts.join("; "))
}

/// The effects of a model as text.
pub fn model_text(model: &[leg_estimator::discrepancy::EffectId]) -> String {
    if model.is_empty() {
        "baseline".into()
    } else {
        format!(
            "baseline + {}",
            model.iter().map(|e| e.id()).collect::<Vec<_>>().join(" + ")
        )
    }
}
