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

/// One legd with sessions at a time: two real-time simulated sessions on a small host starve each
/// other's streams.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// `legd --sim --no-live` on the socket `sock`, recording into `output_dir`; returns once it listens.
fn start_legd(sock: &Path, output_dir: &Path) -> Daemon {
    let child = Command::new(env!("CARGO_BIN_EXE_legd"))
        .args(["--sim", "--no-live", "--socket"])
        .arg(sock)
        .arg("--output-dir")
        .arg(output_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let daemon = Daemon(child);
    let t0 = Instant::now();
    while !sock.exists() {
        assert!(t0.elapsed() < Duration::from_secs(30), "legd did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    daemon
}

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
    let _serial = serial();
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
    // (`-o` names a file below legd's --output-dir.)
    let exp = experiment(dir.path(), "short", 2.0);
    let out = dir.path().join("sessions").join("short.mcap");
    let o = leg()
        .args(["run", "--quiet", "--json", "--socket"])
        .arg(&sock)
        .args(["-o", "short.mcap"])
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
    let out2 = dir.path().join("sessions").join("long.mcap");
    let runner = leg()
        .args(["run", "--quiet", "--json", "--socket"])
        .arg(&sock)
        .args(["-o", "long.mcap"])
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

/// Every name below `dir`, recursively (symbolic links not followed).
fn listing(dir: &Path) -> std::collections::BTreeSet<PathBuf> {
    let mut out = std::collections::BTreeSet::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                todo.push(e.path());
            }
            out.insert(e.path());
        }
    }
    out
}

/// Send one request line to legd and return its first answer.
fn request(sock: &Path, req: &serde_json::Value) -> serde_json::Value {
    use std::io::{BufRead, Write};
    let mut s = std::os::unix::net::UnixStream::connect(sock).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    writeln!(s, "{req}").unwrap();
    let mut line = String::new();
    std::io::BufReader::new(s).read_line(&mut line).unwrap();
    serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line:?}"))
}

#[test]
fn legd_writes_only_new_files_inside_its_output_directory() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path();
    let sock = base.join("run").join("legd.sock");
    let sessions = base.join("sessions");
    let _daemon = start_legd(&sock, &sessions);
    let text = std::fs::read_to_string(experiment(base, "place", 1.0)).unwrap();
    // Outside the output directory: a directory a symbolic link inside leads to, and a file there.
    let outside = base.join("outside");
    std::fs::create_dir(&outside).unwrap();
    std::os::unix::fs::symlink(&outside, sessions.join("out")).unwrap();
    let system_file = outside.join("system.conf");
    std::fs::write(&system_file, "precious").unwrap();
    let prev = sessions.join("prev.mcap");
    std::fs::write(&prev, "precious").unwrap();
    let refused = [
        (
            serde_json::json!(system_file),
            false,
            "an absolute path is refused",
        ),
        (
            serde_json::json!(system_file),
            true,
            "an absolute path is refused",
        ),
        (
            serde_json::json!("../escape.mcap"),
            false,
            "`..` is refused",
        ),
        (serde_json::json!("sub/../../escape.mcap"), false, "`..`"),
        (serde_json::json!("out/system.conf"), true, "leads out"),
        (serde_json::json!("out/new.mcap"), false, "leads out"),
        (serde_json::json!("prev.mcap"), false, "already exists"),
    ];
    let before = listing(base);
    for (output, overwrite, says) in refused {
        let req = serde_json::json!({
            "cmd": "run",
            "experiment": text,
            "file": "place.toml",
            "output": output,
            "overwrite": overwrite,
        });
        let t0 = Instant::now();
        let answer = request(&sock, &req);
        assert_eq!(answer["type"], "error", "{req}: {answer}");
        let msg = answer["message"].as_str().unwrap();
        assert!(msg.contains(says), "{output}: {msg}");
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "{output}: not refused at once"
        );
        // The session did not start, nothing was written anywhere.
        assert!(status(&sock).contains("idle"), "{output}");
        assert_eq!(listing(base), before, "{output}: {msg}");
    }
    assert_eq!(std::fs::read_to_string(&system_file).unwrap(), "precious");
    assert_eq!(std::fs::read_to_string(&prev).unwrap(), "precious");
    assert!(!base.join("escape.mcap").exists());
    let o = base.join("outside").join("new.mcap");
    assert!(!o.exists());

    // Through `leg run`: an absolute -o is refused naming the output directory.
    let exp = base.join("place.toml");
    let o = leg()
        .args(["run", "--quiet", "--socket"])
        .arg(&sock)
        .arg("-o")
        .arg(&system_file)
        .arg(&exp)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("--output-dir")
            && err.contains(&sessions.canonicalize().unwrap().display().to_string()),
        "{err}"
    );
    assert_eq!(listing(base), before);

    // A plain name and a relative path land inside; --overwrite replaces an existing file there.
    for (name, extra) in [
        ("plain.mcap", None),
        ("sub/dir/nested.mcap", None),
        ("prev.mcap", Some("--overwrite")),
    ] {
        let o = leg()
            .args(["run", "--quiet", "--json", "--socket"])
            .arg(&sock)
            .args(["-o", name])
            .args(extra)
            .arg(&exp)
            .output()
            .unwrap();
        // The report is printed also when a loaded host ended the run by a fault (a stale stream);
        // the recording is finished in place either way, which is what this test is about.
        let report: serde_json::Value =
            serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim())
                .unwrap_or_else(|e| panic!("{name}: {e}: {}", String::from_utf8_lossy(&o.stderr)));
        let at = sessions.canonicalize().unwrap().join(name);
        assert_eq!(report["output"], serde_json::json!(at), "{report}");
        assert!(leg_recorder::Session::load(&at).is_ok(), "{name}");
        assert!(!leg_recorder::writer::temp_path(&at).exists());
    }
    assert!(!std::fs::read(&prev).unwrap().starts_with(b"precious"));
    assert_eq!(std::fs::read_to_string(&system_file).unwrap(), "precious");
}

/// A write failure under legd is a fault like any other: its 1 MiB output directory fills during
/// the experiment; the client's `done` answer says `recording` with the drive stopped, the recording
/// is salvaged under its name (the fault and the stop event in it), and legd stays up for the next
/// client.
#[test]
fn legd_ends_a_session_whose_disk_fills_through_the_fault_path() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let disk = leg_tests::Tmpfs::mount(&dir.path().join("disk"), "1m");
    let sock = dir.path().join("run").join("legd.sock");
    let daemon = start_legd(&sock, &disk.0);
    let exp = experiment(dir.path(), "full", 8.0);
    let o = leg()
        .args(["run", "--quiet", "--json", "--socket"])
        .arg(&sock)
        .args(["-o", "full.mcap"])
        .arg(&exp)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        !o.status.success(),
        "a write failure must fail the run: {stdout}"
    );
    let report: serde_json::Value = stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| panic!("no JSON report: {stdout}"));
    assert_eq!(report["fault_code"], "recording", "{report}");
    assert_eq!(report["recording_salvaged"], true, "{report}");
    assert_eq!(report["sim_drive"]["quick_stop_seen"], true, "{report}");
    assert_eq!(report["drive_state"], "Switch on disabled", "{report}");
    let s = leg_recorder::Session::load(&disk.0.join("full.mcap")).unwrap();
    assert_eq!(s.events.last().map(|e| e.kind.as_str()), Some("stop"));
    assert!(s.faults.iter().any(|f| f.message.starts_with("recording")));
    assert!(status(&sock).contains("idle"));
    drop(daemon);
}
