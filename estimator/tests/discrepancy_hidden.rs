//! The discrepancy workflow on simulated sessions with hidden effects (one seed per case; the
//! ≥ 10-seed study is `leg study discrepancy`, results in docs/discrepancy.md). The workflow sees
//! only the data: the sessions are simulated with the effect switched on and identified with the
//! effect-free rig.

use leg_estimator::RigConfig;
use leg_estimator::discrepancy::EffectId;
use leg_estimator::discrepancy::Verdict;
use leg_estimator::discrepancy::decide::HIGH_CONFIDENCE;
use leg_estimator::discrepancy::study::{Case, Hidden, RunOutcome, StudySettings, run_once};

/// Seed of the suite's sessions (the study uses 5000…, its calibration 90000…).
const SEED: u64 = 731;

fn run(hidden: Vec<Hidden>) -> RunOutcome {
    let rig = RigConfig::load_or_default(None).unwrap();
    let r = run_once(&rig, &Case { hidden }, &StudySettings::default(), SEED);
    assert!(r.error.is_none(), "workflow failed: {:?}", r.error);
    println!(
        "{}: named {:?}, final {}, gap reduction {:.1} %, {:.1} s",
        r.case,
        r.named,
        r.final_verdict.describe(),
        r.gap_reduction_percent,
        r.runtime_s
    );
    r
}

fn names_it_and_closes_the_gap(e: EffectId) {
    let r = run(vec![Hidden::Library(e)]);
    let first = r.named.first().map(|x| x.0);
    assert_eq!(first, Some(e), "top-1 name for hidden {}", e.id());
    assert!(
        r.gap_reduction_percent >= 50.0,
        "held-out gap reduced by only {:.1} %",
        r.gap_reduction_percent
    );
}

macro_rules! hidden_effect_tests {
    ($($name:ident => $effect:expr),* $(,)?) => {
        $(
            #[test]
            fn $name() {
                names_it_and_closes_the_gap($effect);
            }
        )*
    };
}

hidden_effect_tests! {
    hidden_stribeck_friction_is_named => EffectId::StribeckFriction,
    hidden_asymmetric_coulomb_is_named => EffectId::AsymmetricCoulomb,
    hidden_cogging_is_named => EffectId::Cogging,
    hidden_knee_spring_is_named => EffectId::KneeSpring,
    hidden_rotor_inertia_is_named => EffectId::RotorInertia,
    hidden_backlash_is_named => EffectId::Backlash,
    hidden_imu_delay_is_named => EffectId::ImuDelay,
    hidden_gyro_bias_is_named => EffectId::GyroBias,
    hidden_accel_misalignment_is_named => EffectId::AccelMisalignment,
    hidden_current_offset_is_named => EffectId::CurrentOffset,
}

#[test]
fn clean_session_has_no_significant_missing_effect() {
    let r = run(vec![]);
    assert!(r.named.is_empty(), "named {:?} on a clean session", r.named);
    assert_eq!(r.final_verdict, Verdict::NoSignificantMissingEffect);
}

#[test]
fn two_hidden_effects_are_both_named_within_two_iterations() {
    let truth = [EffectId::Cogging, EffectId::GyroBias];
    let r = run(truth.iter().map(|e| Hidden::Library(*e)).collect());
    let first_two: Vec<EffectId> = r.named.iter().take(2).map(|x| x.0).collect();
    for t in truth {
        assert!(first_two.contains(&t), "{} not among {first_two:?}", t.id());
    }
}

#[test]
fn out_of_library_drag_is_never_named_with_high_confidence() {
    let r = run(vec![Hidden::QuadraticDrag]);
    for (e, c) in &r.named {
        assert!(
            *c < HIGH_CONFIDENCE,
            "{} named with confidence {c:.2} for an effect outside the library",
            e.id()
        );
    }
    assert!(
        matches!(r.final_verdict, Verdict::UnexplainedResidual { .. }),
        "the drag leaves an unexplained residual, got {}",
        r.final_verdict.describe()
    );
}

/// The study as `leg discrepancy` runs by default (the baseline's Coulomb width chosen from each
/// session): a clean session stays clean and a hidden Stribeck friction is still named first.
#[test]
fn with_the_coulomb_width_chosen_from_the_session_stribeck_is_named_and_clean_stays_clean() {
    let rig = RigConfig::load_or_default(None).unwrap();
    let s = StudySettings {
        choose_coulomb: true,
        ..StudySettings::default()
    };
    let clean = run_once(&rig, &Case { hidden: vec![] }, &s, SEED);
    assert!(clean.error.is_none(), "{:?}", clean.error);
    assert!(clean.named.is_empty(), "clean: named {:?}", clean.named);
    assert_eq!(clean.final_verdict, Verdict::NoSignificantMissingEffect);
    let hidden = vec![Hidden::Library(EffectId::StribeckFriction)];
    let r = run_once(&rig, &Case { hidden }, &s, SEED);
    assert!(r.error.is_none(), "{:?}", r.error);
    assert_eq!(
        r.named.first().map(|x| x.0),
        Some(EffectId::StribeckFriction),
        "{:?}",
        r.named
    );
    assert!(
        r.gap_reduction_percent >= 50.0,
        "{}",
        r.gap_reduction_percent
    );
}
