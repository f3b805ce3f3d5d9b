//! Benchmark of the thesis's MLE implemented densely (numerical gradient and Hessian over all
//! unknowns, section 3.3.1) against the banded MLE-IMU and the latent-q1 ML, on short windows of a
//! simulated 1 kHz session and on a 60 s × 1 kHz session. Prints iterations, final cost ½S, runtime
//! (median of `RUNS`) and β errors.
//!
//! `cargo run --release -p leg-estimator --example perf_identify -- [RUNS] [DENSE_SIZES] [SECONDS]`
//! (defaults: 5 runs, dense on 200,400,800 samples, 60 s).
use std::time::Instant;

use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::identify::dense::{DenseSettings, dense_mle_imu};
use leg_estimator::identify::{
    Dataset, Estimate, IdentifySettings, Method, Prepared, relative_errors, run_method,
};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn row(
    label: &str,
    n: usize,
    e: &Estimate,
    times: Vec<f64>,
    truth: &leg_estimator::model::leg::Beta,
) {
    let rel = relative_errors(&e.beta, truth);
    let worst15 = rel.iter().take(5).fold(0.0f64, |a, r| a.max(r.abs()));
    println!(
        "| {label:22} | {n:6} | {:3} | {:12.5e} | {:9.4} | {:9.4} | {:6.2} % | {:6.2} % |",
        e.iterations,
        e.cost,
        median(times.clone()),
        times.iter().cloned().fold(f64::INFINITY, f64::min),
        100.0 * worst15,
        100.0 * rel[6],
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let runs: usize = a.get(1).map_or(Ok(5), |s| s.parse())?;
    let sizes: Vec<usize> = a
        .get(2)
        .map_or("200,400,800", |s| s.as_str())
        .split(',')
        .map(|s| s.parse())
        .collect::<Result<_, _>>()?;
    let seconds: f64 = a.get(3).map_or(Ok(60.0), |s| s.parse())?;
    let rig = RigConfig::load_or_default(None)?;
    let truth = rig.leg.params().beta();
    let mut st = IdentifySettings::default();
    st.prep.coulomb_smoothing_rad_s = rig.simulation.coulomb_smoothing_rad_s;
    let rows = simulate_session(&rig, seconds.max(12.0), 21, true)?;
    let ds = Dataset::from_rows(&rows, &rig)?;
    println!(
        "| implementation         | N      | it  | final ½S     | median s  | min s     | max|err| β1–β5 | err β7 |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    // Short windows starting at 5 s (after the excitation's ramp-in); the preprocessing trims
    // 2·n_cd + 3 cut-off periods (310 samples) at each end.
    let trim = 2 * (2 * st.prep.n_cd + 300);
    for &n in &sizes {
        let start = 5000;
        let p = Prepared::new(&ds.slice(start, start + n + trim), &st.prep)?;
        let mut dense_t = Vec::new();
        let mut last = None;
        let dense_runs = if p.len() > 500 { 1 } else { runs.min(3) };
        for _ in 0..dense_runs {
            let t0 = Instant::now();
            let e = dense_mle_imu(&p, &DenseSettings::default())?;
            dense_t.push(t0.elapsed().as_secs_f64());
            last = Some(e);
        }
        if let Some(e) = last {
            row("MLE-IMU dense (3.3.1)", p.len(), &e, dense_t, &truth);
        }
        for m in [Method::MleImu, Method::MlLatent] {
            let mut t = Vec::new();
            let mut last = None;
            for _ in 0..runs {
                let e = run_method(m, &p, &st)?;
                t.push(e.runtime_s);
                last = Some(e);
            }
            if let Some(e) = last {
                let label = if m == Method::MleImu {
                    "MLE-IMU banded"
                } else {
                    "ML-latent-q1"
                };
                row(label, p.len(), &e, t, &truth);
            }
        }
    }
    let p = Prepared::new(&ds.slice(0, (seconds * 1000.0) as usize), &st.prep)?;
    let mut newton = st.clone();
    newton.latent.full_newton = true;
    let variants = [
        (Method::WlsImu, "WLS-IMU", &st),
        (Method::MleImu, "MLE-IMU banded", &st),
        (Method::MlLatent, "ML-latent-q1", &st),
        (Method::MlLatent, "ML-latent-q1, full Newton", &newton),
    ];
    for (m, label, set) in variants {
        let mut t = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let e = run_method(m, &p, set)?;
            t.push(e.runtime_s);
            last = Some(e);
        }
        if let Some(e) = last {
            row(label, p.len(), &e, t, &truth);
        }
    }
    Ok(())
}
