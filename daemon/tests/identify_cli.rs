//! `leg identify` end to end: a simulated session in, a Table-3.5-style table and a JSON report out
//! whose schema matches `docs/identify-command.md`.

use std::process::Command;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

#[test]
fn identify_writes_the_documented_json() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("s.csv");
    let st = leg()
        .args(["sim", "--seconds", "8", "--seed", "4", "-o"])
        .arg(&csv)
        .status()
        .expect("run leg sim");
    assert!(st.success());
    let json = dir.path().join("r.json");
    let out = leg()
        .arg("identify")
        .arg(&csv)
        .args(["--split", "0.6", "--coulomb-smoothing", "rig", "--json"])
        .arg(&json)
        .output()
        .expect("run leg identify");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    for label in [
        "WLS-Hall",
        "WLS-IMU",
        "MLE-IMU",
        "ML-latent-q1",
        "RLS",
        "HEKF",
        "Σe²(q1)",
    ] {
        assert!(stdout.contains(label), "table lacks {label}:\n{stdout}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json file"))
            .expect("valid JSON");
    assert_eq!(v["schema"], "leg-identify/1");
    assert_eq!(v["validation_source"]["kind"], "split");
    assert_eq!(v["beta_names"].as_array().expect("names").len(), 9);
    let methods = v["methods"].as_array().expect("methods");
    let ids: Vec<&str> = methods
        .iter()
        .map(|m| m["id"].as_str().expect("id"))
        .collect();
    // Every method, in the report order of `docs/identify-command.md`.
    assert_eq!(
        ids,
        ["wls_hall", "wls_imu", "mle_imu", "ml_latent", "rls", "hekf"]
    );
    let truth = leg_estimator::RigConfig::default().leg.params().beta();
    for m in methods {
        assert!(m["error"].is_null(), "{m}");
        let beta = m["beta"].as_array().expect("beta");
        assert_eq!(beta.len(), 9);
        assert_eq!(m["sigma"].as_array().expect("sigma").len(), 9);
        // The law was given (`--coulomb-smoothing rig`): no σ from choosing it.
        assert_eq!(m.get("sigma_law"), Some(&serde_json::Value::Null), "{m}");
        // β4 (first mass moment, dominant in gravity) is recovered by every method within 5 %;
        // the HEKF (the thesis's weakest comparison method, errors of 4–11 % on sessions this
        // short, docs/identification-methods.md) within 15 %.
        let b4 = beta[3].as_f64().expect("β4");
        let tol = if m["id"] == "hekf" { 0.15 } else { 0.05 };
        assert!(
            (b4 - truth[3]).abs() < tol * truth[3],
            "{}: β4 = {b4}",
            m["id"]
        );
        for ch in ["q1", "q2", "qd1", "qd2"] {
            let sse = m["validation"]["sse"][ch].as_f64().expect("sse");
            assert!(sse.is_finite() && sse >= 0.0);
        }
        assert!(m["runtime_s"].as_f64().expect("runtime") >= 0.0);
        assert!(m["iterations"].as_u64().expect("iterations") >= 1);
        assert!(m["consistency"]["d_positive_definite"].is_boolean());
    }
}

#[test]
fn identify_rejects_unknown_methods_and_formats() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("s.csv");
    assert!(
        leg()
            .args(["sim", "--seconds", "2", "-o"])
            .arg(&csv)
            .status()
            .expect("sim")
            .success()
    );
    let out = leg()
        .arg("identify")
        .arg(&csv)
        .args(["--methods", "nope"])
        .output()
        .expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown method `nope`"));
    let txt = dir.path().join("s.txt");
    std::fs::write(&txt, "x").expect("write");
    let out = leg().arg("identify").arg(&txt).output().expect("run");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unsupported session format"));
    // A bad --knee-cutoff is refused before the session is read (here: one that is not there).
    for bad in ["fast", "0", "-40", "nan"] {
        let out = leg()
            .arg("identify")
            .arg(dir.path().join("absent.csv"))
            .arg(format!("--knee-cutoff={bad}"))
            .output()
            .expect("run");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(err.contains("--knee-cutoff"), "{bad}: {err}");
        assert!(
            !err.contains("absent.csv"),
            "{bad}: read before checked: {err}"
        );
    }
}

#[test]
fn constrain_makes_every_estimate_consistent_and_keeps_the_original() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("s.csv");
    // A pivot without friction: the true β6 = β8 = 0, so noisy estimates land on either side of 0.
    let rig = dir.path().join("frictionless-pivot.toml");
    std::fs::write(
        &rig,
        "[leg]\nviscous_pivot_nm_s_rad = 0.0\ncoulomb_pivot_nm = 0.0\n",
    )
    .expect("rig");
    assert!(
        leg()
            .args(["sim", "--seconds", "6", "--seed", "9", "--rig"])
            .arg(&rig)
            .arg("-o")
            .arg(&csv)
            .status()
            .expect("sim")
            .success()
    );
    let report = |extra: &[&str]| -> serde_json::Value {
        let json = dir.path().join("r.json");
        let out = leg()
            .arg("identify")
            .arg(&csv)
            .args([
                "--split",
                "0.6",
                "--methods",
                "wls_hall,wls_imu,rls,hekf",
                // The second report replaces the first on purpose.
                "--overwrite",
                "--json",
            ])
            .arg(&json)
            .args(extra)
            .output()
            .expect("identify");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON")
    };
    let free = report(&[]);
    let inconsistent: Vec<usize> = free["methods"]
        .as_array()
        .expect("methods")
        .iter()
        .enumerate()
        .filter(|(_, m)| m["consistency"]["consistent"] == false)
        .map(|(i, _)| i)
        .collect();
    // With zero pivot friction some estimate comes out negative (deterministic for this seed);
    // without one this test would prove nothing.
    assert!(
        !inconsistent.is_empty(),
        "no inconsistent estimate to constrain: {free}"
    );
    let con = report(&["--constrain"]);
    assert_eq!(con["constrained"], true);
    for (i, m) in con["methods"]
        .as_array()
        .expect("methods")
        .iter()
        .enumerate()
    {
        assert_eq!(m["consistency"]["consistent"], true, "{m}");
        if inconsistent.contains(&i) {
            assert_eq!(m["beta_unconstrained"], free["methods"][i]["beta"], "{m}");
            assert_ne!(m["beta"], free["methods"][i]["beta"]);
        } else {
            assert!(m["beta_unconstrained"].is_null());
            assert_eq!(m["beta"], free["methods"][i]["beta"]);
        }
    }
}
