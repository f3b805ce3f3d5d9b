//! The identification's regressor and consistency check against the model crate.

use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::identify::regressor::{Sample, d_torque_d_pivot, dot, rows};
use leg_estimator::identify::{Consistency, Dataset, PrepSettings, Prepared};
use leg_estimator::model::PlanarChain;
use leg_estimator::model::leg::{Beta, Leg};
use nalgebra::Vector2;
use proptest::prelude::*;

fn sample(q: [f64; 2], qd: [f64; 2], qdd: [f64; 2]) -> Sample {
    Sample {
        s1: q[0].sin(),
        c1: q[0].cos(),
        qd1: qd[0],
        qdd1: qdd[0],
        q2: q[1],
        qd2: qd[1],
        qdd2: qdd[1],
    }
}

proptest! {
    #[test]
    fn rows_equal_the_model_regressor(
        q1 in -1.5f64..1.5, q2 in -1.6f64..1.6, v1 in -5.0f64..5.0, v2 in -8.0f64..8.0,
        a1 in -30.0f64..30.0, a2 in -50.0f64..50.0,
    ) {
        let leg = Leg::new(9.81);
        let z = leg.regressor(&Vector2::new(q1, q2), &Vector2::new(v1, v2), &Vector2::new(a1, a2));
        let (p, k) = rows(&sample([q1, q2], [v1, v2], [a1, a2]), 9.81);
        for j in 0..9 {
            prop_assert!((z[(0, j)] - p[j]).abs() < 1e-12);
            prop_assert!((z[(1, j)] - k[j]).abs() < 1e-12);
        }
    }

    #[test]
    fn pivot_derivatives_match_finite_differences(
        q1 in -1.5f64..1.5, q2 in -1.6f64..1.6, v1 in 0.1f64..5.0, v2 in 0.1f64..8.0,
        a1 in -30.0f64..30.0, a2 in -50.0f64..50.0,
    ) {
        let beta: [f64; 9] = RigConfig::default().leg.params().beta().as_slice().try_into().unwrap();
        let f = |q1: f64, v1: f64, a1: f64| {
            let (p, k) = rows(&sample([q1, q2], [v1, v2], [a1, a2]), 9.81);
            (dot(&p, &beta), dot(&k, &beta))
        };
        let (dp, dk) = d_torque_d_pivot(&sample([q1, q2], [v1, v2], [a1, a2]), &beta, 9.81, 0.0);
        let h = 1e-6;
        let num = [
            ((f(q1 + h, v1, a1).0 - f(q1 - h, v1, a1).0) / (2.0 * h), (f(q1 + h, v1, a1).1 - f(q1 - h, v1, a1).1) / (2.0 * h)),
            ((f(q1, v1 + h, a1).0 - f(q1, v1 - h, a1).0) / (2.0 * h), (f(q1, v1 + h, a1).1 - f(q1, v1 - h, a1).1) / (2.0 * h)),
            ((f(q1, v1, a1 + h).0 - f(q1, v1, a1 - h).0) / (2.0 * h), (f(q1, v1, a1 + h).1 - f(q1, v1, a1 - h).1) / (2.0 * h)),
        ];
        for i in 0..3 {
            prop_assert!((num[i].0 - dp[i]).abs() < 1e-6, "pivot d/dx{}: {} vs {}", i, num[i].0, dp[i]);
            prop_assert!((num[i].1 - dk[i]).abs() < 1e-6, "knee d/dx{}: {} vs {}", i, num[i].1, dk[i]);
        }
    }
}

fn prepared() -> Prepared {
    let rig = RigConfig::default();
    let rows = simulate_session(&rig, 3.0, 1, false).unwrap();
    Prepared::new(
        &Dataset::from_rows(&rows, &rig).unwrap(),
        &PrepSettings::default(),
    )
    .unwrap()
}

#[test]
fn consistency_accepts_the_true_parameters_and_flags_unphysical_ones() {
    let p = prepared();
    let truth: Beta = RigConfig::default().leg.params().beta();
    let ok = Consistency::check(&truth, &p);
    assert!(
        ok.consistent && ok.d_positive_definite && ok.min_det_d > 0.0,
        "{ok:?}"
    );
    assert!((ok.implied_l1_m - RigConfig::default().leg.l1_m).abs() < 1e-12);

    let mut neg_friction = truth;
    neg_friction[6] = -0.01;
    let c = Consistency::check(&neg_friction, &p);
    assert!(!c.consistent && !c.friction_nonnegative && c.d_positive_definite);

    // β3² > β1 β2 makes det D negative where cos q2 ≈ 1 (the leg starts at q2 = 0).
    let mut not_pd = truth;
    not_pd[2] = 1.5 * (truth[0] * truth[1]).sqrt();
    let c = Consistency::check(&not_pd, &p);
    assert!(!c.d_positive_definite && !c.consistent && c.min_det_d < 0.0);

    let mut neg_moment = truth;
    neg_moment[3] = -0.1;
    assert!(!Consistency::check(&neg_moment, &p).mass_moments_nonnegative);
}

#[test]
fn prepared_imu_signals_reproduce_sin_and_cos_of_the_pivot_angle() {
    let p = prepared();
    for k in 0..p.len() {
        let (s, c) = p.q1_hall[k].sin_cos();
        assert!(
            (p.s1_imu[k] - s).abs() < 2e-3,
            "sin at {k}: {} vs {s}",
            p.s1_imu[k]
        );
        assert!(
            (p.c1_imu[k] - c).abs() < 2e-3,
            "cos at {k}: {} vs {c}",
            p.c1_imu[k]
        );
    }
}
