//! legd as a systemd service: the unit in `packaging/` is valid (`systemd-analyze verify`, with
//! its `ExecStart` pointed at the built binary), legd tells the service manager it is ready once
//! its socket listens and that it stops on SIGTERM (the `sd_notify` protocol, received here on a
//! datagram socket as systemd would), and the install script puts every file in place.

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

#[test]
fn the_unit_file_verifies() {
    let dir = tempfile::tempdir().unwrap();
    let unit = std::fs::read_to_string(repo().join("packaging/legd@.service")).unwrap();
    assert!(unit.contains("Type=notify"));
    let unit = unit
        .replace("/usr/local/bin/legd", env!("CARGO_BIN_EXE_legd"))
        // The bench's options file exists only once installed.
        .replace("EnvironmentFile=/etc/", "EnvironmentFile=-/etc/");
    std::fs::write(dir.path().join("legd@.service"), unit).unwrap();
    let o = Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(dir.path().join("legd@lab.service"))
        .output()
        .expect("systemd-analyze (the test command installs it)");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // Unknown settings and bad values are only warnings: none may name the unit.
    assert!(
        !stderr.lines().any(|l| l.contains("legd@")),
        "systemd-analyze: {stderr}"
    );
}

#[test]
fn legd_notifies_ready_once_listening_and_stopping_on_sigterm() {
    let dir = tempfile::tempdir().unwrap();
    let notify = dir.path().join("notify.sock");
    let manager = UnixDatagram::bind(&notify).unwrap();
    manager
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    let sock = dir.path().join("legd.sock");
    let mut legd = Command::new(env!("CARGO_BIN_EXE_legd"))
        .env("NOTIFY_SOCKET", &notify)
        .args(["--sim", "--no-live", "--socket"])
        .arg(&sock)
        .arg("--output-dir")
        .arg(dir.path().join("sessions"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut buf = [0u8; 4096];
    let n = manager.recv(&mut buf).expect("no notification from legd");
    let ready = String::from_utf8_lossy(&buf[..n]).into_owned();
    assert!(ready.lines().any(|l| l == "READY=1"), "{ready:?}");
    assert!(
        ready.contains(&format!("STATUS=listening on {}", sock.display())),
        "{ready:?}"
    );
    assert!(sock.exists(), "READY=1 before the socket exists");
    // SAFETY: kill with a valid pid and signal.
    unsafe { libc::kill(legd.id() as i32, libc::SIGTERM) };
    let n = manager.recv(&mut buf).expect("no STOPPING=1 from legd");
    assert_eq!(String::from_utf8_lossy(&buf[..n]).trim(), "STOPPING=1");
    let t0 = Instant::now();
    while legd.try_wait().unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(10), "legd did not exit");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_install_script_puts_every_file_in_place_and_keeps_the_bench_options() {
    let dir = tempfile::tempdir().unwrap();
    // The script installs the release binaries; the test gives it the ones it built.
    let staged = tempfile::tempdir_in(repo().join("target")).unwrap();
    let fake_repo = staged.path();
    for d in ["packaging", "docs", "target/release"] {
        std::fs::create_dir_all(fake_repo.join(d)).unwrap();
    }
    for f in ["install.sh", "legd@.service", "legd.env"] {
        std::fs::copy(
            repo().join("packaging").join(f),
            fake_repo.join("packaging").join(f),
        )
        .unwrap();
    }
    std::fs::copy(
        repo().join("docs/daemon.md"),
        fake_repo.join("docs/daemon.md"),
    )
    .unwrap();
    std::fs::copy(
        env!("CARGO_BIN_EXE_legd"),
        fake_repo.join("target/release/legd"),
    )
    .unwrap();
    std::fs::copy(
        env!("CARGO_BIN_EXE_leg"),
        fake_repo.join("target/release/leg"),
    )
    .unwrap();
    let root = dir.path().join("root");
    let install = || {
        let o = Command::new("bash")
            .arg(fake_repo.join("packaging/install.sh"))
            .arg("--no-build")
            .env("DESTDIR", &root)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    install();
    for f in [
        "usr/local/bin/leg",
        "usr/local/bin/legd",
        "etc/systemd/system/legd@.service",
        "etc/leg/legd.env",
        "usr/local/share/doc/leg/daemon.md",
    ] {
        assert!(root.join(f).exists(), "{f} not installed");
    }
    // A second install keeps the bench's own options.
    std::fs::write(root.join("etc/leg/legd.env"), "LEGD_ARGS=\"--cpu 1\"\n").unwrap();
    let stderr = install();
    assert!(stderr.contains("keeping the existing"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(root.join("etc/leg/legd.env")).unwrap(),
        "LEGD_ARGS=\"--cpu 1\"\n"
    );
}
