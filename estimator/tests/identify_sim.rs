//! Identification on sessions of the simulated bench, judged against the bench's true β.

use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::identify::validate::{ValidateSettings, validate};
use leg_estimator::identify::{
    Dataset, IdentifySettings, Method, Prepared, relative_errors, run_method,
};

fn rig() -> RigConfig {
    RigConfig::load_or_default(None).unwrap()
}

#[test]
fn explore() {
    for (noise, fc, ncd, vs) in [(true, 20.0, 2, 0.01), (true, 20.0, 2, 0.0), (true, 10.0, 5, 0.01), (true, 30.0, 2, 0.01)] {
    println!("==== noise {noise} fc {fc} ncd {ncd} vs {vs}");
    let rig = rig();
    let truth = rig.leg.params().beta();
    let rows = simulate_session(&rig, 20.0, 7, noise).unwrap();
    let ds = Dataset::from_rows(&rows, &rig).unwrap();
    let (id, val) = ds.split(0.7);
    let mut st = IdentifySettings::default();
    st.prep.cutoff_hz = fc;
    st.prep.n_cd = ncd;
    st.prep.coulomb_smoothing_rad_s = vs;
    let p = Prepared::new(&id, &st.prep).unwrap();
    let pv = Prepared::new(&val, &st.prep).unwrap();
    println!("truth {:?}", truth.as_slice());
    for m in Method::ALL {
        let e = run_method(m, &p, &st).unwrap();
        let r = relative_errors(&e.beta, &truth);
        println!("{} it {} t {:.3}s rel {:?}", m.id(), e.iterations, e.runtime_s, r.map(|v| (v * 1e3).round() / 10.0));
        println!("   sigma/|b| {:?}", (0..9).map(|i| (e.sigma[i] / truth[i].abs() * 1e3).round() / 10.0).collect::<Vec<_>>());
        let v = validate(&e.beta, &pv, &ValidateSettings::default());
        println!("   val q1 {:.4} q2 {:.4} qd1 {:.3} qd2 {:.3} tau1 {:.4} tau2 {:.4} fail {}", v.q1.sse, v.q2.sse, v.qd1.sse, v.qd2.sse, v.tau1_rms_nm, v.tau2_rms_error_nm, v.failed_windows);
    }
    let v = validate(&truth, &pv, &ValidateSettings::default());
    println!("truth val q1 {:.4} q2 {:.4} qd1 {:.3} qd2 {:.3}", v.q1.sse, v.q2.sse, v.qd1.sse, v.qd2.sse);
    }
}
