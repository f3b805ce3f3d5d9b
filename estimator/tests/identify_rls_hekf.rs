//! The thesis's comparison methods RLS (2.5.4) and HEKF (2.5.3) on simulated sessions of the bench.

use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::identify::{
    Dataset, Estimate, IdentifySettings, Method, Prepared, relative_errors, run_method,
};
use leg_estimator::model::leg::Beta;

fn rig() -> RigConfig {
    RigConfig::load_or_default(None).unwrap()
}

fn matched(rig: &RigConfig) -> IdentifySettings {
    let mut st = IdentifySettings::default();
    st.prep.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
    st
}

fn prepared(rig: &RigConfig, seconds: f64, seed: u64, noise: bool) -> Prepared {
    let rows = simulate_session(rig, seconds, seed, noise).unwrap();
    let ds = Dataset::from_rows(&rows, rig).unwrap();
    Prepared::new(&ds, &matched(rig).prep).unwrap()
}

fn report(e: &Estimate, truth: &Beta) -> String {
    let rel = relative_errors(&e.beta, truth);
    format!(
        "{}: rel. errors [%] {:?}",
        e.method.id(),
        rel.map(|r| (r * 1e4).round() / 100.0)
    )
}

fn assert_within(e: &Estimate, truth: &Beta, tol: f64) {
    let rel = relative_errors(&e.beta, truth);
    for (i, r) in rel.iter().enumerate().take(5) {
        assert!(
            r.abs() < tol,
            "β{} off by {:+.2} %; {}",
            i + 1,
            100.0 * r,
            report(e, truth)
        );
    }
}

#[test]
fn rls_and_hekf_recover_beta_from_ideal_sensors() {
    let rig = rig();
    let truth = rig.leg.params().beta();
    let p = prepared(&rig, 30.0, 1, false);
    let st = matched(&rig);
    let rls = run_method(Method::Rls, &p, &st).unwrap();
    assert_within(&rls, &truth, 0.02);
    // RLS with an uninformative start converges to the batch WLS solution with the same weights.
    let wls = run_method(Method::WlsImu, &p, &st).unwrap();
    for i in 0..5 {
        assert!((rls.beta[i] - wls.beta[i]).abs() < 0.01 * truth[i].abs());
    }
    // HEKF from a start 30 % off the truth on β1…β5 (so it has to move) recovers them.
    let mut st_h = st.clone();
    let mut start = truth;
    for i in 0..5 {
        start[i] *= if i % 2 == 0 { 1.3 } else { 0.7 };
    }
    st_h.hekf.initial_beta = Some(start);
    let hekf = run_method(Method::Hekf, &p, &st_h).unwrap();
    assert_within(&hekf, &truth, 0.03);
    for e in [&rls, &hekf] {
        assert!(
            e.sigma.iter().all(|s| s.is_finite() && *s >= 0.0),
            "{:?}",
            e.sigma
        );
        assert!(e.sigma.iter().take(5).all(|s| *s > 0.0), "{:?}", e.sigma);
    }
}

#[test]
fn rls_and_hekf_run_on_noisy_sessions_with_finite_sigma() {
    let rig = rig();
    let truth = rig.leg.params().beta();
    let p = prepared(&rig, 10.0, 4, true);
    let st = matched(&rig);
    for m in [Method::Rls, Method::Hekf] {
        let e = run_method(m, &p, &st).unwrap();
        assert!(
            e.beta.iter().all(|b| b.is_finite()),
            "{}",
            report(&e, &truth)
        );
        assert!(
            e.sigma.iter().all(|s| s.is_finite() && *s >= 0.0),
            "{}: σ {:?}",
            m.id(),
            e.sigma
        );
        assert!(e.sigma.iter().take(5).all(|s| *s > 0.0));
        // Inertial parameters stay in the right range even though these methods are not efficient.
        assert_within(&e, &truth, 0.25);
        eprintln!(
            "{} σ/β [%] {:?}",
            report(&e, &truth),
            (0..9)
                .map(|i| 100.0 * e.sigma[i] / truth[i].abs())
                .collect::<Vec<_>>()
        );
    }
}

#[test]
fn known_truth_study_summarizes_runs() {
    use leg_estimator::identify::study::{StudySettings, run_study};
    let rig = rig();
    let mut s = StudySettings::for_rig(&rig);
    s.runs = 3;
    s.seconds = 8.0;
    s.validation_seconds = 5.0;
    s.methods = vec![Method::WlsImu, Method::Rls];
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let r = run_study(&rig, &s, &|_, total| {
        assert_eq!(total, 3);
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .unwrap();
    assert_eq!(calls.into_inner(), 3);
    assert_eq!(r.results.len(), 3);
    // Distinct noise seeds give distinct estimates; the summary's mean is the mean of the runs.
    let e0 = r.results[0].methods[0].rel_error.unwrap();
    let e1 = r.results[1].methods[0].rel_error.unwrap();
    assert_ne!(e0, e1);
    for (j, sm) in r.summaries.iter().enumerate() {
        assert_eq!((sm.ok, sm.failed), (3, 0));
        for i in 0..5 {
            let mean = r
                .results
                .iter()
                .map(|x| x.methods[j].rel_error.unwrap()[i])
                .sum::<f64>()
                / 3.0;
            assert!((sm.rel_error[i].mean - mean).abs() < 1e-12);
            assert!(sm.rel_error[i].mean.abs() < 0.02 && sm.rel_error[i].std > 0.0);
        }
        assert!(
            sm.sse_mean
                .iter()
                .chain(&sm.sse_median)
                .all(|v| v.is_finite() && *v > 0.0)
        );
    }
    let md = r.markdown();
    assert!(
        md.contains("| WLS-IMU | 3/3 |") && md.contains("| RLS | 3/3 |"),
        "{md}"
    );
}
