//! `leg study identify` and `leg study walker` run and print their tables (tiny run counts; the
//! figures of docs/identification-methods.md come from the full runs).

use std::process::Command;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

#[test]
fn identify_study_prints_bias_spread_and_validation_per_method() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("study.json");
    let o = leg()
        .args([
            "study",
            "identify",
            "--runs",
            "2",
            "--seconds",
            "6",
            "--json",
        ])
        .arg(&json)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    for label in [
        "WLS-Hall",
        "WLS-IMU",
        "MLE-IMU",
        "ML-latent-q1",
        "RLS",
        "HEKF",
        "Σe²(q1)",
    ] {
        assert!(out.contains(label), "{label} missing:\n{out}");
    }
    assert!(out.contains("2 runs of 6 s"), "{out}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["runs"], 2);
}

#[test]
fn walker_study_prints_table_3_3() {
    let o = leg()
        .args(["study", "walker", "--runs", "3"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("3 runs per case × 4 cases"), "{out}");
    for m in ["MLE", "WLS-FCD", "RLS", "HEKF"] {
        assert!(out.contains(m), "{m} missing:\n{out}");
    }
}
