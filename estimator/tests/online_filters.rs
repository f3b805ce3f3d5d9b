//! The online estimators on the simulated bench: accuracy against the Hall benchmark and the truth,
//! Jacobians against finite differences, sensor selection, gyro bias, parameter loading.

use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::excitation::Multisine;
use leg_estimator::identify::dataset::simulate_session;
use leg_estimator::interchange::InterchangeRow;
use leg_estimator::online::model::FilterModel;
use leg_estimator::online::replay::{ReplaySettings, hall_reference, rmse, run, settle_index};
use leg_estimator::online::{
    Ekf, FilterKind, FilterParams, FilterSettings, Measurement, OnlineFilter, ParamSource,
    Perturbation, SensorSet,
};
use nalgebra::{SVector, Vector2, Vector4};

/// Rows and true (q1, q̇1) of a simulated multisine session.
fn session(rig: &RigConfig, seconds: f64, seed: u64) -> (Vec<InterchangeRow>, Vec<[f64; 2]>) {
    let mut bench = Bench::new(rig, seed);
    let ex = Multisine::default_knee_torque();
    let n = (seconds * rig.simulation.rate_hz) as usize;
    let mut rows = Vec::with_capacity(n);
    let mut truth = Vec::with_capacity(n);
    for _ in 0..n {
        let s = bench.step(ex.value(bench.time_s(), seconds)).expect("step");
        rows.push(InterchangeRow::from(&s));
        truth.push([s.truth.q[0], s.truth.qd[0]]);
    }
    (rows, truth)
}

#[test]
fn ukf_with_all_sensors_tracks_q1_within_half_a_degree_of_hall() {
    let rig = RigConfig::default();
    let (rows, truth) = session(&rig, 15.0, 21);
    let replay = ReplaySettings::default();
    let reference = hall_reference(&rows, &replay).expect("reference");
    let k0 = settle_index(&rows, &replay);
    let params = FilterParams::nominal(&rig);
    let true_q1: Vec<f64> = truth.iter().map(|t| t[0]).collect();
    let true_qd1: Vec<f64> = truth.iter().map(|t| t[1]).collect();
    // The pivot swings by several degrees: an estimator that ignored the data would fail.
    let swing = true_q1[k0..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(swing.to_degrees() > 3.0, "swing {}°", swing.to_degrees());
    for kind in FilterKind::ALL {
        let settings = FilterSettings::new(kind, SensorSet::All, &rig);
        let track = run(&rows, &params, &settings).expect("filter");
        let (q1, qd1) = (track.q1(), track.qd1());
        let hall = rmse(&q1, &qd1, &reference.q1, &reference.qd1, k0);
        let tru = rmse(&q1, &qd1, &true_q1, &true_qd1, k0);
        eprintln!(
            "{}: q1 vs Hall {:.4}°, vs truth {:.4}°; q̇1 vs Hall {:.3}°/s, vs truth {:.3}°/s",
            kind.id(),
            hall.q1_rad.to_degrees(),
            tru.q1_rad.to_degrees(),
            hall.qd1_rad_s.to_degrees(),
            tru.qd1_rad_s.to_degrees()
        );
        assert_eq!(track.resets(), 0, "{}", kind.id());
        assert!(hall.q1_rad.to_degrees() < 0.5, "{}: {hall:?}", kind.id());
        assert!(tru.q1_rad.to_degrees() < 0.2, "{}: {tru:?}", kind.id());
        assert!(tru.qd1_rad_s.to_degrees() < 2.0, "{}: {tru:?}", kind.id());
        assert!(hall.qd1_rad_s.to_degrees() < 3.0, "{}: {hall:?}", kind.id());
    }
}

#[test]
fn accel_jacobian_matches_finite_differences() {
    let rig = RigConfig::default();
    let params = FilterParams::nominal(&rig);
    let m = FilterModel::new(&params, 0.1, 1);
    let states = [
        [0.3, -0.7, 1.2, -2.0, 0.4],
        [-0.9, 1.1, -0.05, 0.3, -1.0],
        [0.0, 0.0, 0.0, 0.0, 0.0],
    ];
    for s in states {
        let (q, qd, u) = (Vector2::new(s[0], s[1]), Vector2::new(s[2], s[3]), s[4]);
        let (qdd, j) = m.accel_jacobian(&q, &qd, u);
        assert!((qdd - m.accel(&q, &qd, u)).norm() < 1e-12);
        for c in 0..4 {
            let h = 1e-6;
            let mut xp = [q[0], q[1], qd[0], qd[1]];
            let mut xm = xp;
            xp[c] += h;
            xm[c] -= h;
            let ap = m.accel(&Vector2::new(xp[0], xp[1]), &Vector2::new(xp[2], xp[3]), u);
            let am = m.accel(&Vector2::new(xm[0], xm[1]), &Vector2::new(xm[2], xm[3]), u);
            let fd = (ap - am) / (2.0 * h);
            for r in 0..2 {
                let tol = 1e-5 * (1.0 + fd[r].abs());
                assert!(
                    (j[(r, c)] - fd[r]).abs() < tol,
                    "state {s:?}: ∂q̈{}/∂x{} analytic {} vs fd {}",
                    r + 1,
                    c + 1,
                    j[(r, c)],
                    fd[r]
                );
            }
        }
    }
}

#[test]
fn ekf_jacobians_match_the_discrete_model() {
    let rig = RigConfig::default();
    let params = FilterParams::nominal(&rig);
    let settings = FilterSettings::new(FilterKind::Ekf, SensorSet::All, &rig);
    let ekf = Ekf::<5>::new(&params, &settings).expect("ekf");
    let m = FilterModel::new(&params, settings.coulomb_smoothing_rad_s, settings.substeps);
    let x = SVector::<f64, 5>::from_column_slice(&[0.4, -0.6, 0.8, -1.5, 0.01]);
    let u = 0.3;
    let h = ekf.measurement_jacobian(&x, u);
    let f = ekf.transition_matrix(&x, u);
    let meas = |x: &SVector<f64, 5>| m.measure(&Vector4::new(x[0], x[1], x[2], x[3]), x[4], u);
    let prop = |x: &SVector<f64, 5>| {
        let n = m.propagate(&Vector4::new(x[0], x[1], x[2], x[3]), u);
        SVector::<f64, 5>::from_column_slice(&[n[0], n[1], n[2], n[3], x[4]])
    };
    for c in 0..5 {
        let mut e = SVector::<f64, 5>::zeros();
        e[c] = 1e-6;
        let dh = (meas(&(x + e)) - meas(&(x - e))) / 2e-6;
        let df = (prop(&(x + e)) - prop(&(x - e))) / 2e-6;
        for r in 0..4 {
            assert!(
                (h[(r, c)] - dh[r]).abs() < 1e-5 * (1.0 + dh[r].abs()),
                "H[{r},{c}] = {} vs {}",
                h[(r, c)],
                dh[r]
            );
        }
        for r in 0..5 {
            // F is a second-order expansion of the exact transition: error O(dt³ |A|³).
            assert!(
                (f[(r, c)] - df[r]).abs() < 1e-4 * (1.0 + df[r].abs()),
                "F[{r},{c}] = {} vs {}",
                f[(r, c)],
                df[r]
            );
        }
    }
}

#[test]
fn sensor_sets_ignore_the_channels_they_exclude() {
    let rig = RigConfig::default();
    let rows = simulate_session(&rig, 3.0, 3, true).expect("sim");
    let params = FilterParams::nominal(&rig);
    for kind in FilterKind::ALL {
        let run_with = |sensors: SensorSet, corrupt: bool| {
            let settings = FilterSettings::new(kind, sensors, &rig);
            let mut f = OnlineFilter::new(&params, &settings).expect("filter");
            rows.iter()
                .map(|r| {
                    let mut m = Measurement::from_row(r);
                    if corrupt {
                        m.accel = Some([5.0, -3.0]);
                        m.gyro_z = Some(2.0);
                    }
                    f.step(r.tau2, &m).q[0]
                })
                .collect::<Vec<_>>()
        };
        // Encoder only: garbage IMU values change nothing.
        assert_eq!(
            run_with(SensorSet::Encoder, false),
            run_with(SensorSet::Encoder, true)
        );
        // With the IMU, the same garbage does change the estimate.
        let clean = run_with(SensorSet::All, false);
        let dirty = run_with(SensorSet::All, true);
        let diff = clean
            .iter()
            .zip(&dirty)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(diff > 0.01, "{}: IMU channel had no effect", kind.id());
    }
}

#[test]
fn gyro_bias_is_estimated() {
    let mut rig = RigConfig::default();
    rig.effects.gyro_bias.enabled = true;
    rig.effects.gyro_bias.bias_rad_s = 0.01;
    let rows = simulate_session(&rig, 15.0, 5, true).expect("sim");
    let params = FilterParams::nominal(&rig);
    for kind in FilterKind::ALL {
        let settings = FilterSettings::new(kind, SensorSet::All, &rig);
        assert!(settings.gyro_bias);
        let track = run(&rows, &params, &settings).expect("filter");
        let b = track.estimates.last().expect("estimates").gyro_bias_rad_s;
        // The bench adds its random-walk bias on top of the constant 0.01 rad/s (≈ 4e-4 rad/s here).
        assert!((b - 0.01).abs() < 0.002, "{}: bias {b}", kind.id());
        let mut no_bias = settings;
        no_bias.gyro_bias = false;
        let f = OnlineFilter::new(&params, &no_bias).expect("filter");
        assert_eq!(f.state_dim(), 4);
    }
}

fn report(methods: &str) -> String {
    format!(r#"{{"schema": "leg-identify/1", "session": "s.csv", "methods": [{methods}]}}"#)
}

#[test]
fn identified_parameters_load_with_preference_and_fallback() {
    let rig = RigConfig::default();
    let truth = rig.leg.params().beta();
    let b = |scale: f64| {
        truth
            .iter()
            .map(|v| format!("{}", v * scale))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let text = report(&format!(
        r#"{{"id": "wls_hall", "error": null, "beta": [{}]}},
           {{"id": "wls_imu", "error": null, "beta": [{}]}},
           {{"id": "ml_latent", "error": "did not converge"}}"#,
        b(1.02),
        b(1.05)
    ));
    let p = FilterParams::from_identify_json(&text, "r.json", &rig, None).expect("params");
    assert_eq!(
        p.source,
        ParamSource::Identified {
            path: "r.json".into(),
            method: "wls_imu".into()
        }
    );
    assert!((p.beta[3] - 1.05 * truth[3]).abs() < 1e-12);
    assert_eq!(p.l_s, rig.sensors.imu.distance_m);
    let hall = FilterParams::from_identify_json(&text, "r.json", &rig, Some("wls_hall"))
        .expect("named method");
    assert!((hall.beta[0] - 1.02 * truth[0]).abs() < 1e-12);
    assert!(FilterParams::from_identify_json(&text, "r.json", &rig, Some("ml_latent")).is_err());

    // β giving a non-positive-definite D is rejected.
    let bad = report(
        r#"{"id": "wls_imu", "error": null, "beta": [0.01, 0.01, 0.5, 0.3, 0.1, 0, 0, 0, 0]}"#,
    );
    let e = FilterParams::from_identify_json(&bad, "bad.json", &rig, None).unwrap_err();
    assert!(e.to_string().contains("positive definite"), "{e}");
    assert!(FilterParams::from_identify_json("{}", "x.json", &rig, None).is_err());

    // A missing file falls back to the nominal β with a warning.
    let (p, warn) = FilterParams::load_or_nominal(
        Some(std::path::Path::new("/nonexistent/r.json")),
        &rig,
        None,
    );
    assert_eq!(p.source, ParamSource::Nominal);
    assert_eq!(p.beta, truth);
    assert!(warn.expect("warning").contains("nominal"));
}

#[test]
fn perturbations_are_ten_percent_and_reproducible() {
    let p = Perturbation::RandomSigns {
        fraction: 0.1,
        seed: 1,
    };
    let f = p.factors();
    assert_eq!(f, p.factors());
    assert!(
        f.iter()
            .all(|v| (v - 1.1).abs() < 1e-12 || (v - 0.9).abs() < 1e-12)
    );
    assert!(f.iter().any(|v| *v > 1.0) && f.iter().any(|v| *v < 1.0));
    assert_eq!(Perturbation::ScaleAll(1.1).factors(), [1.1; 9]);
    assert_eq!(Perturbation::None.factors(), [1.0; 9]);
}
