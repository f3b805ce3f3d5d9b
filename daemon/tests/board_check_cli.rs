//! `leg board check` against the simulated board on a pseudo-terminal (the real serial path): a
//! healthy board passes; each injected fault fails the check on its own line, with a non-zero exit.

use std::process::{Command, Output};

fn check(extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["board", "check", "--port", "sim", "--seconds", "1.5"])
        .args(extra)
        .output()
        .unwrap()
}

/// The report line of `what`.
fn line<'a>(stdout: &'a str, what: &str) -> &'a str {
    stdout
        .lines()
        .find(|l| l.starts_with(what))
        .unwrap_or_else(|| panic!("no {what:?} line in {stdout}"))
}

#[test]
fn a_healthy_simulated_board_passes_every_check() {
    let o = check(&[]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("board check passed"), "{stdout}");
    for what in [
        "sample rate",
        "samples received",
        "rejected frames",
        "frames missed",
        "board clock",
        "Hall at rest",
        "IMU at rest",
        "shunt offset",
    ] {
        let l = line(&stdout, what);
        assert!(l.ends_with(" ok"), "{l}");
    }
}

#[test]
fn each_injected_fault_fails_its_own_check() {
    for (fault, what, says) in [
        ("crc", "rejected frames", "rejected"),
        ("drop", "frames missed", "missed"),
        ("stuck-imu", "IMU at rest", "stuck"),
        ("clock-jump", "board clock", "jumped"),
    ] {
        let o = check(&["--inject", fault]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(!o.status.success(), "{fault}: the check passed\n{stdout}");
        let l = line(&stdout, what);
        assert!(l.contains("FAIL") && l.contains(says), "{fault}: {l}");
        assert!(stdout.contains("board check FAILED"), "{stdout}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("would spoil an identification"),
            "{fault}"
        );
    }
}

#[test]
fn a_port_that_does_not_exist_is_named_in_the_error() {
    let o = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args([
            "board",
            "check",
            "--port",
            "/dev/leg-no-such-port",
            "--seconds",
            "1",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("/dev/leg-no-such-port"), "{stderr}");
}
