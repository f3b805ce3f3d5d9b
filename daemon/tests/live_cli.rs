//! `leg watch` and `leg bench-live` end to end against `leg live-demo`.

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

#[test]
fn bench_live_reports_latency_for_each_subscriber_count() {
    let out = leg()
        .args([
            "bench-live",
            "--seconds",
            "1",
            "--subscribers",
            "1,3",
            "--rate",
            "500",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reports: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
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
