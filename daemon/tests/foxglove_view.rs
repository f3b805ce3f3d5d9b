//! The live view and the viewer channels, checked with real clients rather than the project's own
//! code: a Python Foxglove WebSocket client (`websockets`, `foxglove-schemas-protobuf`) watches a
//! `legd --sim` session beside a client that hangs, and Python `mcap` + `foxglove-schemas-protobuf`
//! read the recording's viewer channels back; the layout in `configs/foxglove/` names only channels,
//! fields and frames the recordings have. Fails (never skips) if the Python peers are missing.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

fn experiment(dir: &Path, seconds: f64) -> PathBuf {
    let p = dir.join("watch.toml");
    std::fs::write(
        &p,
        format!(
            r#"name = "watch"
duration_s = {seconds}
ramp_s = 0.3
mode = "torque"
[excitation]
kind = "multisine"
components = [{{ freq_hz = 0.67, amplitude = 0.2, phase_rad = 0.0 }}, {{ freq_hz = 1.9, amplitude = 0.08, phase_rad = 0.5 }}]
"#
        ),
    )
    .unwrap();
    p
}

struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Read `stderr` until a line contains `want`; returns that line.
fn wait_for_line(stderr: &mut BufReader<ChildStderr>, want: &str, what: &str) -> String {
    let t0 = Instant::now();
    let mut line = String::new();
    loop {
        line.clear();
        let n = stderr.read_line(&mut line).unwrap();
        assert!(n > 0, "{what} ended before printing {want:?}");
        if line.contains(want) {
            return line;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "{what}: no {want:?}"
        );
    }
}

fn python_client(url: &str, args: &[&str]) -> (Kill, BufReader<ChildStderr>) {
    let script = leg_tests::workspace_root().join("tests/python/foxglove_live_client.py");
    let mut child = Command::new(leg_tests::python())
        .arg(script)
        .arg(url)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the Python Foxglove client");
    let mut err = BufReader::new(child.stderr.take().unwrap());
    wait_for_line(&mut err, "subscribed", "the Python client");
    (Kill(child), err)
}

fn json(s: &str) -> Value {
    serde_json::from_str(s).unwrap_or_else(|e| panic!("not JSON ({e}): {s}"))
}

fn check_layout(recording: &Path) -> Value {
    let layout = leg_tests::workspace_root().join("configs/foxglove/leg.json");
    json(&leg_tests::run_python(
        "foxglove_layout_check.py",
        &[layout.to_str().unwrap(), recording.to_str().unwrap()],
    ))
}

/// The recording's viewer channels against its own raw channels: every transform's angles are the
/// sensor (q1) and drive (q2) messages whose log times are its stamps; a log line per event.
fn check_recording(rec: &Value, seconds: f64) {
    let t = &rec["transforms"];
    let n = t["count"].as_u64().unwrap() as f64;
    // At most one per 10 ms of host time: 100 Hz, less the sample-time jitter.
    assert!(n >= 80.0 * seconds && n <= 101.0 * seconds + 2.0, "{t}");
    assert_eq!(t["unmatched"], 0, "{t}");
    assert!(t["max_err_q1"].as_f64().unwrap() < 1e-9, "{t}");
    assert!(t["max_err_q2"].as_f64().unwrap() < 1e-9, "{t}");
    assert_eq!(t["frames_ok"], true, "{t}");
    let logs = &rec["logs"];
    assert_eq!(
        logs["count"].as_u64().unwrap(),
        logs["events"].as_u64().unwrap() + logs["faults"].as_u64().unwrap(),
        "{logs}"
    );
    assert!(logs["events"].as_u64().unwrap() >= 2, "{logs}");
    for topic in ["/leg/transforms", "/leg/scene", "/leg/log"] {
        let schema = rec["schemas"][topic].as_str().unwrap_or_default();
        assert!(schema.starts_with("foxglove."), "{topic}: {schema:?}");
    }
}

#[test]
fn a_viewer_on_legd_sees_the_angles_the_recording_holds_and_a_hung_one_costs_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("legd.sock");
    let out_dir = dir.path().join("sessions");
    let mut legd = Command::new(env!("CARGO_BIN_EXE_legd"))
        .args([
            "--sim",
            "--no-live",
            "--foxglove",
            "127.0.0.1:0",
            "--socket",
        ])
        .arg(&sock)
        .arg("--output-dir")
        .arg(&out_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut legd_err = BufReader::new(legd.stderr.take().unwrap());
    let legd = Kill(legd);
    let line = wait_for_line(&mut legd_err, "legd: listening", "legd");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .unwrap_or_else(|| panic!("no ws:// address in {line:?}"))
        .trim_end_matches([',', ';'])
        .to_string();
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");
    // Keep reading legd's log so that it never blocks on a full pipe.
    std::thread::spawn(move || for _ in legd_err.lines() {});

    let seconds = 4.0;
    let (viewer, _viewer_err) = python_client(&url, &["--until", "stop: ", "--seconds", "90"]);
    let (_hung, _hung_err) = python_client(&url, &["--stall", "--seconds", "90"]);
    let exp = experiment(dir.path(), seconds);
    let run = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["run", "--json", "--socket"])
        .arg(&sock)
        .arg(&exp)
        .args(["-o", "watched.mcap"])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "leg run: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report = json(&String::from_utf8_lossy(&run.stdout));
    assert!(report["fault"].is_null(), "{report}");
    assert_eq!(report["dropped_cycle_records"], 0, "{report}");
    assert_eq!(report["recorder_dropped"], 0, "{report}");

    let mut viewer = viewer;
    let mut live = String::new();
    std::io::Read::read_to_string(&mut viewer.0.stdout.take().unwrap(), &mut live).unwrap();
    let status = viewer.0.wait().unwrap();
    assert!(status.success(), "the Python client failed: {live}");
    let v = json(&live);
    assert_eq!(v["subprotocol"], "foxglove.sdk.v1");
    assert_eq!(v["saw_until"], true, "no stop line: {}", v["logs"]);
    // Read-only: the server offers clients nothing but subscriptions.
    assert_eq!(
        v["server_info"]["capabilities"],
        serde_json::json!([]),
        "{}",
        v["server_info"]
    );
    let transforms = v["transforms"].as_array().unwrap();
    let n = transforms.len() as f64;
    assert!(
        n >= 80.0 * seconds && n <= 110.0 * seconds,
        "{n} live transforms in {seconds} s"
    );
    for t in transforms {
        assert!(
            (t["l1"].as_f64().unwrap() - leg_estimator::RigConfig::default().leg.l1_m).abs()
                < 1e-12
        );
    }
    let entities: Vec<&str> = v["scene_entities"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for e in [
        "platform",
        "link1",
        "link2",
        "imu",
        "link1_estimate",
        "link2_estimate",
    ] {
        assert!(entities.contains(&e), "{e} not in {entities:?}");
    }
    let logs: Vec<&str> = v["logs"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|l| l["message"].as_str())
        .collect();
    assert!(
        logs.iter().any(|l| l.starts_with("start: watch")),
        "{logs:?}"
    );
    assert!(logs.iter().any(|l| l.starts_with("phase: ")), "{logs:?}");
    for topic in [
        "/sensors/board",
        "/drive/feedback",
        "/control/torque_command",
        "/estimate/live",
    ] {
        let c = v["counts"][topic].as_u64().unwrap_or(0) as f64;
        assert!(c >= 80.0 * seconds, "{topic}: {c} live messages");
    }

    let recording = out_dir.join("watched.mcap");
    let live_path = dir.path().join("live.json");
    std::fs::write(&live_path, &live).unwrap();
    let rec = json(&leg_tests::run_python(
        "foxglove_recording.py",
        &[
            recording.to_str().unwrap(),
            "--live",
            live_path.to_str().unwrap(),
        ],
    ));
    check_recording(&rec, seconds);
    // Every live transform is a recorded sample, angle for angle.
    let l = &rec["live"];
    assert_eq!(l["matched"], l["transforms"], "{l}");
    assert!(l["max_err_q1"].as_f64().unwrap() < 1e-9, "{l}");
    let layout = check_layout(&recording);
    assert_eq!(layout["ok"], true, "{layout}");
    assert_eq!(
        layout["optional_missing"],
        serde_json::json!([]),
        "{layout}"
    );
    drop(legd);
}

#[test]
fn leg_sim_recordings_carry_the_leg_picture_and_the_layout_fits_them() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("sim.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["sim", "--seconds", "3", "-o"])
        .arg(&rec)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = json(&leg_tests::run_python(
        "foxglove_recording.py",
        &[rec.to_str().unwrap()],
    ));
    check_recording(&r, 3.0);
    // No online estimate in a simulation: no estimated leg in the drawing.
    assert_eq!(
        r["scenes"],
        serde_json::json!([["imu", "link1", "link2", "platform"]]),
        "{r}"
    );
    let layout = check_layout(&rec);
    assert_eq!(layout["ok"], true, "{layout}");
}

#[test]
fn an_endpoint_beyond_the_machine_is_announced_and_a_bad_address_refused() {
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), 0.8);
    let out = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["run", "--sim", "--no-live", "--foxglove", "0.0.0.0:0"])
        .arg(&exp)
        .arg("-o")
        .arg(dir.path().join("wide.mcap"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("beyond this machine"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["run", "--sim", "--foxglove", "bench-pc"])
        .arg(&exp)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("HOST:PORT"), "{err}");
    assert!(!dir.path().join("sessions").exists());
}
