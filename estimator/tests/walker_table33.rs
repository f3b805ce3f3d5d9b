//! The Table 3.3 walker study: the excitation, the estimators on near-noise-free data, and the SSE
//! ranking in a noise case where it is robust.

use leg_estimator::walker_study::estimators::{WalkerEstimatorSettings, rls, wls_fcd};
use leg_estimator::walker_study::experiment::Experiment;
use leg_estimator::walker_study::{CASES, Case, Table33Settings, WalkerMethod, measure, run_case};

fn settings_for(c: &Case) -> WalkerEstimatorSettings {
    WalkerEstimatorSettings {
        half_power: c.half_power,
        n_cd: c.n_cd,
        ..WalkerEstimatorSettings::default()
    }
}

#[test]
fn excitation_is_a_falling_step_and_the_true_beta_reproduces_it() {
    let e = Experiment::thesis(0.01, 69);
    assert_eq!(e.len(), 69);
    // The stance leg vaults over the vertical; the torques stay moderate.
    let q1_end = e.q[68][0];
    assert!(
        e.q[0][0] < 0.0 && q1_end > 0.2 && q1_end < 1.0,
        "q1(T) = {q1_end}"
    );
    let umax =
        e.u.iter()
            .map(|u| u[0].abs().max(u[1].abs()))
            .fold(0.0, f64::max);
    assert!(umax > 5.0 && umax < 100.0, "max |u| = {umax}");
    assert!(e.simulation_sse(&e.beta).unwrap() < 1e-20);
    // A clearly wrong β simulates measurably worse.
    let mut wrong = e.beta;
    wrong[5] *= 1.05;
    assert!(e.simulation_sse(&wrong).unwrap() > 1e-3);
}

#[test]
fn estimators_recover_beta_from_nearly_noise_free_data() {
    let e = Experiment::thesis(0.01, 69);
    let case = Case {
        sigma2_q1: 1e-14,
        sigma2_u: 1e-6,
        ..CASES[0]
    };
    let s = settings_for(&case);
    let m = measure(&e, &case, 5);
    for meth in WalkerMethod::ALL {
        let est = meth.estimate(&m, &s).unwrap();
        let rel: Vec<f64> = (0..8)
            .map(|i| (est.beta[i] - e.beta[i]) / e.beta[i])
            .collect();
        // The HEKF integrates the exact model; the others use central-difference derivatives at
        // T_s = 0.01 s, whose truncation error biases β by up to ~12 % on this excitation.
        let tol = if meth == WalkerMethod::Hekf {
            0.005
        } else {
            0.15
        };
        assert!(
            rel.iter().all(|r| r.abs() < tol),
            "{}: relative errors {rel:?}",
            meth.label()
        );
        let sse = e.simulation_sse(&est.beta).unwrap();
        assert!(sse < 2.0, "{}: SSE {sse}", meth.label());
    }
    // RLS from an uninformative start converges to the batch WLS-FCD solution.
    let a = wls_fcd(&m, &s).unwrap().beta;
    let b = rls(&m, &s).unwrap().beta;
    for i in 0..8 {
        assert!(
            (a[i] - b[i]).abs() < 0.01 * e.beta[i].abs(),
            "β{}: {} vs {}",
            i + 1,
            a[i],
            b[i]
        );
    }
}

#[test]
fn mle_beats_wls_fcd_in_case_3() {
    let e = Experiment::thesis(0.01, 69);
    let st = Table33Settings {
        runs: 5,
        ..Table33Settings::default()
    };
    let r = run_case(&e, &CASES[2], 2, &st);
    let get = |m: WalkerMethod| r.methods.iter().find(|s| s.method == m).unwrap();
    let (mle, wls) = (get(WalkerMethod::Mle), get(WalkerMethod::WlsFcd));
    assert_eq!(mle.failed, 0);
    assert!(
        mle.median * 5.0 < wls.median,
        "median SSE: MLE {} vs WLS-FCD {}",
        mle.median,
        wls.median
    );
    assert!(mle.mean.is_finite() && mle.variance.is_finite());
}
