//! Cost per step of the online filters (release build).
//!
//! Simulates a 10 s session on the default rig, then steps each filter (UKF/EKF × sensor sets with the
//! default bias setting) over it again and again for `--steps` steps (default 100 000), timing every
//! step with `Instant` and, separately, batches of 1000 steps. Prints median, p99 and max per step, and
//! the median of the batch means (which excludes the timer's own overhead).
//!
//! ```sh
//! cargo run --release -p leg-estimator --example perf_online -- [--steps 100000]
//! ```

use std::hint::black_box;
use std::time::Instant;

use leg_estimator::RigConfig;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::online::{
    FilterKind, FilterParams, FilterSettings, Measurement, OnlineFilter, SensorSet,
};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

fn main() {
    let mut steps = 100_000usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--steps" => steps = args.next().and_then(|v| v.parse().ok()).expect("--steps N"),
            other => panic!("unknown argument {other}"),
        }
    }
    let rig = RigConfig::default();
    let rows = simulate_session(&rig, 10.0, 7, true).expect("simulate");
    let meas: Vec<Measurement> = rows.iter().map(Measurement::from_row).collect();
    let params = FilterParams::nominal(&rig);
    println!(
        "{steps} steps per filter over a {} s session, release build",
        rows.len() as f64 * rig.dt()
    );
    println!(
        "| filter | sensors | states | median [µs] | p99 [µs] | max [µs] | batch median [µs/step] |"
    );
    println!("|---|---|---|---|---|---|---|");
    for kind in FilterKind::ALL {
        for sensors in [SensorSet::Encoder, SensorSet::All] {
            let settings = FilterSettings::new(kind, sensors, &rig);
            let mut filter = OnlineFilter::new(&params, &settings).expect("filter");
            let n_state = filter.state_dim();
            let mut per_step = Vec::with_capacity(steps);
            let mut batches = Vec::with_capacity(steps / 1000 + 1);
            let mut k = 0usize;
            let mut batch_start = Instant::now();
            for i in 0..steps {
                if k == rows.len() {
                    k = 0;
                    filter = OnlineFilter::new(&params, &settings).expect("filter");
                    batch_start = Instant::now();
                }
                let t0 = Instant::now();
                let e = filter.step(rows[k].tau2, &meas[k]);
                per_step.push(t0.elapsed().as_secs_f64() * 1e6);
                black_box(e);
                k += 1;
                if (i + 1) % 1000 == 0 && k >= 1000 {
                    batches.push(batch_start.elapsed().as_secs_f64() * 1e6 / 1000.0);
                    batch_start = Instant::now();
                }
            }
            per_step.sort_by(f64::total_cmp);
            batches.sort_by(f64::total_cmp);
            println!(
                "| {} | {} | {} | {:.2} | {:.2} | {:.1} | {:.2} |",
                kind.id().to_uppercase(),
                sensors.id(),
                n_state,
                percentile(&per_step, 0.5),
                percentile(&per_step, 0.99),
                per_step[per_step.len() - 1],
                if batches.is_empty() {
                    f64::NAN
                } else {
                    percentile(&batches, 0.5)
                },
            );
        }
    }
}
