//! Identification on sessions of the simulated bench, judged against the bench's true β.

use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::identify::validate::{ValidateSettings, validate};
use leg_estimator::identify::{
    Dataset, Estimate, IdentifySettings, Method, Prepared, relative_errors, run_method,
};
use leg_estimator::model::leg::Beta;

fn rig() -> RigConfig {
    RigConfig::load_or_default(None).unwrap()
}

/// Settings whose Coulomb model matches the bench (tanh with the rig's v_s).
fn matched(rig: &RigConfig) -> IdentifySettings {
    let mut st = IdentifySettings::default();
    st.prep.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
    st
}

fn identify(rig: &RigConfig, seconds: f64, seed: u64, noise: bool, m: Method) -> (Estimate, Beta) {
    let rows = simulate_session(rig, seconds, seed, noise).unwrap();
    let ds = Dataset::from_rows(&rows, rig).unwrap();
    let st = matched(rig);
    let p = Prepared::new(&ds, &st.prep).unwrap();
    (run_method(m, &p, &st).unwrap(), rig.leg.params().beta())
}

fn assert_within(est: &Estimate, truth: &Beta, idx: std::ops::Range<usize>, tol: f64) {
    let rel = relative_errors(&est.beta, truth);
    for i in idx {
        assert!(
            rel[i].abs() < tol,
            "{}: β{} = {} vs true {} ({:+.2} %, tolerance {} %); all: {:?}",
            est.method.id(),
            i + 1,
            est.beta[i],
            truth[i],
            100.0 * rel[i],
            100.0 * tol,
            rel.map(|r| (r * 1e4).round() / 100.0)
        );
    }
}

#[test]
fn wls_recovers_beta_from_ideal_sensors() {
    let rig = rig();
    for m in [Method::WlsHall, Method::WlsImu] {
        let (e, truth) = identify(&rig, 10.0, 1, false, m);
        assert_within(&e, &truth, 0..5, 0.005);
        assert!(e.consistency.consistent, "{:?}", e.consistency);
        assert!(e.sigma.iter().all(|s| s.is_finite() && *s >= 0.0));
    }
}

/// The 10 Hz rows hold the low-passed torque, so the knee's Coulomb column must be the low-passed
/// friction step, not the law at the low-passed velocity: with the latter, WLS-Hall's knee friction
/// came out at β7 +5 % and β9 −13 % from ideal sensors (docs/identification-methods.md).
#[test]
fn wls_knee_friction_is_unbiased_from_ideal_sensors() {
    let rig = rig();
    for m in [Method::WlsHall, Method::WlsImu, Method::Rls] {
        let (e, truth) = identify(&rig, 30.0, 1, false, m);
        let rel = relative_errors(&e.beta, &truth);
        println!(
            "{}: β7 {:+.2} %, β9 {:+.2} %",
            m.id(),
            100.0 * rel[6],
            100.0 * rel[8]
        );
        assert_within(&e, &truth, 6..7, 0.015);
        assert_within(&e, &truth, 8..9, 0.03);
    }
}

#[test]
fn ml_latent_recovers_beta_from_noisy_sensors() {
    let rig = rig();
    let (e, truth) = identify(&rig, 15.0, 3, true, Method::MlLatent);
    assert_within(&e, &truth, 0..5, 0.01);
    assert_within(&e, &truth, 5..7, 0.10);
    // The inertial part must be physical.
    let c = &e.consistency;
    assert!(
        c.d_positive_definite && c.inertias_positive && c.mass_moments_nonnegative,
        "{c:?}"
    );
    assert!(e.iterations >= 1);
    // The stated (robust) σ is small for the well-excited inertial parameters, and with the
    // bench's own model it agrees with the Cramér–Rao σ: the sandwich widens σ only for what the
    // model lacks.
    let model = e
        .sigma_model
        .expect("ml_latent states its Cramér–Rao σ too");
    for i in 0..5 {
        assert!(
            e.sigma[i] > 0.0 && e.sigma[i] < 0.01 * truth[i],
            "σ(β{}) = {}",
            i + 1,
            e.sigma[i]
        );
        let ratio = e.sigma[i] / model[i];
        assert!(
            (0.5..2.0).contains(&ratio),
            "σ(β{}) robust/Cramér–Rao = {ratio}",
            i + 1
        );
    }
    // The implied link length β3/β5 is l1.
    assert!((e.consistency.implied_l1_m - rig.leg.l1_m).abs() < 0.01 * rig.leg.l1_m);
}

#[test]
fn ml_latent_estimates_a_gyro_bias() {
    let mut rig = rig();
    rig.effects.gyro_bias.enabled = true;
    rig.effects.gyro_bias.bias_rad_s = 0.02;
    let (e, truth) = identify(&rig, 10.0, 5, true, Method::MlLatent);
    let b = e.gyro_bias_rad_s.unwrap();
    // The bench adds a small random-walk bias on top of the constant one.
    assert!((b - 0.02).abs() < 0.003, "estimated gyro bias {b}");
    assert_within(&e, &truth, 0..5, 0.01);
}

#[test]
fn validation_ranks_ml_latent_near_the_hall_benchmark() {
    let rig = rig();
    let rows = simulate_session(&rig, 20.0, 11, true).unwrap();
    let ds = Dataset::from_rows(&rows, &rig).unwrap();
    let (id, val) = ds.split(0.7);
    let st = matched(&rig);
    let p = Prepared::new(&id, &st.prep).unwrap();
    let pv = Prepared::new(&val, &st.prep).unwrap();
    let vs = ValidateSettings::default();
    let score = |m| {
        let e = run_method(m, &p, &st).unwrap();
        validate(&e.beta, &pv, &vs)
    };
    let hall = score(Method::WlsHall);
    let ml = score(Method::MlLatent);
    assert_eq!(ml.failed_windows, 0);
    assert!(
        ml.q1.sse <= 1.2 * hall.q1.sse,
        "q1: ML {} vs Hall {}",
        ml.q1.sse,
        hall.q1.sse
    );
    assert!(
        ml.q2.sse <= 1.2 * hall.q2.sse,
        "q2: ML {} vs Hall {}",
        ml.q2.sse,
        hall.q2.sse
    );
    // The true parameters simulate better than a clearly wrong set, and fit most of the motion.
    let truth = rig.leg.params().beta();
    let good = validate(&truth, &pv, &vs);
    let mut wrong = truth;
    wrong[0] *= 1.2;
    wrong[3] *= 0.8;
    let bad = validate(&wrong, &pv, &vs);
    assert!(good.q1.sse < bad.q1.sse && good.q2.sse < bad.q2.sse);
    assert!(
        good.q1.fit_percent > 80.0 && good.q2.fit_percent > 80.0,
        "{good:?}"
    );
    // The pivot torque predicted with the true model on Hall kinematics is small (no pivot torque).
    assert!(good.tau1_rms_nm < 0.05, "τ1 rms {}", good.tau1_rms_nm);
}

#[test]
fn split_partitions_the_samples() {
    let rig = rig();
    let rows = simulate_session(&rig, 1.0, 1, false).unwrap();
    let ds = Dataset::from_rows(&rows, &rig).unwrap();
    let (a, b) = ds.split(0.25);
    assert_eq!(a.len() + b.len(), ds.len());
    assert_eq!(a.len(), 250);
    assert_eq!(b.t[0], ds.t[250]);
    assert!((ds.ts - 1e-3).abs() < 1e-12);
}

#[test]
fn dataset_rejects_non_uniform_sampling() {
    let rig = rig();
    let mut rows = simulate_session(&rig, 0.1, 1, false).unwrap();
    rows[50].t += 0.0004;
    assert!(Dataset::from_rows(&rows, &rig).is_err());
}

/// The acceptance point of issue 6: on simulated sessions MLE-IMU and the latent-q1 ML beat WLS-IMU
/// on validation Σe²(q1) and Σe²(q2), and come within 20 % of WLS-Hall (or beat it). Six noise
/// seeds, the table of docs/identification-methods.md.
#[test]
fn mle_imu_and_ml_latent_beat_wls_imu_in_validation() {
    for seed in [11, 7, 13, 17, 23, 29] {
        println!("seed {seed}");
        ml_beats_wls_imu_in_validation(seed);
    }
}

fn ml_beats_wls_imu_in_validation(seed: u64) {
    let rig = rig();
    let rows = simulate_session(&rig, 20.0, seed, true).unwrap();
    let ds = Dataset::from_rows(&rows, &rig).unwrap();
    let (id, val) = ds.split(0.7);
    let st = matched(&rig);
    let p = Prepared::new(&id, &st.prep).unwrap();
    let pv = Prepared::new(&val, &st.prep).unwrap();
    let vs = ValidateSettings::default();
    let score = |m| {
        let e = run_method(m, &p, &st).unwrap();
        let v = validate(&e.beta, &pv, &vs);
        println!(
            "{:10} Σe² q1 {:.5} q2 {:.5} qd1 {:.4} qd2 {:.4}  it {} cost {:.4e}  failed windows {}",
            m.id(),
            v.q1.sse,
            v.q2.sse,
            v.qd1.sse,
            v.qd2.sse,
            e.iterations,
            e.cost,
            v.failed_windows
        );
        (e, v)
    };
    let (_, hall) = score(Method::WlsHall);
    let (_, imu) = score(Method::WlsImu);
    for m in [Method::MleImu, Method::MlLatent] {
        let (e, v) = score(m);
        assert_eq!(v.failed_windows, 0, "{}", m.id());
        assert!(
            e.sigma.iter().all(|s| s.is_finite() && *s > 0.0),
            "{:?}",
            e.sigma
        );
        for (ch, ml, wi, wh) in [
            ("q1", v.q1.sse, imu.q1.sse, hall.q1.sse),
            ("q2", v.q2.sse, imu.q2.sse, hall.q2.sse),
        ] {
            assert!(
                ml < wi,
                "seed {seed}, {} {ch}: {ml} does not beat WLS-IMU {wi}",
                m.id()
            );
            assert!(
                ml <= 1.2 * wh,
                "seed {seed}, {} {ch}: {ml} not within 20 % of WLS-Hall {wh}",
                m.id()
            );
        }
    }
}

/// The dense baseline (numerical gradient and Hessian over all unknowns, thesis 3.3.1) and the banded
/// MLE-IMU minimize the same criterion: on a short window they reach the same optimum.
#[test]
fn dense_baseline_reaches_the_banded_mle_optimum() {
    use leg_estimator::identify::dense::{DenseSettings, dense_mle_imu};
    use leg_estimator::identify::mle_imu::MleImuSettings;
    let rig = rig();
    let rows = simulate_session(&rig, 6.0, 4, true).unwrap();
    let ds = Dataset::from_rows(&rows, &rig).unwrap();
    let mut st = matched(&rig);
    // Converge both tightly: the criterion is flat in β on so short a window.
    st.mle_imu.tolerance = 1e-9;
    st.mle_imu.max_iterations = 200;
    // 300 samples after the 310-sample trims at each end.
    let p = Prepared::new(&ds.slice(3000, 3000 + 300 + 620), &st.prep).unwrap();
    assert!(p.len() >= 290 && p.len() <= 310, "{}", p.len());
    let banded = run_method(Method::MleImu, &p, &st).unwrap();
    let dense = dense_mle_imu(
        &p,
        &DenseSettings {
            mle: MleImuSettings {
                tolerance: 1e-6,
                max_iterations: 60,
                ..st.mle_imu.clone()
            },
            ..DenseSettings::default()
        },
    )
    .unwrap();
    println!(
        "banded: {} it, cost {}; dense: {} it, cost {}",
        banded.iterations, banded.cost, dense.iterations, dense.cost
    );
    let rel_cost = (dense.cost - banded.cost).abs() / banded.cost;
    assert!(
        rel_cost < 1e-6,
        "cost dense {} vs banded {}",
        dense.cost,
        banded.cost
    );
    for i in 0..9 {
        let d = (dense.beta[i] - banded.beta[i]).abs();
        assert!(
            // The friction parameters lie along flat directions of S on a short window.
            d <= if i < 5 { 1e-3 } else { 2e-2 } * banded.beta[i].abs() + 1e-7,
            "β{}: dense {} vs banded {}",
            i + 1,
            dense.beta[i],
            banded.beta[i]
        );
    }
    // Both improved on the initial WLS fit of the criterion.
    assert!(banded.iterations >= 1 && dense.iterations >= 1);
}

/// Full Newton steps (second-order term included) and Gauss–Newton steps reach the same optimum.
#[test]
fn ml_latent_newton_and_gauss_newton_agree() {
    let rig = rig();
    let rows = simulate_session(&rig, 8.0, 9, true).unwrap();
    let ds = Dataset::from_rows(&rows, &rig).unwrap();
    let mut st = matched(&rig);
    st.latent.tolerance = 1e-6;
    // The optimizer at one pivot level: the search over levels compares fits converged only to
    // its own tolerance, so the two step kinds need not end it at the same point.
    st.latent.choose_pivot_sigma = false;
    let p = Prepared::new(&ds, &st.prep).unwrap();
    let gn = run_method(Method::MlLatent, &p, &st).unwrap();
    st.latent.full_newton = true;
    let newton = run_method(Method::MlLatent, &p, &st).unwrap();
    assert!(
        (gn.cost - newton.cost).abs() < 1e-6 * gn.cost,
        "{} vs {}",
        gn.cost,
        newton.cost
    );
    for i in 0..9 {
        assert!(
            (gn.beta[i] - newton.beta[i]).abs() < 1e-4 * gn.beta[i].abs(),
            "β{}: GN {} vs Newton {}",
            i + 1,
            gn.beta[i],
            newton.beta[i]
        );
    }
}
