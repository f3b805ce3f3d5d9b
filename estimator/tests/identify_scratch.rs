use leg_estimator::RigConfig;
use leg_estimator::bench::Bench;
use leg_estimator::excitation::Multisine;
use leg_estimator::identify::regressor::Sample;
use leg_estimator::identify::{Method, relative_errors, wls};

#[test]
fn scratch_truth_wls() {
    for coul in [true, false] {
        let mut rig = RigConfig::load_or_default(None).unwrap();
        if !coul {
            rig.leg.coulomb_knee_nm = 0.0;
            rig.leg.coulomb_pivot_nm = 0.0;
        }
        let truth = rig.leg.params().beta();
        let mut bench = Bench::with_noise(&rig, 1, false);
        let ex = Multisine::default_knee_torque();
        let mut samples = Vec::new();
        let mut tau = Vec::new();
        let mut maxv = [0.0f64; 4];
        for _ in 0..20000 {
            let t = bench.time_s();
            let u = ex.value(t, 20.0);
            let s = bench.step(u).unwrap();
            let tr = s.truth;
            maxv[0] = maxv[0].max(tr.q[0].abs());
            maxv[1] = maxv[1].max(tr.q[1].abs());
            maxv[2] = maxv[2].max(tr.qd[0].abs());
            maxv[3] = maxv[3].max(tr.qd[1].abs());
            samples.push(Sample { s1: tr.q[0].sin(), c1: tr.q[0].cos(), qd1: tr.qd[0], qdd1: tr.qdd[0], q2: tr.q[1], qd2: tr.qd[1], qdd2: tr.qdd[1] });
            tau.push(u);
        }
        let e = wls::wls(Method::WlsHall, samples, &tau, rig.leg.gravity_m_s2, 0.0).unwrap();
        println!("coulomb {coul} max {maxv:?} rel% {:?}", relative_errors(&e.beta, &truth).map(|v| (v * 1e4).round() / 100.0));
    }
}

#[test]
fn scratch_prep() {
    use leg_estimator::identify::*;
    for coul in [true, false] {
        let mut rig = RigConfig::load_or_default(None).unwrap();
        if !coul {
            rig.leg.coulomb_knee_nm = 0.0;
            rig.leg.coulomb_pivot_nm = 0.0;
        }
        let truth = rig.leg.params().beta();
        let rows = dataset::simulate_session(&rig, 20.0, 7, false).unwrap();
        let ds = Dataset::from_rows(&rows, &rig).unwrap();
        for (fc, ncd) in [(20.0, 2), (100.0, 1), (50.0, 1), (300.0, 1)] {
            let mut st = IdentifySettings::default();
            st.prep.cutoff_hz = fc;
            st.prep.n_cd = ncd;
            let p = Prepared::new(&ds, &st.prep).unwrap();
            for m in [Method::WlsHall, Method::WlsImu] {
                let e = run_method(m, &p, &st).unwrap();
                println!("coul {coul} fc {fc} ncd {ncd} {} rel% {:?}", m.id(), relative_errors(&e.beta, &truth).map(|v| (v * 1e4).round() / 100.0));
            }
        }
    }
}

#[test]
fn scratch_hf() {
    use leg_estimator::identify::*;
    let mut rig = RigConfig::load_or_default(None).unwrap();
    rig.leg.coulomb_knee_nm = 0.0;
    rig.leg.coulomb_pivot_nm = 0.0;
    let rows = dataset::simulate_session(&rig, 20.0, 7, false).unwrap();
    let ds = Dataset::from_rows(&rows, &rig).unwrap();
    for fc in [5.0, 20.0, 100.0] {
        for (name, x) in [("q1", &ds.q1_hall), ("q2", &ds.q2_opt), ("tau", &ds.tau2), ("ax", &ds.ax), ("gz", &ds.gz)] {
            let y = filter::lowpass(x, 4, fc, 1000.0).unwrap();
            let e: Vec<f64> = x.iter().zip(&y).map(|(a, b)| a - b).collect();
            let rms = |v: &[f64]| (v.iter().map(|a| a * a).sum::<f64>() / v.len() as f64).sqrt();
            let imax = e.iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).unwrap().0;
            println!("fc {fc} {name}: rms x {:.4} rms err {:.2e} max err {:.2e} at {imax}", rms(x), rms(&e), e[imax]);
        }
    }
    let tau: Vec<f64> = ds.tau2[..40].to_vec();
    println!("tau head {tau:?}");
}
