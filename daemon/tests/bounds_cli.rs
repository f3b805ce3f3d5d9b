//! Bounded inputs: an experiment longer than the documented maximum, session files far larger than
//! memory, and `legd` clients that send too much, send nothing, or come too many at once — each
//! refused quickly with a clear message.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

/// Run `leg` and return (success, stderr, how long it took). A command still running after
/// `DEADLINE` is killed and counts as a failure: without its bound it would not end.
fn run(args: &[&str], paths: &[&Path]) -> (bool, String, Duration) {
    const DEADLINE: Duration = Duration::from_secs(60);
    let t0 = Instant::now();
    let mut child = leg()
        .args(args)
        .args(paths)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run leg");
    let mut stderr = child.stderr.take().expect("stderr");
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        text
    });
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break Some(st);
        }
        if t0.elapsed() > DEADLINE {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = reader.join().unwrap_or_default();
    match status {
        Some(st) => (st.success(), text, t0.elapsed()),
        None => (
            false,
            format!("killed after {DEADLINE:?}: {text}"),
            t0.elapsed(),
        ),
    }
}

fn experiment(dir: &Path, duration_s: &str) -> PathBuf {
    let p = dir.join("long.toml");
    std::fs::write(
        &p,
        format!(
            r#"name = "long"
duration_s = {duration_s}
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

#[test]
fn an_experiment_longer_than_the_maximum_is_refused_before_the_pre_flight() {
    let dir = tempfile::tempdir().unwrap();
    let e = experiment(dir.path(), "1e12");
    let (ok, err, took) = run(&["excite", "check"], &[&e]);
    assert!(!ok, "accepted: {err}");
    assert!(
        err.contains("duration_s") && err.contains("7200"),
        "the message names the key and the maximum: {err}"
    );
    assert!(took < Duration::from_secs(20), "took {took:?}");
    let out = dir.path().join("never.mcap");
    let (ok, err, took) = run(&["run", "--sim", "--no-live", "-o"], &[&out, &e]);
    assert!(!ok && err.contains("7200"), "{err}");
    assert!(took < Duration::from_secs(20), "took {took:?}");
    assert!(!out.exists() && !dir.path().join("never.mcap.tmp").exists());

    // The other ways to ask for that many samples: a simulated session, a designed experiment.
    let csv = dir.path().join("never.csv");
    let (ok, err, _) = run(&["sim", "--seconds", "1e12", "-o"], &[&csv]);
    assert!(!ok && err.contains("7200"), "{err}");
    assert!(!csv.exists());
    let designed = dir.path().join("designed.toml");
    let (ok, err, _) = run(
        &["excite", "design", "--seconds", "1e12", "-o"],
        &[&designed],
    );
    assert!(!ok && err.contains("7200"), "{err}");
    assert!(!designed.exists());
}

/// A sparse file (no disk blocks) of `bytes`.
fn sparse(path: &Path, bytes: u64) {
    std::fs::File::create(path).unwrap().set_len(bytes).unwrap();
}

fn memory_total() -> u64 {
    let text = std::fs::read_to_string("/proc/meminfo").unwrap();
    let kib: u64 = text
        .lines()
        .find(|l| l.starts_with("MemTotal:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse().ok())
        .unwrap();
    kib * 1024
}

#[test]
fn session_files_larger_than_memory_are_refused_before_they_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let huge = memory_total() * 2;
    let mcap = dir.path().join("huge.mcap");
    let csv = dir.path().join("huge.csv");
    sparse(&mcap, huge);
    sparse(&csv, huge);
    let out = dir.path().join("out.mcap");
    for (args, paths) in [
        (&["inspect"][..], vec![mcap.as_path()]),
        (&["identify"][..], vec![mcap.as_path()]),
        (&["identify"][..], vec![csv.as_path()]),
        (&["estimate"][..], vec![csv.as_path()]),
        (
            &["import"][..],
            vec![csv.as_path(), Path::new("-o"), out.as_path()],
        ),
    ] {
        let (ok, err, took) = run(args, &paths);
        assert!(!ok, "{args:?} accepted a file twice the machine's memory");
        assert!(err.contains("of memory to read"), "{args:?}: {err}");
        // Refused from the file's length: nothing of it was read.
        assert!(took < Duration::from_secs(10), "{args:?} took {took:?}");
    }
    assert!(!out.exists());
}

struct Legd(Child);

impl Drop for Legd {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn legd(dir: &Path, extra: &[&str]) -> (Legd, PathBuf) {
    let sock = dir.join("run").join("legd.sock");
    let child = Command::new(env!("CARGO_BIN_EXE_legd"))
        .args(["--sim", "--no-live", "--socket"])
        .arg(&sock)
        .arg("--output-dir")
        .arg(dir.join("sessions"))
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let d = Legd(child);
    let until = Instant::now() + Duration::from_secs(30);
    while UnixStream::connect(&sock).is_err() {
        assert!(Instant::now() < until, "legd did not start listening");
        std::thread::sleep(Duration::from_millis(50));
    }
    (d, sock)
}

/// The next line legd sends on `s`, and whether it closes the connection after it.
fn answer_then_closed(s: &UnixStream) -> (String, bool) {
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut r = BufReader::new(s.try_clone().unwrap());
    let mut line = String::new();
    r.read_line(&mut line).unwrap();
    let mut rest = [0u8; 1];
    let closed = matches!(r.read(&mut rest), Ok(0));
    (line, closed)
}

#[test]
fn legd_bounds_request_lines_silent_clients_and_the_number_of_clients() {
    let dir = tempfile::tempdir().unwrap();
    let (_d, sock) = legd(
        dir.path(),
        &[
            "--max-request-kib",
            "1",
            "--client-idle-s",
            "1",
            "--max-clients",
            "2",
        ],
    );

    // A request line over the limit: an error, then the connection is closed.
    let mut s = UnixStream::connect(&sock).unwrap();
    s.write_all(&[b'a'; 4096]).unwrap();
    let (line, closed) = answer_then_closed(&s);
    assert!(line.contains(r#""type":"error""#), "{line}");
    assert!(line.contains("request longer than 1024 bytes"), "{line}");
    assert!(
        closed,
        "the connection stays open after an over-long request"
    );

    // A client that sends nothing is told so and closed after the idle time-out.
    let t0 = Instant::now();
    let s = UnixStream::connect(&sock).unwrap();
    let (line, closed) = answer_then_closed(&s);
    assert!(line.contains("no request within 1 s"), "{line}");
    assert!(closed);
    assert!(
        t0.elapsed() >= Duration::from_millis(900),
        "{:?}",
        t0.elapsed()
    );

    // Two clients are served; a third at the same time is refused.
    let a = UnixStream::connect(&sock).unwrap();
    let b = UnixStream::connect(&sock).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let c = UnixStream::connect(&sock).unwrap();
    let (line, closed) = answer_then_closed(&c);
    assert!(line.contains("too many clients"), "{line}");
    assert!(closed);
    drop((a, b));

    // Once they are gone, legd answers again: a status request within the limits.
    std::thread::sleep(Duration::from_millis(1500));
    let mut s = UnixStream::connect(&sock).unwrap();
    s.write_all(b"{\"cmd\":\"status\"}\n").unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut line = String::new();
    BufReader::new(&s).read_line(&mut line).unwrap();
    assert!(line.contains(r#""state":"idle""#), "{line}");
}
