//! `legd` with the simulated bench, commanded by `leg run`, `leg status` and `leg stop` over its
//! same-user socket.

use std::os::unix::fs::PermissionsExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

fn experiment(dir: &Path, name: &str, seconds: f64) -> PathBuf {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            r#"name = "{name}"
duration_s = {seconds}
ramp_s = 0.3
mode = "torque"
[excitation]
kind = "multisine"
components = [{{ freq_hz = 0.67, amplitude = 0.2, phase_rad = 0.0 }}]
"#
        ),
    )
    .unwrap();
    p
}

struct Daemon(Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn status(sock: &Path) -> String {
    let o = leg()
        .args(["status", "--socket"])
        .arg(sock)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn legd_runs_stops_and_reports_over_its_socket() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("run").join("legd.sock");
    let child = Command::new(env!("CARGO_BIN_EXE_legd"))
        .args(["--sim", "--no-live", "--socket"])
        .arg(&sock)
        .arg("--output-dir")
        .arg(dir.path().join("sessions"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut daemon = Daemon(child);
    let t0 = Instant::now();
    while !sock.exists() {
        assert!(t0.elapsed() < Duration::from_secs(30), "legd did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Only the daemon's user can reach the socket.
    let dir_mode = std::fs::metadata(sock.parent().unwrap())
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(dir_mode & 0o777, 0o700);
    assert_eq!(
        std::fs::metadata(&sock).unwrap().permissions().mode() & 0o777,
        0o600
    );
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        // Connect as `nobody` with a world-executable client (the `leg` binary in a fresh clone
        // under a private temporary directory is not executable by another user): the connection
        // must be refused for lack of permission, not for any other reason.
        let o = Command::new("/usr/bin/python3")
            .args([
                "-c",
                "import socket, sys; s = socket.socket(socket.AF_UNIX); s.connect(sys.argv[1])",
            ])
            .arg(&sock)
            .uid(65534)
            .gid(65534)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "another user must not reach legd");
        assert!(
            err.contains("Permission denied") || err.contains("PermissionError"),
            "refused for another reason: {err}"
        );
    }
    assert!(status(&sock).contains("idle"));

    // A complete run: progress, then the summary.
    let exp = experiment(dir.path(), "short", 2.0);
    let out = dir.path().join("short.mcap");
    let o = leg()
        .args(["run", "--quiet", "--json", "--socket"])
        .arg(&sock)
        .arg("-o")
        .arg(&out)
        .arg(&exp)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).unwrap();
    assert!(report["fault"].is_null(), "{report}");
    // Every grid point of the 2 s is either served or counted as skipped (a loaded host skips).
    let served = report["cycles"].as_u64().unwrap();
    let skipped = report["skipped_cycles"].as_u64().unwrap();
    assert!(served > 500 && served + skipped >= 1990, "{report}");
    assert!(leg_recorder::Session::load(&out).is_ok());

    // A long run stopped by `leg stop`; a second run is refused while it runs.
    let long = experiment(dir.path(), "long", 60.0);
    let out2 = dir.path().join("long.mcap");
    let runner = leg()
        .args(["run", "--quiet", "--json", "--socket"])
        .arg(&sock)
        .arg("-o")
        .arg(&out2)
        .arg(&long)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !status(&sock).contains("running") {
        assert!(t0.elapsed() < Duration::from_secs(30), "run did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    let busy = leg()
        .args(["run", "--quiet", "--socket"])
        .arg(&sock)
        .arg(&exp)
        .output()
        .unwrap();
    assert!(!busy.status.success());
    assert!(String::from_utf8_lossy(&busy.stderr).contains("busy"));
    std::thread::sleep(Duration::from_millis(500));
    let o = leg()
        .args(["stop", "--socket"])
        .arg(&sock)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = runner.wait_with_output().unwrap();
    assert!(!o.status.success(), "a stopped run is not a success");
    let report: serde_json::Value = String::from_utf8_lossy(&o.stdout)
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .unwrap();
    assert_eq!(report["fault_code"], "stop", "{report}");
    assert_eq!(report["sim_drive"]["quick_stop_seen"], true);
    let s = leg_recorder::Session::load(&out2).unwrap();
    assert_eq!(s.faults.len(), 1);
    assert!(status(&sock).contains("idle"));

    // SIGTERM: the daemon exits and removes its socket.
    // SAFETY: kill with a valid pid and signal.
    unsafe { libc::kill(daemon.0.id() as i32, libc::SIGTERM) };
    let t0 = Instant::now();
    loop {
        if let Some(st) = daemon.0.try_wait().unwrap() {
            assert!(st.success(), "legd exit status {st}");
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "legd did not exit");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!sock.exists());
}
