//! Nothing a user has is overwritten: every `leg` command that writes a file refuses an existing one
//! (exit ≠ 0, a message naming it and `--overwrite`, its content unchanged, nothing else written or
//! moved), before any device is opened or anything long is computed; `--overwrite` replaces it.

use std::collections::BTreeSet;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const PRECIOUS: &str = "a file the user has\n";

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

fn run(args: &[OsString]) -> Output {
    leg().args(args).output().expect("run leg")
}

fn os(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Vec<OsString> {
    args.iter().map(|a| a.as_ref().to_os_string()).collect()
}

/// Every name below `dir`, recursively.
fn listing(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p.clone());
            }
            out.insert(p);
        }
    }
    out
}

/// A file the user has.
fn precious(p: &Path) {
    std::fs::write(p, PRECIOUS).unwrap();
}

/// `leg ARGS` must refuse `existing`: it fails, says so naming the file and `--overwrite`, and
/// leaves `existing` and everything else in `dir` as they were. Returns stderr and the time taken.
fn assert_refused(dir: &Path, args: &[OsString], existing: &Path) -> (String, Duration) {
    let before = listing(dir);
    let t0 = Instant::now();
    let o = run(args);
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "{args:?} must fail; stderr: {err}");
    assert!(
        err.contains(&existing.display().to_string()),
        "{args:?}: the message does not name {}: {err}",
        existing.display()
    );
    assert!(
        err.contains("--overwrite"),
        "{args:?}: no hint at --overwrite: {err}"
    );
    assert_eq!(
        std::fs::read_to_string(existing).unwrap(),
        PRECIOUS,
        "{args:?} changed {}",
        existing.display()
    );
    assert_eq!(listing(dir), before, "{args:?} wrote or moved files");
    (err, took)
}

/// `leg ARGS --overwrite` succeeds and replaces `existing`.
fn assert_replaced(args: &[OsString], existing: &Path) {
    let mut args = args.to_vec();
    args.push("--overwrite".into());
    let o = run(&args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_ne!(
        std::fs::read(existing).unwrap(),
        PRECIOUS.as_bytes(),
        "{args:?} did not replace {}",
        existing.display()
    );
    assert!(
        !leg_recorder::writer::temp_path(existing).exists(),
        "a .tmp was left"
    );
}

fn sim(out: &Path, seconds: &str) {
    let o = run(&os(&[
        &"sim",
        &"--seconds",
        &seconds,
        &"--seed",
        &"2",
        &"-o",
        &out,
    ]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn experiment(dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            r#"name = "{name}"
duration_s = 1.0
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
fn sim_refuses_an_existing_output_mcap_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["s.mcap", "s.csv"] {
        let out = dir.path().join(name);
        precious(&out);
        let args = os(&[&"sim", &"--seconds", &"1", &"-o", &out]);
        assert_refused(dir.path(), &args, &out);
        assert_replaced(&args, &out);
    }
    assert!(leg_recorder::Session::load(&dir.path().join("s.mcap")).is_ok());
}

#[test]
fn import_export_and_recover_refuse_an_existing_output() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("in.csv");
    let mcap = dir.path().join("in.mcap");
    sim(&csv, "1");
    sim(&mcap, "1");

    let out = dir.path().join("imported.mcap");
    precious(&out);
    let args = os(&[&"import", &csv, &"-o", &out]);
    assert_refused(dir.path(), &args, &out);
    assert_replaced(&args, &out);
    assert!(leg_recorder::Session::load(&out).is_ok());

    let out = dir.path().join("exported.csv");
    precious(&out);
    let args = os(&[&"export", &mcap, &"-o", &out]);
    assert_refused(dir.path(), &args, &out);
    assert_replaced(&args, &out);

    let out = dir.path().join("recovered.mcap");
    precious(&out);
    let args = os(&[&"recover", &mcap, &"-o", &out]);
    assert_refused(dir.path(), &args, &out);
    assert_replaced(&args, &out);
    assert!(leg_recorder::Session::load(&out).is_ok());
    // The usual recovery, NAME.mcap.tmp into NAME.mcap, keeps its input.
    let tmp = dir.path().join("again.mcap.tmp");
    std::fs::copy(&mcap, &tmp).unwrap();
    let fixed = dir.path().join("again.mcap");
    let o = run(&os(&[&"recover", &tmp, &"-o", &fixed]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tmp.exists() && leg_recorder::Session::load(&fixed).is_ok());
}

#[test]
fn identify_refuses_each_existing_output_before_identifying() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("s.csv");
    sim(&csv, "8");
    let (json, html, urdf) = (
        dir.path().join("r.json"),
        dir.path().join("r.html"),
        dir.path().join("r.urdf"),
    );
    let base = os(&[
        &"identify",
        &csv,
        &"--split",
        &"0.6",
        &"--methods",
        &"wls_hall",
    ]);
    for (flag, existing) in [("--json", &json), ("--report", &html), ("--urdf", &urdf)] {
        precious(existing);
        let mut args = base.clone();
        args.extend(os(&[&flag, existing]));
        let (_, took) = assert_refused(dir.path(), &args, existing);
        assert!(took < Duration::from_secs(20), "{flag}: took {took:?}");
        std::fs::remove_file(existing).unwrap();
    }
    // All three at once, one of them existing: nothing is written.
    precious(&urdf);
    let mut args = base.clone();
    args.extend(os(&[
        &"--json",
        &json,
        &"--report",
        &html,
        &"--urdf",
        &urdf,
    ]));
    assert_refused(dir.path(), &args, &urdf);
    assert!(!json.exists() && !html.exists());
    precious(&json);
    precious(&html);
    assert_replaced(&args, &urdf);
    for f in [&json, &html] {
        assert_ne!(std::fs::read_to_string(f).unwrap(), PRECIOUS);
    }
}

#[test]
fn discrepancy_refuses_an_existing_json_or_report() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("s.mcap");
    sim(&mcap, "10");
    let (json, html) = (dir.path().join("d.json"), dir.path().join("d.html"));
    let base = os(&[
        &"discrepancy",
        &mcap,
        &"--split",
        &"0.6",
        &"--max-iterations",
        &"1",
        &"--no-diagnostics",
    ]);
    for (flag, existing) in [("--json", &json), ("--report", &html)] {
        precious(existing);
        let mut args = base.clone();
        args.extend(os(&[&flag, existing]));
        assert_refused(dir.path(), &args, existing);
        if flag == "--json" {
            assert_replaced(&args, existing);
        }
    }
}

#[test]
fn estimate_refuses_an_existing_json() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("s.mcap");
    sim(&mcap, "4");
    let json = dir.path().join("e.json");
    precious(&json);
    let args = os(&[
        &"estimate",
        &mcap,
        &"--filter",
        &"ekf",
        &"--sensors",
        &"enc",
        &"--no-robustness",
        &"--json",
        &json,
    ]);
    assert_refused(dir.path(), &args, &json);
    assert_replaced(&args, &json);
}

#[test]
fn studies_refuse_an_existing_json_before_running() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("study.json");
    precious(&json);
    for args in [
        os(&[&"study", &"identify", &"--runs", &"1000", &"--json", &json]),
        os(&[&"study", &"walker", &"--runs", &"100000", &"--json", &json]),
        os(&[
            &"study",
            &"discrepancy",
            &"--seeds",
            &"1000",
            &"--json",
            &json,
        ]),
    ] {
        // Far too many runs to finish in the time allowed: the refusal comes first.
        let (_, took) = assert_refused(dir.path(), &args, &json);
        assert!(took < Duration::from_secs(10), "{args:?}: took {took:?}");
    }
    assert_replaced(
        &os(&[&"study", &"walker", &"--runs", &"2", &"--json", &json]),
        &json,
    );
}

#[test]
fn excite_design_and_perf_recorder_refuse_an_existing_output() {
    let dir = tempfile::tempdir().unwrap();
    let toml = dir.path().join("designed.toml");
    precious(&toml);
    let args = os(&[
        &"excite",
        &"design",
        &"-o",
        &toml,
        &"--harmonics",
        &"1",
        &"--evaluations",
        &"10",
        &"--seconds",
        &"10",
    ]);
    assert_refused(dir.path(), &args, &toml);
    assert_replaced(&args, &toml);

    let out = dir.path().join("paced.mcap");
    precious(&out);
    let args = os(&[
        &"perf-recorder",
        &"--paced-hz",
        &"100",
        &"--seconds",
        &"0.2",
        &"-o",
        &out,
    ]);
    assert_refused(dir.path(), &args, &out);
    assert_replaced(&args, &out);
}

#[test]
fn run_refuses_an_existing_output_before_any_recording_starts() {
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "keep");
    let out = dir.path().join("prev.mcap");
    precious(&out);
    let args = os(&[
        &"run",
        &"--sim",
        &"--quiet",
        &"--no-live",
        &"-o",
        &out,
        &exp,
    ]);
    // No recording started (no .tmp: the listing is unchanged), and at once: no device was opened.
    let (err, took) = assert_refused(dir.path(), &args, &out);
    assert!(took < Duration::from_secs(10), "took {took:?}: {err}");
    assert_replaced(&args, &out);
    let s = leg_recorder::Session::load(&out).unwrap();
    assert!(!s.sensors.is_empty());

    // A recording in progress (or a crashed one's `.tmp`) is never replaced, not even with
    // --overwrite.
    let tmp = leg_recorder::writer::temp_path(&out);
    precious(&tmp);
    let mut args = args.clone();
    args.push("--overwrite".into());
    let before = listing(dir.path());
    let o = run(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains(&tmp.display().to_string()), "{err}");
    assert_eq!(std::fs::read_to_string(&tmp).unwrap(), PRECIOUS);
    assert_eq!(listing(dir.path()), before);
}

/// `date -u` of a Unix time, as the default recording names spell it.
fn stamp(secs: u64) -> String {
    let o = Command::new("date")
        .args(["-u", "-d", &format!("@{secs}"), "+%Y%m%d-%H%M%S"])
        .output()
        .unwrap();
    String::from_utf8(o.stdout).unwrap().trim().to_string()
}

#[test]
fn run_without_output_refuses_a_taken_timestamped_name() {
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "stamped");
    let sessions = dir.path().join("sessions");
    std::fs::create_dir(&sessions).unwrap();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs();
    // Every name the run could pick in the next 30 s is taken.
    for s in now..now + 30 {
        precious(&sessions.join(format!("stamped-{}.mcap", stamp(s))));
    }
    let before = listing(dir.path());
    let o = leg()
        .args(["run", "--sim", "--quiet", "--no-live"])
        .arg(&exp)
        .current_dir(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("sessions/stamped-") && err.contains("already exists"),
        "{err}"
    );
    assert_eq!(listing(dir.path()), before, "{err}");
    for p in &before {
        if p.is_file() && p.starts_with(&sessions) {
            assert_eq!(std::fs::read_to_string(p).unwrap(), PRECIOUS);
        }
    }
}
