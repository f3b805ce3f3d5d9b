//! A damaged (truncated) recording: every command that reads a session refuses it with the true
//! offset where whole records end and the `leg recover` command to run, and the recovered file then
//! reads.

use std::path::Path;
use std::process::Command;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

fn run(args: &[&str], files: &[&Path]) -> (bool, String) {
    let out = leg().args(args).args(files).output().expect("run leg");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The number after "byte " in a damaged-recording message.
fn offset_in(msg: &str) -> u64 {
    let rest = msg.split("byte ").nth(1).expect("an offset in the message");
    rest.split_whitespace()
        .next()
        .and_then(|n| n.parse().ok())
        .expect("a number after `byte`")
}

#[test]
fn a_cut_recording_is_refused_with_its_intact_offset_and_recovers() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("s.mcap");
    let (ok, err) = run(&["sim", "--seconds", "12", "--seed", "4", "-o"], &[&full]);
    assert!(ok, "{err}");
    let bytes = std::fs::read(&full).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();

    let mut offsets = Vec::new();
    for cmd in [
        &["inspect"][..],
        &["identify", "--methods", "wls_hall"][..],
        &["discrepancy", "--max-iterations", "1"][..],
        &["estimate", "--filter", "ukf", "--no-robustness"][..],
    ] {
        let (ok, err) = run(cmd, &[&cut]);
        assert!(!ok, "{cmd:?} accepted a cut recording");
        assert!(err.contains("leg recover"), "{cmd:?}: {err}");
        offsets.push(offset_in(&err));
    }
    let csv = dir.path().join("out.csv");
    let (ok, err) = run(&["export"], &[&cut, Path::new("-o"), &csv]);
    assert!(!ok && err.contains("leg recover"), "export: {err}");
    assert!(!csv.exists(), "export wrote from a damaged recording");
    offsets.push(offset_in(&err));

    // Every command names the same offset: inside the file, past its header.
    let first = offsets[0];
    assert!(offsets.iter().all(|&o| o == first), "{offsets:?}");
    assert!(
        first > 0 && first < (bytes.len() * 6 / 10) as u64,
        "{first}"
    );

    // `leg recover` keeps what is intact, and the recovered file reads.
    let fixed = dir.path().join("fixed.mcap");
    let (ok, err) = run(&["recover"], &[&cut, Path::new("-o"), &fixed]);
    assert!(ok, "{err}");
    let (ok, err) = run(&["inspect"], &[&fixed]);
    assert!(ok, "{err}");
}
