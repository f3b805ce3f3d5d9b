//! The latent-q1 ML and MLE-IMU on a 60 s × 1 kHz session: accuracy targets of the latent ML (β1–β5
//! within 1 %, viscous β6–β7 within 10 %, with the bench's friction shape) and the measured runtime
//! (median of 5 runs, printed, not asserted: the machine is shared). Run with
//! `--release -- --nocapture` for the runtime quoted in docs/identification-methods.md.

use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::identify::{
    Dataset, IdentifySettings, Method, Prepared, relative_errors, run_method,
};

#[test]
fn ml_latent_on_a_minute_at_1khz() {
    let rig = RigConfig::load_or_default(None).unwrap();
    let truth = rig.leg.params().beta();
    let rows = simulate_session(&rig, 60.0, 21, true).unwrap();
    let ds = Dataset::from_rows(&rows, &rig).unwrap();
    let mut st = IdentifySettings::default();
    st.prep.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
    let p = Prepared::new(&ds, &st.prep).unwrap();
    assert!(p.len() > 59_000);
    let runs = if cfg!(debug_assertions) { 1 } else { 5 };
    for m in [Method::WlsImu, Method::MleImu, Method::MlLatent] {
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let e = run_method(m, &p, &st).unwrap();
            times.push(e.runtime_s);
            last = Some(e);
        }
        let e = last.unwrap();
        times.sort_by(f64::total_cmp);
        let rel = relative_errors(&e.beta, &truth);
        println!(
            "{}: {} samples, {} iterations, median {:.3} s (min {:.3}, max {:.3}, {} runs), cost {:.4e}, \
             rel. errors % {:?}, σ/β % {:?}",
            m.id(),
            p.len(),
            e.iterations,
            times[times.len() / 2],
            times[0],
            times[times.len() - 1],
            runs,
            e.cost,
            rel.map(|r| (r * 1e4).round() / 100.0),
            (0..9)
                .map(|i| (e.sigma[i] / truth[i] * 1e4).round() / 100.0)
                .collect::<Vec<_>>()
        );
        if m == Method::MlLatent {
            for (i, r) in rel.iter().take(5).enumerate() {
                assert!(r.abs() < 0.01, "β{}: {:+.3} %", i + 1, 100.0 * r);
            }
            for (i, r) in rel.iter().enumerate().skip(5).take(2) {
                assert!(r.abs() < 0.10, "β{}: {:+.2} %", i + 1, 100.0 * r);
            }
            assert!(e.iterations <= 12, "{} iterations", e.iterations);
        }
        if m == Method::MleImu {
            // The thesis's MLE on the 10 Hz-filtered knee signals: inertial part within 2 %.
            for (i, r) in rel.iter().take(5).enumerate() {
                assert!(r.abs() < 0.02, "MLE-IMU β{}: {:+.3} %", i + 1, 100.0 * r);
            }
            assert!(e.sigma.iter().all(|s| s.is_finite() && *s > 0.0));
        }
    }
}
