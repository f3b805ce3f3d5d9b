//! The discrepancy workflow on sessions from an independent simulator: the Python `mujoco` leg of
//! tests/python/mujoco_leg_session.py with an effect hidden in MuJoCo's own terms — joint `armature`
//! on the knee (a reflected rotor inertia) or joint `stiffness` (a knee spring) — or none. The Rust
//! side reads only the interchange CSV, identifies with the effect-free rig, and must name the
//! effect MuJoCo simulated (or nothing), with a fitted size close to MuJoCo's.

use leg_estimator::RigConfig;
use leg_estimator::discrepancy::study::prep_for;
use leg_estimator::discrepancy::workflow::{DiscrepancyReport, DiscrepancySettings, run};
use leg_estimator::discrepancy::{EffectId, Verdict};
use leg_estimator::identify::{Dataset, Prepared};

fn mujoco_session(extra: serde_json::Value, seed: u64) -> DiscrepancyReport {
    let rig = RigConfig::default();
    let rows = leg_tests::mujoco_leg_session(&rig, 24.0, seed, extra);
    let ds = Dataset::from_rows(&rows, &rig).expect("dataset");
    let (id, val) = ds.split(0.7);
    let prep = prep_for(&rig);
    let p = Prepared::new(&id, &prep).expect("prepare");
    let pv = Prepared::new(&val, &prep).expect("prepare validation");
    let mut s = DiscrepancySettings {
        diagnostics: false,
        ..DiscrepancySettings::default()
    };
    s.validate.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
    let rep = run(&p, &pv, &s).expect("workflow");
    eprintln!("{}", rep.conclusion);
    rep
}

fn first_named(rep: &DiscrepancyReport) -> Option<(EffectId, f64)> {
    rep.effects.first().map(|e| {
        let v = e.parameters.first().map_or(f64::NAN, |p| p.value);
        (e.effect, v)
    })
}

#[test]
fn mujoco_knee_armature_is_named_rotor_inertia() {
    let j = 0.003;
    let rep = mujoco_session(serde_json::json!({ "knee_armature": j }), 11);
    let (e, v) = first_named(&rep).expect("an effect is named");
    assert_eq!(e, EffectId::RotorInertia, "{}", rep.conclusion);
    assert!(
        (v - j).abs() < 0.15 * j,
        "fitted J = {v}, MuJoCo armature {j}"
    );
    assert!(rep.gaps.gap.reduction_percent > 50.0, "{}", rep.conclusion);
}

#[test]
fn mujoco_knee_stiffness_is_named_knee_spring() {
    let k = 0.3;
    let rep = mujoco_session(serde_json::json!({ "knee_stiffness": k }), 12);
    let (e, v) = first_named(&rep).expect("an effect is named");
    assert_eq!(e, EffectId::KneeSpring, "{}", rep.conclusion);
    assert!(
        (v - k).abs() < 0.1 * k,
        "fitted k = {v}, MuJoCo stiffness {k}"
    );
    assert!(rep.gaps.gap.reduction_percent > 50.0, "{}", rep.conclusion);
}

#[test]
fn mujoco_session_without_hidden_effect_names_nothing() {
    let rep = mujoco_session(serde_json::json!({}), 13);
    assert!(rep.effects.is_empty(), "{}", rep.conclusion);
    assert_eq!(rep.final_verdict, Verdict::NoSignificantMissingEffect);
}
