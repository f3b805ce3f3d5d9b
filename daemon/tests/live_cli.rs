//! `leg watch` and `leg perf-live` end to end against `leg live-demo`, and `leg perf-daemon` (short).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use serde_json::Value;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

fn start_demo(prefix: &str) -> Child {
    let mut child = leg()
        .args([
            "live-demo",
            "--service-prefix",
            prefix,
            "--rate",
            "100",
            "--seconds",
            "60",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .expect("spawn leg live-demo");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("publishing"), "{line:?}");
    child
}

#[test]
fn watch_without_a_daemon_fails_with_a_clear_message() {
    let prefix = format!("leg-test-{}-nodaemon", std::process::id());
    let out = leg()
        .args([
            "watch",
            "--service-prefix",
            &prefix,
            "--once",
            "--timeout",
            "0.5",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no daemon is publishing"), "{err}");
    assert!(err.contains(&prefix), "{err}");
}

#[test]
fn watch_once_prints_one_json_sample_and_count_stops_after_n() {
    let prefix = format!("leg-test-{}-watch", std::process::id());
    let mut demo = start_demo(&prefix);
    let once = leg()
        .args(["watch", "--service-prefix", &prefix, "--once"])
        .output()
        .unwrap();
    let counted = leg()
        .args([
            "watch",
            "--service-prefix",
            &prefix,
            "--count",
            "3",
            "--json",
            "--rate",
            "20",
        ])
        .output()
        .unwrap();
    let _ = demo.kill();
    let _ = demo.wait();

    assert!(
        once.status.success(),
        "{}",
        String::from_utf8_lossy(&once.stderr)
    );
    let text = String::from_utf8_lossy(&once.stdout);
    assert_eq!(text.lines().count(), 1, "{text}");
    let v: Value = serde_json::from_str(text.trim()).unwrap();
    assert_eq!(v["version"], 1);
    assert!(v["cycle"].is_u64());
    assert!(v["phase_name"].is_string());

    assert!(
        counted.status.success(),
        "{}",
        String::from_utf8_lossy(&counted.stderr)
    );
    let text = String::from_utf8_lossy(&counted.stdout);
    let states: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| v.get("event").is_none())
        .collect();
    assert_eq!(states.len(), 3, "{text}");
    let cycles: Vec<u64> = states
        .iter()
        .map(|v| v["cycle"].as_u64().unwrap())
        .collect();
    assert!(cycles.windows(2).all(|w| w[1] > w[0]), "{cycles:?}");
}

/// Run a benchmark command with `--json` and parse its list of reports (one per client count).
fn json_reports(args: &[&str]) -> Vec<Value> {
    let out = leg().args(args).arg("--json").output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn perf_live_reports_latency_for_each_subscriber_count() {
    let reports = json_reports(&[
        "perf-live",
        "--seconds",
        "1",
        "--subscribers",
        "1,3",
        "--rate",
        "500",
    ]);
    assert_eq!(reports.len(), 2);
    for (r, n) in reports.iter().zip([1usize, 3]) {
        assert_eq!(r["subscribers"], n);
        let published = r["published"].as_u64().unwrap();
        assert!(published >= 100, "{r}");
        let received = r["received"].as_array().unwrap();
        assert_eq!(received.len(), n);
        for got in received {
            // Safe overflow may drop samples under heavy load, but most arrive.
            assert!(got.as_u64().unwrap() * 2 >= published, "{r}");
        }
        let lat = &r["latency_ns"];
        assert!(lat["n"].as_u64().unwrap() > 0);
        assert!(lat["p50"].as_u64().unwrap() <= lat["p99"].as_u64().unwrap());
        assert!(r["publish_cost_ns"]["n"].as_u64().unwrap() >= published);
    }
}

#[test]
fn perf_daemon_reports_timing_cpu_wakeups_and_bus_load_per_client_count() {
    // A session per client count on the simulated bench in real time, beside a bare loop; the report
    // holds what docs/performance.md quotes.
    let reports = json_reports(&["perf-daemon", "--seconds", "2", "--subscribers", "0,2"]);
    assert_eq!(reports.len(), 2);
    for (r, n) in reports.iter().zip([0u64, 2]) {
        assert_eq!(r["subscribers"], n);
        // The default `--cpu auto`: the benchmark's daemon side is on one CPU.
        assert_eq!(r["pinned"], true, "{r}");
        assert_eq!(r["cpus"].as_array().map(Vec::len), Some(1), "{r}");
        // The default `--client-cpus others`: the clients stay off the daemon's CPU when there is
        // another one to run on.
        let clients = r["client_cpus"].as_array().unwrap();
        if leg_daemon::rt::sched::current_cpus().len() > 1 {
            assert!(!clients.contains(&r["cpus"][0]), "{r}");
        }
        let cycles = r["cycles"].as_u64().unwrap();
        assert!(cycles > 0, "{r}");
        // The bare loop ran beside the session and was measured.
        assert!(r["bare_cycles"].as_u64().unwrap() > 0, "{r}");
        for key in ["control", "io", "bare_loop"] {
            assert!(r["cpu_percent"][key].is_f64(), "{key}: {r}");
            assert!(r["wakeups_per_s"][key].is_f64(), "{key}: {r}");
        }
        // The default CPU wake-up latency limit (0 µs) was held when the device can be opened, and
        // the idle loop's polling share is reported for every CPU that has a polling state (whether
        // a CPU was idle at all depends on what else the machine ran, so no share is required).
        if std::fs::File::options()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .is_ok()
        {
            assert_eq!(r["cpu_latency_us_held"], 0, "{r}");
            // On the daemon's one CPU when the machine has others and its QoS file is writable.
            if let Some(on) = r["cpu_latency_cpus"].as_array() {
                assert_eq!(on, r["cpus"].as_array().unwrap(), "{r}");
            }
        } else {
            assert!(r["cpu_latency_us_held"].is_null(), "{r}");
        }
        let poll = r["idle_poll_percent_per_cpu"].as_object().unwrap();
        let has_poll_state =
            std::fs::read_to_string("/sys/devices/system/cpu/cpu0/cpuidle/state0/name")
                .is_ok_and(|n| n.trim() == "POLL");
        assert_eq!(!poll.is_empty(), has_poll_state, "{r}");
        assert!(
            poll.values()
                .all(|v| (0.0..=101.0).contains(&v.as_f64().unwrap())),
            "{r}"
        );
        // A host stall beyond the watchdogs may end a session early (a fault in the report); the
        // figures are checked on sessions that ran to the end.
        if r["fault"].is_null() && cycles > 1500 {
            for key in ["control", "io", "bare_loop"] {
                assert!(r["cpu_percent"][key].as_f64().unwrap() > 0.0, "{key}: {r}");
                assert!(
                    r["wakeups_per_s"][key].as_f64().unwrap() > 0.0,
                    "{key}: {r}"
                );
            }
            // The bare loop, like the control thread, wakes about once per period, and what one
            // of its wake-ups costs is reported (the floor the daemon's figures are read against).
            let b = r["wakeups_per_s"]["bare_loop"].as_f64().unwrap();
            assert!(b > 300.0 && b < 1500.0, "bare-loop wake-ups {b}/s: {r}");
            let per = r["cpu_us_per_wakeup"]["bare_loop"].as_f64().unwrap();
            assert!(
                per > 0.0 && per < 1000.0,
                "{per} µs per bare-loop wake-up: {r}"
            );
            assert!(
                r["daemon_cpu_over_bare_loop"].as_f64().unwrap() > 0.0,
                "{r}"
            );
            // About one wake-up of the control thread per period: it sleeps to each deadline.
            let w = r["wakeups_per_s"]["control"].as_f64().unwrap();
            assert!(w > 300.0 && w < 1500.0, "control wake-ups {w}/s: {r}");
            // RPDO + SYNC per cycle from the host: 33.5 % of 1 Mbit/s with the drive's answers.
            let tx = r["can_frames_per_cycle"]["host_tx"].as_f64().unwrap();
            assert!((tx - 2.0).abs() < 0.05, "{tx} frames per cycle: {r}");
            let load = r["bus_load_percent_1mbit"]["nominal"].as_f64().unwrap();
            assert!((30.0..37.0).contains(&load), "bus load {load}: {r}");
        }
    }
}
