//! `leg discrepancy` end to end: a simulated session with a hidden effect must come out with that
//! effect named, fitted near its simulated size and the held-out gap shrunk; a clean session must
//! come out with nothing added; bad input must fail with a message naming the problem.

use std::path::Path;
use std::process::{Command, Output};
use std::time::Instant;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

/// Simulate `seconds` of the default experiment with `rig` (None: the default rig) into `out`.
fn sim(rig: Option<&Path>, seconds: &str, seed: &str, out: &Path) {
    let mut c = leg();
    c.arg("sim");
    if let Some(r) = rig {
        c.arg("--rig").arg(r);
    }
    let st = c
        .args(["--seconds", seconds, "--seed", seed, "-o"])
        .arg(out)
        .status()
        .expect("run leg sim");
    assert!(st.success(), "leg sim failed");
}

fn discrepancy(session: &Path, extra: &[&str], json: &Path, report: Option<&Path>) -> Output {
    let mut c = leg();
    c.arg("discrepancy")
        .arg(session)
        .args(extra)
        .arg("--json")
        .arg(json);
    if let Some(r) = report {
        c.arg("--report").arg(r);
    }
    let start = Instant::now();
    let out = c.output().expect("run leg discrepancy");
    eprintln!(
        "leg discrepancy {} took {:.1} s",
        session.display(),
        start.elapsed().as_secs_f64()
    );
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("json file")).expect("valid JSON")
}

#[test]
fn hidden_cogging_is_named_fitted_and_closes_the_gap() {
    let dir = tempfile::tempdir().expect("tempdir");
    let base = include_str!("../../configs/rig.toml");
    let off = "[effects.cogging]\nenabled = false";
    assert!(
        base.contains(off),
        "configs/rig.toml changed its cogging section"
    );
    let rig = dir.path().join("cogging.toml");
    std::fs::write(&rig, base.replace(off, "[effects.cogging]\nenabled = true")).expect("write");
    let mcap = dir.path().join("s.mcap");
    sim(Some(&rig), "30", "3", &mcap);
    let json = dir.path().join("out.json");
    let html = dir.path().join("out.html");
    let out = discrepancy(&mcap, &["--split", "0.6"], &json, Some(&html));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("Iteration 1"), "{stdout}");
    assert!(stdout.contains("cogging"), "{stdout}");

    let v = read_json(&json);
    assert_eq!(v["schema"], "leg-discrepancy/1");
    assert_eq!(v["validation_source"]["kind"], "split");
    let first = &v["iterations"][0]["verdict"];
    assert_eq!(first["kind"], "effect", "{first}");
    assert_eq!(first["effect"], "cogging", "{first}");
    let e0 = &v["effects"][0];
    assert_eq!(e0["effect"], "cogging");
    let param = |name: &str| {
        e0["parameters"]
            .as_array()
            .expect("parameters")
            .iter()
            .find(|p| p["name"] == name)
            .and_then(|p| p["value"].as_f64())
            .unwrap_or_else(|| panic!("no {name} in {e0}"))
    };
    let amplitude = param("cogging_sin_nm").hypot(param("cogging_cos_nm"));
    assert!(
        (amplitude - 0.03).abs() < 0.2 * 0.03,
        "cogging amplitude {amplitude} N·m, simulated 0.03"
    );
    let reduction = v["gaps"]["gap"]["reduction_percent"]
        .as_f64()
        .expect("reduction");
    assert!(reduction > 50.0, "gap reduction {reduction} %");

    let page = std::fs::read_to_string(&html).expect("html report");
    assert!(page.contains("<svg"));
    assert!(page.contains("cogging"));
    assert!(!page.contains("<script"), "the report must not run scripts");
    assert!(!page.contains("http://") && !page.contains("https://"));
}

#[test]
fn clean_session_adds_nothing() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mcap = dir.path().join("clean.mcap");
    sim(None, "30", "3", &mcap);
    let json = dir.path().join("out.json");
    discrepancy(&mcap, &["--split", "0.6", "--no-diagnostics"], &json, None);
    let v = read_json(&json);
    assert_eq!(
        v["final_verdict"]["kind"], "no_significant_missing_effect",
        "{}",
        v["final_verdict"]
    );
    assert_eq!(v["effects"].as_array().map(Vec::len), Some(0));
    assert!(v["diagnostics"].is_null());
}

#[test]
fn bad_input_is_rejected_with_a_clear_message() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("short.csv");
    sim(None, "2", "1", &csv);
    let run = |args: &[&std::ffi::OsStr]| {
        let out = leg()
            .arg("discrepancy")
            .args(args)
            .output()
            .expect("run leg discrepancy");
        assert!(!out.status.success(), "{args:?} should fail");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = run(&[csv.as_os_str(), "--split".as_ref(), "1.5".as_ref()]);
    assert!(err.contains("--split"), "{err}");

    let missing = dir.path().join("nope.mcap");
    let err = run(&[missing.as_os_str()]);
    assert!(err.contains(&missing.display().to_string()), "{err}");

    // 2 s split 70/30 leaves less than the minimum on both sides.
    let err = run(&[csv.as_os_str()]);
    assert!(err.contains("identification data is too short"), "{err}");
}
