//! CLI-level tests of the recorder commands: CSV → MCAP → CSV round trips, `leg sim` sessions decoded
//! by the Python `mcap` + `mcap-protobuf-support` packages, `leg inspect`, and crash recovery of a
//! writer killed with SIGKILL.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use leg_estimator::interchange::read_csv_file;
use leg_recorder::Session;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().expect("run leg");
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn sim(dir: &Path, name: &str, seconds: &str, seed: &str, noise: bool) -> PathBuf {
    let p = dir.join(name);
    let mut c = leg();
    c.args(["sim", "--seconds", seconds, "--seed", seed, "-o"])
        .arg(&p);
    if !noise {
        c.arg("--no-noise");
    }
    run_ok(&mut c);
    p
}

/// A rig file that sets only the IMU distance and gravity.
fn minimal_rig(dir: &Path) -> PathBuf {
    let p = dir.join("rig_min.toml");
    std::fs::write(
        &p,
        "[sensors.imu]\ndistance_m = 0.123\n\n[leg]\ngravity_m_s2 = 9.80665\n",
    )
    .unwrap();
    p
}

fn round_trip(noise: bool) {
    let dir = tempfile::tempdir().unwrap();
    let csv = sim(dir.path(), "in.csv", "2.5", "7", noise);
    let rig = minimal_rig(dir.path());
    let mcap = dir.path().join("s.mcap");
    run_ok(
        leg()
            .arg("import")
            .arg(&csv)
            .arg("--rig")
            .arg(&rig)
            .arg("-o")
            .arg(&mcap),
    );
    assert!(mcap.exists() && !dir.path().join("s.mcap.tmp").exists());
    let out = dir.path().join("out.csv");
    run_ok(leg().arg("export").arg(&mcap).arg("-o").arg(&out));

    let a = read_csv_file(&csv).unwrap();
    let b = read_csv_file(&out).unwrap();
    assert_eq!(a.len(), 2500);
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(
            x.values().map(f64::to_bits),
            y.values().map(f64::to_bits),
            "row {k}: {x:?} != {y:?}"
        );
    }
    // Same printed text too (both written in shortest round-trip form).
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap(),
        std::fs::read_to_string(&out).unwrap()
    );
    // The rig from metadata is the minimal file on top of the defaults.
    let s = Session::load(&mcap).unwrap();
    let r = s.rig().unwrap();
    assert_eq!(r.sensors.imu.distance_m, 0.123);
    assert_eq!(r.leg.gravity_m_s2, 9.80665);
    assert_eq!(
        r.leg.l1_m,
        leg_estimator::RigConfig::default().leg.l1_m,
        "unset keys keep their defaults"
    );
    assert!(s.sensors.iter().all(|m| !m.raw_valid));
    assert!(
        s.attachments
            .iter()
            .any(|a| a.name == "rig.toml" && a.data == std::fs::read(&rig).unwrap())
    );
}

#[test]
fn csv_mcap_csv_is_lossless_without_noise() {
    round_trip(false);
}

#[test]
fn csv_mcap_csv_is_lossless_with_noise() {
    round_trip(true);
}

#[test]
fn sim_session_decodes_in_python_channel_by_channel() {
    let dir = tempfile::tempdir().unwrap();
    for (noise, seed) in [(true, "3"), (false, "4")] {
        let mcap = sim(dir.path(), &format!("s{seed}.mcap"), "2", seed, noise);
        let csv = sim(dir.path(), &format!("s{seed}.csv"), "2", seed, noise);
        let out = leg_tests::run_python(
            "recorder_decode.py",
            &[mcap.to_str().unwrap(), csv.to_str().unwrap()],
        );
        let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
        assert_eq!(v["rows"], 2000);
        assert_eq!(v["counts"]["/sensors/board"], 2000);
        assert_eq!(v["noisy"], noise);
    }
}

#[test]
fn sim_mcap_exports_the_same_rows_as_sim_csv() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = sim(dir.path(), "s.mcap", "1", "9", true);
    let csv = sim(dir.path(), "s.csv", "1", "9", true);
    let out = dir.path().join("e.csv");
    run_ok(leg().arg("export").arg(&mcap).arg("-o").arg(&out));
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap(),
        std::fs::read_to_string(&out).unwrap()
    );
    // Resampled at half rate: every other row, on a uniform grid.
    let half = dir.path().join("h.csv");
    run_ok(
        leg()
            .arg("export")
            .arg(&mcap)
            .arg("-o")
            .arg(&half)
            .args(["--rate", "500"]),
    );
    let full = read_csv_file(&csv).unwrap();
    let h = read_csv_file(&half).unwrap();
    assert_eq!(h.len(), 500);
    for (k, r) in h.iter().enumerate() {
        assert_eq!(r.q1_hall, full[2 * k].q1_hall, "grid point {k}");
        assert!((r.t - k as f64 / 500.0).abs() < 1e-12);
    }
}

#[test]
fn inspect_reports_channels_counts_rates_and_metadata() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = sim(dir.path(), "s.mcap", "1.5", "2", true);
    let text = run_ok(leg().arg("inspect").arg(&mcap));
    for needle in [
        "/sensors/board",
        "/drive/feedback",
        "/control/torque_command",
        "/loop/timing",
        "/experiment/events",
        "/faults",
        "/estimate/live",
        "leg.recorder.v1.SensorSample",
        "[rig]",
        "[calibration]",
        "[experiment]",
        "[software]",
        "rig.toml",
        "duration: 1.499",
    ] {
        assert!(text.contains(needle), "`{needle}` missing from:\n{text}");
    }
    let line = text
        .lines()
        .find(|l| l.trim_start().starts_with("/sensors/board ") && l.contains("SensorSample"))
        .unwrap();
    let cols: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(cols[2], "1500");
    let rate: f64 = cols[3].parse().unwrap();
    assert!((rate - 1000.0).abs() < 0.5, "rate {rate}");
}

#[test]
fn import_rejects_a_bad_csv_naming_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("bad.csv");
    std::fs::write(
        &csv,
        "t,tau2,q2_opt,q1_hall,q2_hall,ax,ay,az,gx,gy,gz\n0,0,0,0,0,0,9.8,0,0,0,0\n0.001,x,0,0,0,0,9.8,0,0,0,0\n",
    )
    .unwrap();
    let out = leg()
        .arg("import")
        .arg(&csv)
        .arg("-o")
        .arg(dir.path().join("b.mcap"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 3"), "{err}");
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

#[test]
fn sigkilled_writer_loses_at_most_one_second() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crash.mcap");
    let tmp = dir.path().join("crash.mcap.tmp");
    let mut child = leg()
        .args([
            "perf-recorder",
            "--paced-hz",
            "1000",
            "--seconds",
            "120",
            "-o",
        ])
        .arg(&path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !tmp.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no recording started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let started_ns = unix_ns();
    std::thread::sleep(Duration::from_millis(3300));
    // Child::kill sends SIGKILL on Unix.
    let killed_ns = unix_ns();
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success());
    assert!(
        !path.exists(),
        "a killed writer must not have renamed its file"
    );

    // The damaged file cannot be read as is …
    assert!(Session::load(&tmp).is_err());
    // … but `leg recover` restores it.
    let fixed = dir.path().join("fixed.mcap");
    run_ok(leg().arg("recover").arg(&tmp).arg("-o").arg(&fixed));
    let s = Session::load(&fixed).unwrap();
    assert!(s.sensors.len() >= 1000, "only {} samples", s.sensors.len());
    for (k, m) in s.sensors.iter().enumerate() {
        assert_eq!(m.seq, k as u64, "samples must be contiguous from the start");
    }
    // A kill can fall between a sample and its paired drive record.
    assert!(
        s.drive.len().abs_diff(s.sensors.len()) <= 1,
        "{} drive vs {} sensor records",
        s.drive.len(),
        s.sensors.len()
    );
    let last = s.sensors.last().unwrap().host_time_ns;
    let first = s.sensors[0].host_time_ns;
    assert!(first <= started_ns + 1_000_000_000);
    let lost_s = killed_ns.saturating_sub(last) as f64 * 1e-9;
    assert!(
        lost_s <= 1.0,
        "lost {lost_s:.3} s of data (last sample {last}, killed at {killed_ns})"
    );
    assert!(s.metadata.contains_key("recovery"));
    assert_eq!(s.metadata["session"]["source"], "bench-paced");
    // The periodic statistics made it too (overflow is recorded, not silent).
    assert!(!s.stats.is_empty());
}
