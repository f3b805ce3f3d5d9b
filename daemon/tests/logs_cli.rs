//! What a user sees of the logs: `leg` shows warnings by default and the run summary repeats the
//! session's warnings; `-q` and `RUST_LOG` change that; neither binary writes colour codes when
//! stderr is not a terminal (files, pipes, the journal).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn experiment(dir: &Path) -> PathBuf {
    let p = dir.join("logs.toml");
    std::fs::write(
        &p,
        r#"name = "logs"
duration_s = 0.5
ramp_s = 0.1
mode = "torque"

[excitation]
kind = "multisine"
components = [{ freq_hz = 1.0, amplitude = 0.1, phase_rad = 0.0 }]

[segments]
identification_s = [0.0, 0.3]
validation_s = [0.3, 0.5]
"#,
    )
    .unwrap();
    p
}

/// `leg [pre…] run --sim --no-live -o OUT EXP` with `env` set; RUST_LOG is removed unless given.
fn run(dir: &Path, name: &str, pre: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_leg"));
    cmd.env_remove("RUST_LOG").env_remove("NO_COLOR");
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd
        .args(pre)
        .args(["run", "--sim", "--no-live", "-o"])
        .arg(dir.join(format!("{name}.mcap")))
        .arg(experiment(dir))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

const WARNING: &str = "online estimator: no identified parameters given";

#[test]
fn leg_shows_warnings_by_default_and_repeats_them_in_the_summary() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(dir.path(), "default", &[], &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stderr
            .lines()
            .any(|l| l.contains(" WARN ") && l.contains(WARNING)),
        "no warning logged by default: {stderr}"
    );
    assert!(
        stdout.contains(&format!("warning: {WARNING}")),
        "the summary does not list the session's warnings: {stdout}"
    );
    assert!(
        !stderr.contains('\u{1b}'),
        "colour codes into a pipe: {stderr:?}"
    );

    // -q: errors only (the summary still lists the warnings: it is the result, not a log).
    let o = run(dir.path(), "quiet", &["-q"], &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        !stderr.contains(" WARN "),
        "-q still logs warnings: {stderr}"
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains(&format!("warning: {WARNING}")));

    // RUST_LOG wins over the default.
    let o = run(dir.path(), "env", &[], &[("RUST_LOG", "error")]);
    assert!(!String::from_utf8_lossy(&o.stderr).contains(" WARN "));
    let o = run(dir.path(), "verbose", &["-v"], &[]);
    assert!(String::from_utf8_lossy(&o.stderr).contains(" INFO "));
}

#[test]
fn legd_logs_plain_text_into_a_pipe() {
    let dir = tempfile::tempdir().unwrap();
    let sock = dir.path().join("legd.sock");
    let mut child = Command::new(env!("CARGO_BIN_EXE_legd"))
        .env_remove("RUST_LOG")
        .env_remove("NO_COLOR")
        .args(["--sim", "--no-live", "--socket"])
        .arg(&sock)
        .arg("--output-dir")
        .arg(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
            .collect::<Vec<_>>()
    });
    let t0 = Instant::now();
    while !sock.exists() {
        assert!(t0.elapsed() < Duration::from_secs(30), "legd did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    // A session whose estimator runs on nominal β: legd logs the warning.
    let o = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["run", "--json", "--socket"])
        .arg(&sock)
        .args(["-o", "d.mcap"])
        .arg(experiment(dir.path()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // SAFETY: kill with a valid pid and signal.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let _ = child.wait();
    let lines = reader.join().unwrap();
    assert!(
        lines
            .iter()
            .any(|l| l.contains(" WARN ") && l.contains(WARNING)),
        "legd did not log the session's warning: {lines:#?}"
    );
    for l in &lines {
        assert!(!l.contains('\u{1b}'), "colour codes into a pipe: {l:?}");
    }
}
