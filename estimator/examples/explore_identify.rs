//! Exploration aid: identify a simulated session with chosen preprocessing and print β errors (how the
//! friction-bias study of docs/identification-methods.md was run).
//! `cargo run --release -p leg-estimator --example explore_identify -- SECONDS SEED NOISE(0|1) CUTOFF_HZ
//! N_CD [METHODS] [KNEE_WIDE_CUTOFF_HZ] [KNEE_WIDE_N_CD] [newton]`
use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::identify::{
    Dataset, IdentifySettings, Method, Prepared, relative_errors, run_method,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let secs: f64 = a.get(1).map_or(Ok(30.0), |s| s.parse())?;
    let seed: u64 = a.get(2).map_or(Ok(1), |s| s.parse())?;
    let noise = a.get(3).is_none_or(|s| s != "0");
    let cutoff: f64 = a.get(4).map_or(Ok(10.0), |s| s.parse())?;
    let ncd: usize = a.get(5).map_or(Ok(5), |s| s.parse())?;
    let methods = a
        .get(6)
        .map_or("wls_hall,wls_imu,ml_latent".to_string(), |s| s.clone());
    let rig = RigConfig::load_or_default(None)?;
    let truth = rig.leg.params().beta();
    let rows = simulate_session(&rig, secs, seed, noise)?;
    let ds = Dataset::from_rows(&rows, &rig)?;
    let mut st = IdentifySettings::default();
    st.prep.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
    st.prep.cutoff_hz = cutoff;
    st.prep.n_cd = ncd;
    if let Some(v) = a.get(7) {
        st.prep = st.prep.with_fixed_knee_cutoff(Some(v.parse()?));
    }
    if let Some(v) = a.get(8) {
        st.prep.knee_wide_n_cd = v.parse()?;
    }
    // A ninth argument `newton` runs the latent ML with full Newton steps.
    st.latent.full_newton = a.get(9).is_some_and(|v| v == "newton");
    let p = Prepared::new(&ds, &st.prep)?;
    for m in methods.split(',') {
        let m = Method::from_id(m).ok_or("method")?;
        let e = run_method(m, &p, &st)?;
        let rel = relative_errors(&e.beta, &truth);
        println!(
            "{:10} it {:3} {:.3} s  rel % {:?}",
            m.id(),
            e.iterations,
            e.runtime_s,
            rel.map(|r| (r * 1e4).round() / 100.0)
        );
    }
    Ok(())
}
