//! Shipped experiments load and pass the pre-flight check on the default rig; experiments that would break
//! a limit are refused with a message naming the quantity and the config key; bad files name the key.

use std::path::PathBuf;

use leg_daemon::experiment::ExperimentSpec;
use leg_daemon::experiment::preflight::{PreflightError, check, predict};
use leg_estimator::RigConfig;

fn experiments_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/experiments")
}

#[test]
fn shipped_experiments_pass_preflight() {
    let rig = RigConfig::default();
    let mut n = 0;
    for entry in std::fs::read_dir(experiments_dir()).expect("configs/experiments") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let spec = ExperimentSpec::load(&path).unwrap_or_else(|e| panic!("{e}"));
            let p = check(&spec, &rig).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            eprintln!(
                "{}: |τ| ≤ {:.2} N·m, q2 ∈ [{:.2}, {:.2}] rad, |q̇2| ≤ {:.2} rad/s, |q1| ≤ {:.2} rad",
                spec.name,
                p.max_torque_nm,
                p.knee_range_rad[0],
                p.knee_range_rad[1],
                p.max_knee_speed_rad_s,
                p.max_pivot_angle_rad
            );
            assert!(
                p.knee_range_rad[1] - p.knee_range_rad[0] > 0.2,
                "{}: the experiment must move the knee",
                spec.name
            );
            n += 1;
        }
    }
    assert!(n >= 4, "expected the shipped experiments, found {n}");
}

#[test]
fn too_strong_excitation_is_refused_naming_the_limit() {
    let rig = RigConfig::default();
    let spec = ExperimentSpec::from_toml_str(
        "name='violent'\nduration_s=10\nramp_s=0.5\nmode='torque'\n[excitation]\nkind='multisine'\ncomponents=[{freq_hz=1.2, amplitude=2.5}]\n",
        "violent.toml",
    )
    .expect("spec parses");
    let err = check(&spec, &rig).expect_err("must be refused");
    let msg = err.to_string();
    assert!(matches!(err, PreflightError::Refused { .. }));
    assert!(
        msg.starts_with("experiment `violent` refused: predicted knee"),
        "{msg}"
    );
    assert!(msg.contains("limits.knee_"), "{msg}");
    // A torque request beyond the limit is caught even when the motion would stay inside.
    let spec = ExperimentSpec::from_toml_str(
        "name='strong'\nduration_s=2\nmode='torque'\n[excitation]\nkind='steps'\nlevels=[0.0, 3.5]\nstep_s=1.0\ntransition_s=0.0\n",
        "strong.toml",
    )
    .expect("spec parses");
    let p = predict(&spec, &rig).expect("prediction");
    assert!(
        p.violations
            .iter()
            .any(|v| v.key == "limits.knee_torque_nm" && (v.value - 3.5).abs() < 1e-12),
        "{p:?}"
    );
}

#[test]
fn position_mode_tracks_its_reference_in_preflight() {
    let rig = RigConfig::default();
    let spec = ExperimentSpec::load(&experiments_dir().join("steps-position.toml")).expect("spec");
    let p = check(&spec, &rig).expect("safe");
    // Steps reach ±0.6 rad: the tracked knee must get close to the extreme levels.
    assert!(
        p.knee_range_rad[1] > 0.5 && p.knee_range_rad[0] < -0.4,
        "{:?}",
        p.knee_range_rad
    );
}

#[test]
fn bad_experiment_files_name_the_key() {
    let e = ExperimentSpec::from_toml_str("name='x'\nduration_s=-1\nmode='torque'\n[excitation]\nkind='chirp'\nf0_hz=1\nf1_hz=2\namplitude=0.1\n", "e.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("e.toml: key `duration_s`"), "{e}");
    let e = ExperimentSpec::from_toml_str("name='x'\nduration_s=1\nmode='speed'\n[excitation]\nkind='chirp'\nf0_hz=1\nf1_hz=2\namplitude=0.1\n", "e.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("key `mode`"), "{e}");
    let e = ExperimentSpec::from_toml_str("name='x'\nduration_s=1\nmode='torque'\n[excitation]\nkind='fourier'\nbase_freq_hz=1\na=[1,2]\nb=[1]\n", "e.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("excitation.b"), "{e}");
}

#[test]
fn designed_excitation_is_feasible_and_better_conditioned_than_a_single_harmonic() {
    use leg_daemon::experiment::design::{Criterion, DesignOptions, design};
    let rig = RigConfig::default();
    let o = DesignOptions {
        harmonics: 3,
        base_freq_hz: 0.2,
        duration_s: 10.0,
        ramp_s: 1.0,
        limit_margin: 0.8,
        criterion: Criterion::Condition,
        evaluations: 40,
        seed: 3,
    };
    let d = design(&o, &rig).expect("design");
    check(&d.spec, &rig).expect("designed experiment passes pre-flight");
    assert!(d.condition.is_finite() && d.condition >= 1.0);
    assert!(d.evaluations <= 40);
    // A single-harmonic reference excites the friction and gravity columns poorly.
    let single = design(
        &DesignOptions {
            harmonics: 1,
            evaluations: 10,
            ..o
        },
        &rig,
    )
    .expect("design");
    assert!(
        d.condition < single.condition,
        "3 harmonics {} vs 1 harmonic {}",
        d.condition,
        single.condition
    );
}
