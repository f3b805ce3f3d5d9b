//! `leg identify --report` and `--urdf`: the HTML report is self-contained and carries the tables and
//! the plots; the URDF's inertial values are the physical parameters implied by the identified β and
//! match the simulated rig's true ones within the identification error; Pinocchio and MuJoCo load it.

use std::path::{Path, PathBuf};
use std::process::Command;

use leg_estimator::RigConfig;
use leg_estimator::identify::physical::{KnownGeometry, physical_from_beta, physical_sigma};
use leg_estimator::model::leg::{Beta, LegParams};

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

fn simulate(dir: &Path, seconds: &str, seed: &str) -> PathBuf {
    let csv = dir.join(format!("s{seed}.csv"));
    let st = leg()
        .args(["sim", "--seconds", seconds, "--seed", seed, "-o"])
        .arg(&csv)
        .status()
        .expect("run leg sim");
    assert!(st.success());
    csv
}

/// Run `leg identify` on `csv`; returns what it printed on stdout.
fn identify(csv: &Path, extra: &[&str]) -> String {
    let out = leg()
        .arg("identify")
        .arg(csv)
        .args(["--split", "0.6", "--coulomb-smoothing", "rig"])
        .args(extra)
        .output()
        .expect("run leg identify");
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The numbers of attribute `attr` of every `<tag ` element, in document order.
fn attr_values(doc: &str, tag: &str, attr: &str) -> Vec<String> {
    doc.split(&format!("<{tag} "))
        .skip(1)
        .filter_map(|el| {
            let el = el.split('>').next()?;
            let rest = el.split(&format!("{attr}=\"")).nth(1)?;
            Some(rest.split('"').next()?.to_string())
        })
        .collect()
}

/// (m, lc, I) of link1 and link2 read back from the URDF text.
fn urdf_inertials(urdf: &str) -> [(f64, f64, f64); 2] {
    let body = urdf.split("<robot").nth(1).expect("robot element");
    let masses = attr_values(body, "mass", "value");
    let iyy = attr_values(body, "inertia", "iyy");
    let origins = attr_values(body, "origin", "xyz");
    assert_eq!(masses.len(), 2, "{urdf}");
    assert_eq!(iyy.len(), 2);
    // The first two <origin> elements are the inertial frames of link1 and link2.
    let lc = |s: &str| -> f64 {
        let z: f64 = s.split_whitespace().nth(2).expect("z").parse().expect("z");
        -z
    };
    let num = |s: &str| -> f64 { s.parse().expect("number") };
    [
        (num(&masses[0]), lc(&origins[0]), num(&iyy[0])),
        (num(&masses[1]), lc(&origins[1]), num(&iyy[1])),
    ]
}

/// The 9-vector `key` ("beta" or "sigma") of a method of the JSON report.
fn vector(method: &serde_json::Value, key: &str) -> Beta {
    let v: Vec<f64> = method[key]
        .as_array()
        .expect(key)
        .iter()
        .map(|x| x.as_f64().expect("finite"))
        .collect();
    Beta::from_column_slice(&v)
}

#[test]
fn report_and_urdf_from_a_simulated_session() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = simulate(dir.path(), "8", "5");
    let (json, html, urdf) = (
        dir.path().join("r.json"),
        dir.path().join("r.html"),
        dir.path().join("r.urdf"),
    );
    let printed = identify(
        &csv,
        &[
            "--methods",
            "wls_hall,wls_imu,ml_latent",
            "--json",
            json.to_str().expect("utf-8"),
            "--report",
            html.to_str().expect("utf-8"),
            "--urdf",
            urdf.to_str().expect("utf-8"),
        ],
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let methods = report["methods"].as_array().expect("methods");
    // The latent ML says which pivot-row noise level it chose; the others choose none.
    for m in methods {
        let chosen = m["pivot_sigma_nm"].as_f64();
        if m["id"] == "ml_latent" {
            let s = chosen.expect("ml_latent's pivot_sigma_nm");
            assert!(s > 0.0 && s.is_finite(), "pivot_sigma_nm {s}");
            assert!(
                printed.contains("ML-latent-q1: the pivot row's noise level σ_p = "),
                "{printed}"
            );
        } else {
            assert!(chosen.is_none(), "{}: {chosen:?}", m["id"]);
        }
    }
    let best = methods
        .iter()
        .min_by(|a, b| {
            let f = |m: &serde_json::Value| m["validation"]["sse"]["q1"].as_f64().expect("sse");
            f(a).total_cmp(&f(b))
        })
        .expect("a method");

    // --- HTML: self-contained, the tables, seven plots, decimated series.
    let h = std::fs::read_to_string(&html).expect("html");
    for banned in ["<script", "http:", "https:", "src=", "<link", "@import"] {
        assert!(
            !h.contains(banned),
            "report refers outside itself: {banned}"
        );
    }
    for label in [
        "WLS-Hall",
        "WLS-IMU",
        "ML-latent-q1",
        "Σe²(q1)",
        "β9",
        "lc2 [m]",
    ] {
        assert!(h.contains(label), "report lacks {label}");
    }
    // The table carries the JSON's validation numbers.
    for m in methods {
        let sse = m["validation"]["sse"]["q1"].as_f64().expect("sse");
        assert!(
            h.contains(&format!("<td>{sse:.4}</td>")),
            "table lacks Σe²(q1) = {sse:.4} of {}",
            m["id"]
        );
        let b1 = vector(m, "beta")[0];
        assert!(
            h.contains(&format!("{b1:.5} ± ")),
            "β table lacks β1 of {}",
            m["id"]
        );
    }
    assert_eq!(
        h.matches("<svg ").count(),
        7,
        "q1, q2, τ1, τ2, a_x, a_y, g_z"
    );
    for caption in [
        "q1 [rad]: measured (Hall) vs simulated",
        "q2 [rad]: measured (Hall) vs simulated",
        "predicted pivot torque τ1",
        "knee torque τ2",
        "IMU a_x",
        "IMU a_y",
        "IMU g_z",
    ] {
        assert!(h.contains(caption), "report lacks the plot `{caption}`");
    }
    assert!(
        h.contains("windowed simulation of the ML-latent-q1 model"),
        "the IMU plots must say where the prediction comes from"
    );
    let polylines = attr_values(&h, "polyline", "points");
    // q1/q2/τ1/τ2 plots: measured + best + WLS-Hall (when different); IMU plots: measured + model.
    assert!(polylines.len() >= 2 * 7, "{} polylines", polylines.len());
    let samples = report["samples_validation"].as_u64().expect("n") as usize;
    assert!(
        samples > 2000,
        "the session must be long enough to need decimation"
    );
    for p in &polylines {
        let n = p.split(' ').count();
        assert!((2..=2000).contains(&n), "a polyline of {n} points");
    }

    // --- URDF: the best method's physical parameters, within the identification error of the truth.
    let u = std::fs::read_to_string(&urdf).expect("urdf");
    let label = best["label"].as_str().expect("label");
    assert!(
        u.contains(&format!("method {label}")),
        "comment names the method:\n{u}"
    );
    assert!(u.contains("m1 and m2 are taken from the rig file"));
    let truth: LegParams = RigConfig::default().leg.params();
    let [(m1, lc1, i1), (m2, lc2, i2)] = urdf_inertials(&u);
    assert_eq!((m1, m2), (truth.m1, truth.m2), "masses are the rig's");
    let beta = vector(best, "beta");
    let expect = physical_from_beta(&beta, &KnownGeometry::from_params(&truth)).expect("physical");
    // The URDF holds the values implied by the reported β̂ (to the last bits: serde_json's default
    // float parser may be one ulp off).
    for (a, b) in [
        (lc1, expect.lc1),
        (i1, expect.i1),
        (lc2, expect.lc2),
        (i2, expect.i2),
    ] {
        assert!((a - b).abs() <= 1e-12 * b.abs(), "{a} vs {b}");
    }
    // Within the identification error: 4 propagated σ(β̂), or the first-order image of the actual β̂
    // error, whichever is larger (the σ of a filtered-data estimator ignores its small bias).
    let sig = physical_sigma(&expect, &vector(best, "sigma"));
    let err = physical_sigma(&expect, &(beta - truth.beta()).abs());
    for (k, (name, est, tru)) in [
        ("lc1", lc1, truth.lc1),
        ("I1", i1, truth.i1),
        ("lc2", lc2, truth.lc2),
        ("I2", i2, truth.i2),
    ]
    .into_iter()
    .enumerate()
    {
        let tol = (4.0 * sig[k]).max(1.5 * err[k]);
        eprintln!(
            "{name}: {est:.6} vs truth {tru:.6} (|e| = {:.2e}, 4σ = {:.2e}, tol {tol:.2e})",
            (est - tru).abs(),
            4.0 * sig[k]
        );
        assert!(
            (est - tru).abs() <= tol,
            "{name}: {est} vs {tru}, tolerance {tol}"
        );
        // And a plain relative bound, so a wild estimate with a wild σ cannot pass.
        let rel = if name.starts_with('I') { 0.05 } else { 0.01 };
        assert!(
            (est - tru).abs() <= rel * tru.abs(),
            "{name}: {est} vs {tru} (> {} %)",
            rel * 100.0
        );
    }
    let dampings = attr_values(&u, "dynamics", "damping");
    assert_eq!(dampings.len(), 2);
    let d_knee: f64 = dampings[1].parse().expect("damping");
    assert!(
        (d_knee - beta[6].max(0.0)).abs() <= 1e-12 * beta[6].abs(),
        "knee damping is β7"
    );
}

#[test]
fn with_the_knee_s_pivot_noise_the_latent_ml_chooses_no_level() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = simulate(dir.path(), "6", "8");
    let json = dir.path().join("r.json");
    let printed = identify(
        &csv,
        &[
            "--methods",
            "ml_latent",
            "--pivot-noise",
            "knee",
            "--json",
            json.to_str().expect("utf-8"),
        ],
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let m = &report["methods"][0];
    assert_eq!(m["id"], "ml_latent");
    assert!(m["beta"].is_array(), "{m}");
    assert!(m.get("pivot_sigma_nm").is_none(), "{m}");
    assert!(!printed.contains("pivot row's noise level"), "{printed}");
}

#[test]
fn urdf_method_choice_loads_in_pinocchio_and_mujoco() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = simulate(dir.path(), "6", "8");
    let (json, urdf) = (dir.path().join("r.json"), dir.path().join("r.urdf"));
    identify(
        &csv,
        &[
            "--methods",
            "wls_hall,wls_imu",
            "--json",
            json.to_str().expect("utf-8"),
            "--urdf",
            urdf.to_str().expect("utf-8"),
            "--urdf-method",
            "wls_imu",
        ],
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let m = &report["methods"][1];
    assert_eq!(m["id"], "wls_imu");
    let u = std::fs::read_to_string(&urdf).expect("urdf");
    assert!(u.contains("method WLS-IMU (wls_imu)"), "{u}");
    let truth = RigConfig::default().leg.params();
    let expect = physical_from_beta(&vector(m, "beta"), &KnownGeometry::from_params(&truth))
        .expect("physical");
    // Independent readers: Pinocchio's URDF parser (mass, centre of mass, inertia about it)
    // and MuJoCo's URDF import (body mass and centre of mass).
    let script = r#"
import sys, numpy as np, pinocchio as pin, mujoco
path = sys.argv[1]
model = pin.buildModelFromUrdf(path)
out = []
for j in (1, 2):
    I = model.inertias[j]
    out += [I.mass, -I.lever[2], I.inertia[1, 1]]
m = mujoco.MjModel.from_xml_path(path)
for name in ("link1", "link2"):
    b = m.body(name)
    out += [float(b.mass[0]), -float(b.ipos[2])]
print(" ".join(repr(float(x)) for x in out))
"#;
    let out = Command::new(leg_tests::python())
        .args(["-c", script])
        .arg(&urdf)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "python failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(|x| x.parse().expect("number"))
        .collect();
    assert_eq!(v.len(), 10, "{v:?}");
    let close = |a: f64, b: f64, what: &str| {
        assert!(
            (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
            "{what}: {a} vs {b}"
        )
    };
    close(v[0], expect.m1, "pinocchio m1");
    close(v[1], expect.lc1, "pinocchio lc1");
    close(v[2], expect.i1, "pinocchio I1");
    close(v[3], expect.m2, "pinocchio m2");
    close(v[4], expect.lc2, "pinocchio lc2");
    close(v[5], expect.i2, "pinocchio I2");
    close(v[6], expect.m1, "mujoco m1");
    close(v[7], expect.lc1, "mujoco lc1");
    close(v[8], expect.m2, "mujoco m2");
    close(v[9], expect.lc2, "mujoco lc2");

    // Masses incompatible with β̂ (a link 2 ten times lighter needs lc2 = β5/m2 so long that
    // I2 = β2 − β5²/m2 < 0): the export fails and says why, after the JSON is written.
    let rig = dir.path().join("light.toml");
    std::fs::write(&rig, "[leg]\nm2_kg = 0.08\n").expect("rig");
    let bad = dir.path().join("bad.urdf");
    let json2 = dir.path().join("r2.json");
    let out = leg()
        .arg("identify")
        .arg(&csv)
        .args(["--split", "0.6", "--methods", "wls_hall", "--rig"])
        .arg(&rig)
        .arg("--json")
        .arg(&json2)
        .arg("--urdf")
        .arg(&bad)
        .output()
        .expect("run leg identify");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("inertia of link 2"), "{err}");
    assert!(json2.exists() && !bad.exists());
}
