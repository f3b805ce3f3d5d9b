//! The daemon's session against an independent CiA 402 drive: Python `canopen` (tests/python/
//! can_cia402_peer.py) behind SLCAN on a socat-linked pty pair, with the simulated sensor board. The
//! peer has no RPDO deadline (0x1400:05), so the session must say so and run without it. It reports
//! velocity in motor rpm and has no 0x60A9: a rig that says increments per second is caught by the
//! velocity check alone.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Kill(Child);

impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The Python peer on one end of a socat pty pair; the other end's path (what `--drive slcan:` opens)
/// and the processes, which end when dropped.
struct Peer {
    host_port: std::path::PathBuf,
    _peer: Kill,
    _socat: Kill,
}

fn start_peer(dir: &std::path::Path) -> Peer {
    let python = leg_tests::python();
    let (a, b) = (dir.join("peer"), dir.join("host"));
    let socat = Kill(
        Command::new("socat")
            .arg(format!("pty,raw,echo=0,link={}", a.display()))
            .arg(format!("pty,raw,echo=0,link={}", b.display()))
            .stderr(Stdio::null())
            .spawn()
            .expect("socat (installed by scripts/setup-test-env.sh)"),
    );
    let t0 = Instant::now();
    while !(a.exists() && b.exists()) {
        assert!(t0.elapsed() < Duration::from_secs(10), "socat ptys");
        std::thread::sleep(Duration::from_millis(20));
    }
    let script = leg_tests::workspace_root().join("tests/python/can_cia402_peer.py");
    let mut peer = Kill(
        Command::new(&python)
            .arg(&script)
            .arg("--port")
            .arg(&a)
            .args(["--node", "1", "--timeout", "60"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    {
        use std::io::BufRead;
        let err = peer.0.stderr.take().unwrap();
        let mut line = String::new();
        std::io::BufReader::new(err).read_line(&mut line).unwrap();
        assert!(line.contains("peer ready"), "peer: {line}");
    }
    Peer {
        host_port: b,
        _peer: peer,
        _socat: socat,
    }
}

/// A gentle torque experiment of `seconds` (one 0.7 Hz sine of 0.05 N·m).
fn gentle_experiment(dir: &std::path::Path, name: &str, seconds: f64) -> std::path::PathBuf {
    let exp = dir.join(format!("{name}.toml"));
    std::fs::write(
        &exp,
        format!(
            r#"name = "{name}"
duration_s = {seconds}
ramp_s = 0.5
mode = "torque"
[excitation]
kind = "multisine"
components = [{{ freq_hz = 0.7, amplitude = 0.05, phase_rad = 0.0 }}]
"#
        ),
    )
    .unwrap();
    exp
}

/// The repository's rig with watchdogs relaxed to 1 s and each `(from, to)` of `changes` applied:
/// the peer is real, so the session runs on the wall clock, and a stall of this VM (or of the Python
/// peer's threads) must not end the test run; what is tested here is the protocol, not the watchdogs.
fn relaxed_rig(dir: &std::path::Path, changes: &[(&str, &str)]) -> std::path::PathBuf {
    let relax = [
        ("heartbeat_timeout_ms = 150", "heartbeat_timeout_ms = 1000"),
        ("sensor_timeout_ms = 100", "sensor_timeout_ms = 1000"),
        ("\nstall_limit_ms = 40 ", "\nstall_limit_ms = 1000 "),
    ];
    let mut text =
        std::fs::read_to_string(leg_tests::workspace_root().join("configs/rig.toml")).unwrap();
    for (from, to) in relax.iter().chain(changes) {
        assert!(text.contains(from), "the shipped rig has no {from:?}");
        text = text.replacen(from, to, 1);
    }
    let rig = dir.join("rig.toml");
    std::fs::write(&rig, text).unwrap();
    rig
}

#[test]
fn session_runs_against_the_python_canopen_drive() {
    let dir = tempfile::tempdir().unwrap();
    let peer = start_peer(dir.path());
    let b = peer.host_port.clone();
    let exp = gentle_experiment(dir.path(), "gentle", 3.0);
    let rig = relaxed_rig(dir.path(), &[]);
    let out = dir.path().join("py.mcap");
    let o = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["run", "--quiet", "--json", "--no-live", "--board", "sim"])
        .arg("--rig")
        .arg(&rig)
        .arg("--drive")
        .arg(format!("slcan:{}", b.display()))
        .arg("-o")
        .arg(&out)
        .arg(&exp)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert!(report["fault"].is_null(), "{report}");
    assert_eq!(report["drive_state"], "Switch on disabled");
    // Every grid point of the 3 s is either served or counted as skipped (a loaded host skips).
    let served = report["cycles"].as_u64().unwrap();
    let skipped = report["skipped_cycles"].as_u64().unwrap();
    assert!(served > 1500 && served + skipped >= 2990, "{report}");
    let s = leg_recorder::Session::load(&out).unwrap();
    assert!(
        s.drive.len() > 500,
        "{} feedback sets from the peer",
        s.drive.len()
    );
    let startup = s.event("drive_startup").expect("start-up recorded");
    assert!(
        startup.detail.contains("not supported by the drive"),
        "{}",
        startup.detail
    );
    // The torque reached the peer: its position moved.
    let moved = s
        .drive
        .iter()
        .map(|d| d.q2_opt_rad.abs())
        .fold(0.0, f64::max);
    assert!(moved > 1e-4, "knee did not move: {moved}");
}

#[test]
fn a_rig_that_gets_the_peer_s_velocity_unit_wrong_ends_the_session_through_the_fault_path() {
    let dir = tempfile::tempdir().unwrap();
    let peer = start_peer(dir.path());
    let exp = gentle_experiment(dir.path(), "swing", 4.0);
    // The peer reports motor rpm; this rig says increments per second, which reads the peer's
    // speed 68× too low — a unit under which the speed limit would never trip.
    let rig = relaxed_rig(
        dir.path(),
        &[(
            "velocity_unit = \"rpm\"",
            "velocity_unit = \"increments_per_s\"",
        )],
    );
    let out = dir.path().join("wrong-unit.mcap");
    let o = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["run", "--quiet", "--json", "--no-live", "--board", "sim"])
        .arg("--rig")
        .arg(&rig)
        .arg("--drive")
        .arg(format!("slcan:{}", peer.host_port.display()))
        .arg("-o")
        .arg(&out)
        .arg(&exp)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        !o.status.success(),
        "the wrong unit went unnoticed: {stdout}"
    );
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["fault_code"], "velocity_unit", "{report}");
    assert_eq!(report["drive_state"], "Switch on disabled", "{report}");
    let s = leg_recorder::Session::load(&out).unwrap();
    let profile = s.event("drive_profile").expect("drive profile recorded");
    assert!(profile.detail.contains("no 0x60A9"), "{}", profile.detail);
}
