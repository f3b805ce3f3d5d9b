//! `leg estimate` end to end: `leg sim` writes a session (MCAP and CSV), `leg estimate` runs the filters
//! over it and reports RMSE against Hall as a table and as the JSON of `docs/estimation.md`.

use std::path::Path;
use std::process::Command;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

fn sim(out: &Path, seconds: &str, seed: &str) {
    let st = leg()
        .args(["sim", "--seconds", seconds, "--seed", seed, "-o"])
        .arg(out)
        .status()
        .expect("run leg sim");
    assert!(st.success(), "leg sim failed");
}

#[test]
fn estimate_scores_ukf_and_ekf_on_a_simulated_mcap_session() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mcap = dir.path().join("s.mcap");
    sim(&mcap, "6", "3");
    let json = dir.path().join("e.json");
    let out = leg()
        .arg("estimate")
        .arg(&mcap)
        .args(["--sensors", "enc,all", "--json"])
        .arg(&json)
        .output()
        .expect("run leg estimate");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "stderr: {stderr}");
    // No --params: the nominal β is used, with a warning.
    assert!(
        stderr.contains("warning") && stderr.contains("nominal"),
        "{stderr}"
    );
    for s in ["UKF", "EKF", "q1 RMSE", "all×1.10", "±10%"] {
        assert!(stdout.contains(s), "table lacks {s}:\n{stdout}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("valid JSON");
    assert_eq!(v["schema"], "leg-estimate/1");
    assert_eq!(v["params"]["source"], "nominal");
    assert_eq!(v["params"]["beta"].as_array().expect("beta").len(), 9);
    assert!((v["sampling_period_s"].as_f64().expect("ts") - 0.001).abs() < 1e-6);
    let runs = v["runs"].as_array().expect("runs");
    // 2 filters × 2 sensor sets × (correct, all×1.1, ±10 %).
    assert_eq!(runs.len(), 12);
    for r in runs {
        assert!(r["resets"].as_u64().is_some());
        assert!(r["mean_step_us"].as_f64().expect("cost") > 0.0);
        if r["parameters"] == "correct" {
            let e = r["rmse_q1_deg"]
                .as_f64()
                .expect("finite RMSE with correct β");
            assert!(e < 0.5, "{r}");
            assert!(r["rmse_qd1_rad_s"].as_f64().expect("qd1") < 0.1, "{r}");
        }
    }
    let ukf_all = runs
        .iter()
        .find(|r| r["filter"] == "ukf" && r["sensors"] == "all" && r["parameters"] == "correct")
        .expect("ukf all correct");
    assert_eq!(ukf_all["gyro_bias"], true);
}

#[test]
fn estimate_uses_identified_parameters_from_a_csv_session() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("s.csv");
    sim(&csv, "6", "8");
    let params = dir.path().join("id.json");
    let beta = leg_estimator::RigConfig::default().leg.params().beta();
    let list = beta
        .iter()
        .map(|b| format!("{}", b * 1.01))
        .collect::<Vec<_>>()
        .join(",");
    std::fs::write(
        &params,
        format!(
            r#"{{"schema":"leg-identify/1","methods":[{{"id":"wls_imu","error":null,"beta":[{list}]}}]}}"#
        ),
    )
    .expect("write params");
    let json = dir.path().join("e.json");
    let out = leg()
        .arg("estimate")
        .arg(&csv)
        .args(["--filter", "ukf", "--no-robustness", "--params"])
        .arg(&params)
        .arg("--json")
        .arg(&json)
        .output()
        .expect("run leg estimate");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("valid JSON");
    assert_eq!(v["params"]["source"], "identified");
    assert_eq!(v["params"]["method"], "wls_imu");
    assert!((v["params"]["beta"][3].as_f64().expect("β4") - 1.01 * beta[3]).abs() < 1e-12);
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 1);
    assert!(runs[0]["rmse_q1_deg"].as_f64().expect("rmse") < 0.5);

    // The process noise can be set; a malformed value is refused.
    let ok = leg()
        .arg("estimate")
        .arg(&csv)
        .args([
            "--filter",
            "ekf",
            "--no-robustness",
            "--sigma-tau",
            "0.05,0.05",
        ])
        .output()
        .expect("run");
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let bad = leg()
        .arg("estimate")
        .arg(&csv)
        .args(["--sigma-tau", "0.05"])
        .output()
        .expect("run");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--sigma-tau"));

    // Bad arguments are refused with a message.
    let bad = leg()
        .arg("estimate")
        .arg(&csv)
        .args(["--filter", "pf"])
        .output()
        .expect("run");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown filter"));
    let bad = leg()
        .arg("estimate")
        .arg(&csv)
        .args(["--sensors", "gyro"])
        .output()
        .expect("run");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown sensor set"));
}
