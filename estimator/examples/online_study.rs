//! Study of the online estimators on the simulated bench (the table of `docs/estimation.md`).
//!
//! For each seed, simulates the default multisine session on the rig (default `configs/rig.toml`),
//! then runs UKF and EKF with each of the four sensor sets, with the correct β and with 10 %-wrong β
//! (all × 1.1, and ± 10 % with random signs), and prints the RMSE of q1 and q̇1 against the Hall
//! benchmark and against the true state, averaged over the seeds.
//!
//! ```sh
//! cargo run --release -p leg-estimator --example online_study -- [--seconds 20] [--seeds 3] [--rig FILE]
//!     [--sigma-tau PIVOT,KNEE]   # process-noise torques [N·m] instead of the defaults
//! ```

use std::path::PathBuf;

use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::excitation::Multisine;
use leg_estimator::interchange::InterchangeRow;
use leg_estimator::online::replay::{
    ReplaySettings, hall_reference, rmse, run as run_filter, settle_index,
};
use leg_estimator::online::{FilterKind, FilterParams, FilterSettings, Perturbation, SensorSet};

struct Session {
    rows: Vec<InterchangeRow>,
    true_q1: Vec<f64>,
    true_qd1: Vec<f64>,
}

fn simulate(rig: &RigConfig, seconds: f64, seed: u64) -> Session {
    let mut bench = Bench::new(rig, seed);
    let excitation = Multisine::default_knee_torque();
    let n = (seconds * rig.simulation.rate_hz).round() as usize;
    let mut s = Session {
        rows: Vec::with_capacity(n),
        true_q1: Vec::with_capacity(n),
        true_qd1: Vec::with_capacity(n),
    };
    for _ in 0..n {
        let tau = excitation
            .value(bench.time_s(), seconds)
            .clamp(-rig.limits.knee_torque_nm, rig.limits.knee_torque_nm);
        let b = bench.step(tau).expect("bench step");
        s.rows.push(InterchangeRow::from(&b));
        s.true_q1.push(b.truth.q[0]);
        s.true_qd1.push(b.truth.qd[0]);
    }
    s
}

fn main() {
    let mut seconds = 20.0;
    let mut seeds = 3u64;
    let mut rig_path: Option<PathBuf> = None;
    let mut sigma_tau: Option<[f64; 2]> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seconds" => {
                seconds = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--seconds S")
            }
            "--seeds" => seeds = args.next().and_then(|v| v.parse().ok()).expect("--seeds N"),
            "--rig" => rig_path = args.next().map(PathBuf::from),
            "--sigma-tau" => {
                let v: Vec<f64> = args
                    .next()
                    .expect("--sigma-tau PIVOT,KNEE")
                    .split(',')
                    .map(|x| x.parse().expect("number"))
                    .collect();
                sigma_tau = Some([v[0], v[1]]);
            }
            other => panic!("unknown argument {other}"),
        }
    }
    let rig = RigConfig::load_or_default(rig_path.as_deref()).expect("rig");
    let replay = ReplaySettings::default();
    let perturbations = [
        Perturbation::None,
        Perturbation::ScaleAll(1.1),
        Perturbation::RandomSigns {
            fraction: 0.1,
            seed: 1,
        },
        Perturbation::RandomSigns {
            fraction: 0.1,
            seed: 2,
        },
    ];
    let sessions: Vec<Session> = (0..seeds)
        .map(|s| simulate(&rig, seconds, 100 + s))
        .collect();
    println!(
        "{} s sessions, {} seeds, rig `{}`; RMSE after {} s; q̇1 reference: Hall, {}-order {} Hz zero-phase low-pass, central difference ±{}",
        seconds,
        seeds,
        rig.name,
        replay.settle_s,
        replay.ref_order,
        replay.ref_cutoff_hz,
        replay.ref_n_cd
    );
    println!(
        "| filter | sensors | β | q1 vs Hall [°] | q̇1 vs Hall [°/s] | q1 vs truth [°] | q̇1 vs truth [°/s] | max |q1 err| [°] | resets |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let nominal = FilterParams::nominal(&rig);
    for pert in perturbations {
        let params = nominal.scaled(&pert.factors());
        for kind in FilterKind::ALL {
            for sensors in SensorSet::ALL {
                let mut settings = FilterSettings::new(kind, sensors, &rig);
                if let Some(st) = sigma_tau {
                    settings.noise.sigma_tau_nm = st;
                }
                let (mut a, mut b, mut c, mut d, mut mx, mut resets) =
                    (0.0, 0.0, 0.0, 0.0, 0.0f64, 0);
                for s in &sessions {
                    let reference = hall_reference(&s.rows, &replay).expect("reference");
                    let track = run_filter(&s.rows, &params, &settings).expect("filter");
                    let k0 = settle_index(&s.rows, &replay);
                    let (q1, qd1) = (track.q1(), track.qd1());
                    let h = rmse(&q1, &qd1, &reference.q1, &reference.qd1, k0);
                    let t = rmse(&q1, &qd1, &s.true_q1, &s.true_qd1, k0);
                    a += h.q1_rad.powi(2);
                    b += h.qd1_rad_s.powi(2);
                    c += t.q1_rad.powi(2);
                    d += t.qd1_rad_s.powi(2);
                    mx = mx.max(h.q1_max_abs_rad);
                    resets += track.resets();
                }
                let n = sessions.len() as f64;
                let deg = |x: f64| (x / n).sqrt().to_degrees();
                println!(
                    "| {} | {} | {} | {:.4} | {:.3} | {:.4} | {:.3} | {:.3} | {} |",
                    kind.id().to_uppercase(),
                    sensors.id(),
                    pert.label(),
                    deg(a),
                    deg(b),
                    deg(c),
                    deg(d),
                    mx.to_degrees(),
                    resets
                );
            }
        }
    }
}
