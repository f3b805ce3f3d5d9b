//! Inverse dynamics of the leg model against Pinocchio's RNEA (PyPI `pin`) on the URDF the project writes
//! from the physical parameters. Friction is not part of a URDF, so the comparison uses β with friction
//! zeroed; random states, several parameter sets, agreement within 1e-9 N·m.

use leg_estimator::RigConfig;
use leg_estimator::model::PlanarChain;
use leg_estimator::model::leg::{Leg, LegParams};
use leg_estimator::model::urdf::leg_urdf;
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn param_sets() -> Vec<LegParams> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut sets = vec![RigConfig::default().leg.params()];
    for _ in 0..3 {
        let mut p = sets[0];
        p.l1 *= rng.random_range(0.8..1.2);
        p.lc1 = p.l1 * rng.random_range(0.3..0.6);
        p.m1 *= rng.random_range(0.5..1.5);
        p.i1 *= rng.random_range(0.5..1.5);
        p.lc2 *= rng.random_range(0.7..1.3);
        p.m2 *= rng.random_range(0.5..1.5);
        p.i2 *= rng.random_range(0.5..1.5);
        sets.push(p);
    }
    sets
}

#[test]
fn inverse_dynamics_matches_pinocchio_rnea() {
    let dir = tempfile::tempdir().expect("tempdir");
    let g = 9.81;
    let leg = Leg::new(g);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for (n, mut p) in param_sets().into_iter().enumerate() {
        (
            p.viscous_pivot,
            p.viscous_knee,
            p.coulomb_pivot,
            p.coulomb_knee,
        ) = (0.0, 0.0, 0.0, 0.0);
        let beta = p.beta();
        let urdf = dir.path().join(format!("leg{n}.urdf"));
        std::fs::write(&urdf, leg_urdf(&p, "leg")).expect("write urdf");
        let states: Vec<[f64; 6]> = (0..200)
            .map(|_| {
                [
                    rng.random_range(-3.1..3.1),
                    rng.random_range(-3.1..3.1),
                    rng.random_range(-8.0..8.0),
                    rng.random_range(-12.0..12.0),
                    rng.random_range(-60.0..60.0),
                    rng.random_range(-60.0..60.0),
                ]
            })
            .collect();
        let input = dir.path().join(format!("rnea{n}.json"));
        let doc = serde_json::json!({"urdf": urdf, "g": g, "states": states});
        std::fs::write(&input, doc.to_string()).expect("write input");
        let out =
            leg_tests::run_python("pinocchio_rnea.py", &[input.to_str().expect("utf-8 path")]);
        let v: serde_json::Value = serde_json::from_str(&out).expect("pinocchio output is JSON");
        assert_eq!(v["joints"], serde_json::json!(["pivot", "knee"]));
        let taus = v["tau"].as_array().expect("tau array");
        assert_eq!(taus.len(), states.len());
        let mut worst: f64 = 0.0;
        for (s, t) in states.iter().zip(taus) {
            let ours = leg.inverse_dynamics(
                &beta,
                &Vector2::new(s[0], s[1]),
                &Vector2::new(s[2], s[3]),
                &Vector2::new(s[4], s[5]),
            );
            for i in 0..2 {
                let theirs = t[i].as_f64().expect("number");
                worst = worst.max((ours[i] - theirs).abs());
            }
        }
        eprintln!("parameter set {n}: max |Δτ| = {worst:e}");
        assert!(
            worst < 1e-9,
            "parameter set {n}: max |τ − τ_pinocchio| = {worst:e}"
        );
    }
}
