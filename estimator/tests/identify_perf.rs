//! The latent-q1 ML on a 60 s × 1 kHz session: accuracy targets (β1–β5 within 1 %, knee viscous β7
//! within 10 %) and the measured runtime (printed, not asserted: the machine is shared). Run with
//! `--release -- --nocapture` for the runtime quoted in docs/identification.md.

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
    for m in [Method::WlsImu, Method::MlLatent] {
        let e = run_method(m, &p, &st).unwrap();
        let rel = relative_errors(&e.beta, &truth);
        println!(
            "{}: {} samples, {} iterations, {:.3} s, cost {:.4e}, rel. errors % {:?}, σ/β % {:?}",
            m.id(),
            p.len(),
            e.iterations,
            e.runtime_s,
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
            assert!(rel[6].abs() < 0.10, "β7: {:+.2} %", 100.0 * rel[6]);
        }
    }
}
