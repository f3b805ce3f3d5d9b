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
    mujoco_session_split(extra, 24.0, seed, 0.7)
}

fn mujoco_session_split(
    extra: serde_json::Value,
    seconds: f64,
    seed: u64,
    split: f64,
) -> DiscrepancyReport {
    let rig = RigConfig::default();
    let rows = leg_tests::mujoco_leg_session(&rig, seconds, seed, extra);
    let ds = Dataset::from_rows(&rows, &rig).expect("dataset");
    let (id, val) = ds.split(split);
    let prep = prep_for(&rig);
    let p = Prepared::new(&id, &prep).expect("prepare");
    let pv = Prepared::new(&val, &prep.with_knee_cutoff_of(&p)).expect("prepare validation");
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

/// Halves that differ: the leg starts from a pivot angle of 0.6 rad (a transient in the first
/// half) and the second half is driven at 60 % of the torque. The knee torque of the shipped
/// multisine, scaled per half.
fn uneven_halves(seconds: f64) -> serde_json::Value {
    let ex = leg_estimator::excitation::Multisine::default_knee_torque();
    let n = (seconds * 1000.0) as usize;
    let tau: Vec<f64> = (0..n)
        .map(|k| {
            let t = k as f64 / 1000.0;
            let scale = if t < 0.5 * seconds { 1.0 } else { 0.6 };
            scale * ex.value(t, seconds)
        })
        .collect();
    serde_json::json!({ "tau": tau, "q0": [0.6, 0.0] })
}

/// The held-out gap's floor comes from the held-out part itself (the final model's form refitted
/// there), so on a session whose halves differ the gap of a hidden effect is positive and the
/// named effect closes most of it; the clean session of the same design has a gap ≥ 0 that adding
/// nothing leaves as it was. (With the floor taken from the identification part's χ² per sample,
/// as before, that clean session's gap came out at −698.)
#[test]
fn the_held_out_gap_holds_when_the_halves_differ() {
    // A library effect (Stribeck friction) and one outside the library (a quadratic knee drag,
    // which no effect explains, so the final model stays wrong).
    for (hidden, value) in [
        (
            "knee_stribeck",
            serde_json::json!({"excess": 0.06, "v": 0.1}),
        ),
        ("knee_drag", serde_json::json!(0.01)),
    ] {
        let mut extra = uneven_halves(30.0);
        extra[hidden] = value;
        let rep = mujoco_session_split(extra, 30.0, 21, 0.5);
        let g = rep.gaps.gap;
        assert!(
            g.before > rep.gaps.floor_penalty,
            "{hidden}: gap before {} under the floor's penalty {}",
            g.before,
            rep.gaps.floor_penalty
        );
        if hidden == "knee_stribeck" {
            let (e, _) = first_named(&rep).expect("an effect is named");
            assert_eq!(e, EffectId::StribeckFriction, "{}", rep.conclusion);
            assert!(g.reduction_percent >= 50.0, "{}", rep.conclusion);
        }
    }
    let clean = mujoco_session_split(uneven_halves(30.0), 30.0, 22, 0.5);
    assert!(clean.effects.is_empty(), "{}", clean.conclusion);
    let g = clean.gaps.gap;
    // The refit reaches at most the fixed model's held-out χ²: a small tolerance for the solver.
    assert!(
        g.before >= -1e-6 * clean.gaps.floor_penalty.max(1.0),
        "{g:?}"
    );
    assert_eq!(g.before, g.after, "nothing added, nothing changed");
}
