//! The Python example (`examples/python/live_subscriber.py`, PyPI `iceoryx2`) reads the live state
//! published by `leg live-demo` and gets exactly the values the Rust side published; its ctypes
//! mirror has the documented layout. Fails (never skips) if Python or iceoryx2 is missing.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

use leg_daemon::live::demo::demo_state;
use serde_json::Value;

fn example() -> std::path::PathBuf {
    leg_tests::workspace_root().join("examples/python/live_subscriber.py")
}

fn run_example(args: &[&str]) -> String {
    let out = Command::new(leg_tests::python())
        .arg(example())
        .args(args)
        .output()
        .expect("run the Python example");
    assert!(
        out.status.success(),
        "live_subscriber.py {args:?} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn python_ctypes_mirror_has_the_rust_layout() {
    let out = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["live-demo", "--print-layout"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let rust: Value = serde_json::from_slice(&out.stdout).unwrap();
    let py: Value = serde_json::from_str(&run_example(&["--check-layout"])).unwrap();
    for key in ["type_name", "size", "align"] {
        assert_eq!(rust[key], py[key], "{key}");
    }
    let rf = rust["fields"].as_array().unwrap();
    let pf = py["fields"].as_array().unwrap();
    assert_eq!(rf.len(), pf.len());
    for (r, p) in rf.iter().zip(pf) {
        for key in ["name", "offset", "size"] {
            assert_eq!(r[key], p[key], "field {} {key}", r["name"]);
        }
    }
}

fn close(a: f64, b: &Value) -> bool {
    match b.as_f64() {
        Some(b) => (a - b).abs() <= 1e-12 * (1.0 + a.abs()),
        None => a.is_nan() && b.is_null(),
    }
}

#[test]
fn python_subscriber_receives_the_published_values_and_events() {
    let prefix = format!("leg-test-{}-python", std::process::id());
    let mut demo = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args([
            "live-demo",
            "--service-prefix",
            &prefix,
            "--rate",
            "200",
            "--seconds",
            "60",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn leg live-demo");
    let mut line = String::new();
    BufReader::new(demo.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("publishing"), "{line:?}");

    let out = run_example(&[
        "--service-prefix",
        &prefix,
        "--count",
        "40",
        "--rate",
        "0",
        "--json",
        "--events",
        "--timeout",
        "20",
    ]);
    let _ = demo.kill();
    let _ = demo.wait();

    let lines: Vec<Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    let states: Vec<&Value> = lines
        .iter()
        .filter(|v| v.get("cycle").is_some() && v.get("event").is_none())
        .collect();
    let events: Vec<&Value> = lines.iter().filter(|v| v.get("event").is_some()).collect();
    assert_eq!(states.len(), 40);
    let mut last_cycle = None;
    for s in &states {
        let cycle = s["cycle"].as_u64().unwrap();
        let time_ns = s["time_ns"].as_u64().unwrap();
        let want = demo_state(cycle, time_ns);
        assert_eq!(s["version"], 1);
        assert_eq!(s["size"], 208);
        assert_eq!(
            s["phase"].as_u64(),
            Some(u64::from(want.phase)),
            "cycle {cycle}"
        );
        assert_eq!(s["fault_flags"].as_u64(), Some(u64::from(want.fault_flags)));
        assert_eq!(
            s["estimate_valid"].as_u64(),
            Some(u64::from(want.estimate_valid))
        );
        let scalars = [
            ("q2_optical", want.q2_optical),
            ("q1_hall", want.q1_hall),
            ("q2_hall", want.q2_hall),
            ("motor_current", want.motor_current),
            ("knee_torque_measured", want.knee_torque_measured),
            ("knee_torque_commanded", want.knee_torque_commanded),
            ("estimate_q1", want.estimate_q1),
            ("estimate_q2", want.estimate_q2),
            ("estimate_dq1", want.estimate_dq1),
            ("estimate_dq2", want.estimate_dq2),
        ];
        for (name, v) in scalars {
            assert!(
                close(v, &s[name]),
                "cycle {cycle} {name}: rust {v} python {}",
                s[name]
            );
        }
        for i in 0..3 {
            assert!(
                close(want.accel[i], &s["accel"][i]),
                "cycle {cycle} accel[{i}]"
            );
            assert!(
                close(want.gyro[i], &s["gyro"][i]),
                "cycle {cycle} gyro[{i}]"
            );
        }
        assert!(s["publish_time_ns"].as_u64().unwrap() >= time_ns);
        if let Some(prev) = last_cycle {
            assert!(cycle > prev, "cycles must increase: {prev} then {cycle}");
        }
        last_cycle = Some(cycle);
    }
    // The start event was emitted before the subscriber existed: it comes from the events history.
    let started = events
        .iter()
        .find(|e| e["event"] == "experiment_started")
        .expect("experiment_started event");
    assert_eq!(started["text"], "live-demo");
    assert_eq!(started["seq"], 0);
}
