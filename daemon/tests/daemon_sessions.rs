//! End-to-end sessions on the simulated bench through the real driver paths (SLCAN on a pty to the
//! mocked CiA 402 drive, the mocked sensor board on a pty): a clean run, the pre-flight refusal, and
//! every fault path. Each fault test asserts what the daemon issue demands: torque zero from the
//! faulting cycle on, quick stop, the fault recorded with its cause, the recording readable.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use leg_recorder::Session;
use serde_json::Value;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

/// Sessions run at 1 kHz with real-time threads; nine of them at once on a 2-core machine (the test
/// harness's default parallelism) measure the machine, not the daemon. One at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner())
}

/// A multisine torque experiment of `seconds` (validation = last 30 %).
fn experiment(dir: &Path, name: &str, seconds: f64, amplitude_scale: f64) -> PathBuf {
    let v0 = seconds * 0.7;
    let text = format!(
        r#"name = "{name}"
duration_s = {seconds}
ramp_s = 0.3
mode = "torque"

[excitation]
kind = "multisine"
components = [
  {{ freq_hz = 0.67, amplitude = {a1}, phase_rad = 0.0 }},
  {{ freq_hz = 1.79, amplitude = {a2}, phase_rad = -0.6 }},
]

[segments]
identification_s = [0.0, {v0}]
validation_s = [{v0}, {seconds}]
"#,
        a1 = 0.25 * amplitude_scale,
        a2 = 0.12 * amplitude_scale,
    );
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

struct Run {
    status: std::process::ExitStatus,
    report: Value,
    stderr: String,
}

fn run_sim(exp: &Path, out: &Path, extra: &[&str]) -> Run {
    let o = leg()
        .args(["run", "--sim", "--quiet", "--json", "--no-live", "-o"])
        .arg(out)
        .arg(exp)
        .args(extra)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    let report = stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str::<Value>(l).ok())
        .unwrap_or_else(|| panic!("no JSON report; stdout {stdout}\nstderr {stderr}"));
    Run {
        status: o.status,
        report,
        stderr,
    }
}

/// The fault path: torque zero in and after the faulting cycle, quick stop (or the drive's own
/// Fault state, which removes torque too), the fault recorded with `code`, the recording readable.
fn assert_fault_path(r: &Run, out: &Path, code: &str) {
    assert!(
        !r.status.success(),
        "a fault must fail the run: {}",
        r.stderr
    );
    assert_eq!(r.report["fault_code"], code, "report {}", r.report);
    let sim = &r.report["sim_drive"];
    let quick_stop = sim["quick_stop_seen"].as_bool().unwrap();
    let state = sim["state"].as_str().unwrap();
    assert!(
        quick_stop || state == "Fault",
        "no quick stop and not in Fault: {sim}"
    );
    assert_ne!(state, "Operation enabled", "motor left enabled: {sim}");
    // Torque zero reached the drive before the command that stopped it, whatever the final state;
    // only a drive that faulted by itself (which removes torque on its own) was stopped by no
    // command. The plant's last steps are no evidence: the session may end within a millisecond
    // of the stop, before the simulated plant steps again.
    match sim["torque_at_stop_nm"].as_f64() {
        Some(t) => assert_eq!(
            t, 0.0,
            "the set-point was not zero when the drive was stopped: {sim}"
        ),
        None => assert_eq!(
            state, "Fault",
            "stopped by no command and not in Fault: {sim}"
        ),
    }
    let s = Session::load(out).expect("the recording is readable");
    assert_eq!(s.faults.len(), 1, "exactly one fault recorded");
    assert!(
        s.faults[0].message.starts_with(code),
        "fault message {:?}",
        s.faults[0].message
    );
    // Torque zero from the faulting cycle on: the last command is the fault cycle's.
    let last = s.torque.last().expect("torque commands recorded");
    assert_eq!(last.tau2_cmd_nm, 0.0, "the faulting cycle commands zero");
    let stop = s.event("stop").expect("stop event");
    assert!(
        stop.detail.starts_with(code),
        "stop event {:?}",
        stop.detail
    );
}

/// The zero set-point at the stop means something: the command of the cycle before the faulting one
/// was not itself zero at the drive's resolution (1 ‰ of the rated torque). For faults injected at a
/// fixed experiment time in lock-step, where that command is known to be far from a zero crossing.
fn assert_the_stop_zeroed_a_real_set_point(out: &Path) {
    let s = Session::load(out).expect("the recording is readable");
    let n = s.torque.len();
    assert!(n >= 2, "{n} torque commands");
    let before = s.torque[n - 2].tau2_cmd_nm;
    let resolution = leg_estimator::RigConfig::default()
        .motor
        .rated_knee_torque_nm()
        * 1e-3;
    assert!(
        before.abs() > resolution,
        "the cycle before the fault commanded {before} N·m, below the drive's resolution {resolution}: the zero at the stop proves nothing"
    );
}

#[test]
fn lockstep_session_records_every_step_and_is_identifiable() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "clean", 4.0, 1.0);
    let out = dir.path().join("clean.mcap");
    let r = run_sim(&exp, &out, &[]);
    assert!(r.status.success(), "{}\n{}", r.report, r.stderr);
    assert!(r.report["fault"].is_null());
    assert_eq!(r.report["drive_state"], "Switch on disabled");
    let cycles = r.report["cycles"].as_u64().unwrap();
    let s = Session::load(&out).unwrap();
    // Lock-step: one plant step per SYNC, so one board sample and one TPDO set per cycle (+ the
    // priming SYNCs before the experiment and the safe-stop SYNC after it).
    assert!(
        s.sensors.len() as u64 >= cycles,
        "{} < {cycles}",
        s.sensors.len()
    );
    // Priming SYNCs are sent every 5 ms until the first answers; a slow start adds a few more.
    assert!(s.sensors.len() as u64 <= cycles + 100);
    // Every TPDO set reached the recording, numbered by SYNC (what lock-step pairing relies on).
    assert!(
        s.drive.windows(2).all(|w| w[1].seq == w[0].seq + 1),
        "drive records numbered without gaps"
    );
    // The board sample of the safe-stop SYNC may lose the race against the end of the recording.
    assert!(
        s.sensors.len().abs_diff(s.drive.len()) <= 1,
        "board and drive in step: {} vs {}",
        s.sensors.len(),
        s.drive.len()
    );
    // The online estimate of every cycle is recorded, and it follows the Hall benchmark.
    assert!(
        s.estimates.len() as u64 >= cycles - 2,
        "{} estimates",
        s.estimates.len()
    );
    assert!(s.estimates.iter().all(|e| e.estimator == "ukf"));
    let hall: Vec<(u64, f64)> = s
        .sensors
        .iter()
        .map(|x| (x.host_time_ns, x.q1_hall_rad))
        .collect();
    let mut se2 = 0.0;
    let mut n = 0;
    for e in s.estimates.iter().skip(1000) {
        // The sample the cycle used is the latest received before the estimate.
        let k = hall.partition_point(|h| h.0 <= e.host_time_ns + 2_000_000);
        if k > 0 {
            se2 += (e.q1_rad - hall[k - 1].1).powi(2);
            n += 1;
        }
    }
    let rmse = (se2 / n as f64).sqrt().to_degrees();
    assert!(rmse < 1.0, "recorded estimate vs Hall: {rmse:.3}° RMSE");
    assert!(s.faults.is_empty());
    // By default every thread of the session shares one of the CPUs the process was allowed.
    let allowed = leg_daemon::rt::sched::current_cpus();
    let cpus: Vec<usize> = serde_json::from_value(r.report["cpus"].clone()).unwrap();
    // The default CPU wake-up latency limit (0 µs) was held for the session: on the session's own
    // CPU when its per-CPU QoS file can be written (root, and the machine has another CPU), else on
    // every CPU when the device can be opened, else not at all; the recording says which.
    let latency = s.event("cpu_latency").expect("latency limit recorded");
    let writable = |p: &str| std::fs::File::options().write(true).open(p).is_ok();
    let per_cpu = cpus.len() == 1
        && leg_daemon::rt::sched::online_cpus() > 1
        && writable(&format!(
            "/sys/devices/system/cpu/cpu{}/power/pm_qos_resume_latency_us",
            cpus[0]
        ));
    if per_cpu {
        assert_eq!(r.report["cpu_latency_us"], 0, "{}", r.report);
        assert_eq!(
            r.report["cpu_latency_cpus"],
            serde_json::json!(cpus),
            "{}",
            r.report
        );
        assert!(
            latency
                .detail
                .contains(&format!("0 µs held on CPUs {cpus:?}")),
            "{}",
            latency.detail
        );
    } else if writable("/dev/cpu_dma_latency") {
        assert_eq!(r.report["cpu_latency_us"], 0, "{}", r.report);
        assert!(r.report["cpu_latency_cpus"].is_null(), "{}", r.report);
        assert!(
            latency.detail.contains("0 µs held on every CPU"),
            "{}",
            latency.detail
        );
    } else {
        assert!(r.report["cpu_latency_us"].is_null(), "{}", r.report);
        assert!(latency.detail.starts_with("not held"), "{}", latency.detail);
    }
    assert!(
        cpus.len() == 1 && allowed.contains(&cpus[0]),
        "session on {cpus:?}, test allowed {allowed:?}"
    );
    let noted = s.event("cpus").expect("CPUs recorded");
    assert!(
        noted.detail.contains(&format!("{cpus:?}")),
        "{}",
        noted.detail
    );
    // The torque sent follows the experiment (ramped multisine, within the clamp).
    let peak = s
        .torque
        .iter()
        .map(|t| t.tau2_cmd_nm.abs())
        .fold(0.0, f64::max);
    assert!(peak > 0.2 && peak <= 0.37 + 1e-9, "peak torque {peak}");
    // Identifiable: WLS-Hall on the recording reproduces the benchmark.
    let json = dir.path().join("id.json");
    let o = leg()
        .args([
            "identify",
            "--methods",
            "wls_hall",
            "--split",
            "0.7",
            "--json",
        ])
        .arg(&json)
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let id: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let fit = id["methods"][0]["validation"]["fit_percent"]["q2"]
        .as_f64()
        .unwrap_or_else(|| panic!("{id}"));
    assert!(fit > 80.0, "q2 fit {fit} %");
}

/// `leg run --sim` of a 2 s experiment (amplitudes × `scale`) with `extra` options, expected to be
/// refused before any device is opened: it fails and leaves no recording. Returns its stderr.
fn run_refused(name: &str, scale: f64, extra: &[&str]) -> String {
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), name, 2.0, scale);
    let out = dir.path().join(format!("{name}.mcap"));
    let o = leg()
        .args(["run", "--sim", "--quiet", "--no-live"])
        .args(extra)
        .arg("-o")
        .arg(&out)
        .arg(&exp)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(!out.exists(), "no recording, no device was opened");
    assert!(!leg_recorder::writer::temp_path(&out).exists());
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn experiment_beyond_the_limits_is_refused_before_any_torque() {
    let _serial = serial();
    let err = run_refused("violent", 30.0, &[]);
    assert!(err.contains("refused"), "{err}");
    assert!(err.contains("nothing was sent to the drive"), "{err}");
}

#[test]
fn pinning_to_a_cpu_that_does_not_exist_is_refused_before_any_device_is_opened() {
    let err = run_refused("pin", 1.0, &["--cpu", "1000"]);
    assert!(err.contains("--cpu") && err.contains("1000"), "{err}");
}

/// Options that set up a session in this process are refused, not ignored, for a session that legd
/// would run with its own settings.
#[test]
fn realtime_options_for_a_session_through_legd_are_refused() {
    let exp = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/experiments/multisine-torque.toml"
    );
    for (opt, value) in [("--cpu", "0"), ("--cpu-latency-us", "off")] {
        let o = leg()
            .args(["run", "--quiet", opt, value, exp])
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(opt) && err.contains("start legd with"),
            "{opt}: {err}"
        );
    }
    let o = leg()
        .args(["run", "--sim", "--cpu-latency-us", "soon", exp])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("`off`") && err.contains("soon"), "{err}");
}

#[test]
fn sensor_board_line_closed_mid_experiment() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "close", 4.0, 1.0);
    let out = dir.path().join("close.mcap");
    let r = run_sim(&exp, &out, &["--inject", "board-close@1.0"]);
    assert_fault_path(&r, &out, "sensor_stale");
    assert_the_stop_zeroed_a_real_set_point(&out);
}

#[test]
fn garbage_on_the_sensor_line() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "garbage", 4.0, 1.0);
    let out = dir.path().join("garbage.mcap");
    let r = run_sim(&exp, &out, &["--inject", "board-garbage@1.0"]);
    assert_fault_path(&r, &out, "sensor_stale");
    assert_the_stop_zeroed_a_real_set_point(&out);
    let s = Session::load(&out).unwrap();
    let link = s.event("sensor_link").expect("link statistics recorded");
    assert!(
        !link.detail.contains("discarded_bytes: 0,"),
        "garbage must be seen and discarded: {}",
        link.detail
    );
}

#[test]
fn drive_heartbeat_stops() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "heartbeat", 4.0, 1.0);
    let out = dir.path().join("hb.mcap");
    let r = run_sim(&exp, &out, &["--inject", "heartbeat-stop@1.0"]);
    assert_fault_path(&r, &out, "heartbeat_lost");
    assert_the_stop_zeroed_a_real_set_point(&out);
}

#[test]
fn drive_emergency() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "emcy", 4.0, 1.0);
    let out = dir.path().join("emcy.mcap");
    let r = run_sim(&exp, &out, &["--inject", "emcy@1.0:0x2310"]);
    // The EMCY and the drive's Fault statusword arrive together; either may be seen first.
    let code = r.report["fault_code"].as_str().unwrap_or("").to_string();
    assert!(code == "emcy" || code == "drive_fault", "{}", r.report);
    assert_fault_path(&r, &out, &code);
    assert_eq!(r.report["sim_drive"]["state"], "Fault");
    // The EMCY itself is recorded, whichever cause the safety layer named.
    let s = Session::load(&out).unwrap();
    assert!(
        s.events
            .iter()
            .any(|e| e.kind == "drive_emcy" && e.detail.contains("0x2310")),
        "{:?}",
        s.events.iter().map(|e| &e.kind).collect::<Vec<_>>()
    );
}

#[test]
fn injected_50ms_stall_in_real_time_ends_through_the_fault_path() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "stall", 4.0, 1.0);
    let out = dir.path().join("stall.mcap");
    let r = run_sim(
        &exp,
        &out,
        &["--sim-mode", "realtime", "--inject", "stall@1.0:50"],
    );
    // The host may stall on its own before the injection; a stall is a stall.
    assert_fault_path(&r, &out, "stall");
}

fn wait_for(path: &Path, what: &str, timeout: Duration) {
    let t0 = Instant::now();
    while !path.exists() {
        assert!(t0.elapsed() < timeout, "{what} did not appear");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn sigterm_ends_the_experiment_the_same_orderly_way() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "term", 20.0, 1.0);
    let out = dir.path().join("term.mcap");
    let child = leg()
        .args(["run", "--sim", "--quiet", "--json", "--no-live", "-o"])
        .arg(&out)
        .arg(&exp)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(
        &leg_recorder::writer::temp_path(&out),
        "the recording",
        Duration::from_secs(30),
    );
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill with a valid pid and signal.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let report: Value = stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| panic!("{stdout} {}", String::from_utf8_lossy(&o.stderr)));
    let r = Run {
        status: o.status,
        report,
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    };
    assert_fault_path(&r, &out, "stop");
    assert!(r.report["fault"].as_str().unwrap().contains("Terminate"));
    assert!(r.report["cycles"].as_u64().unwrap() < 15_000);
}

#[test]
fn sigkill_leaves_a_recoverable_recording() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "kill", 20.0, 1.0);
    let out = dir.path().join("kill.mcap");
    let mut child = leg()
        .args(["run", "--sim", "--quiet", "--no-live", "-o"])
        .arg(&out)
        .arg(&exp)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let tmp = leg_recorder::writer::temp_path(&out);
    wait_for(&tmp, "the recording", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(2500));
    let pid = child.id() as i32;
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!out.exists(), "a killed run cannot finish the file");
    // The killed session's per-CPU wake-up latency limit outlives it (a sysfs value, unlike the
    // device's request): its marker says what to restore, and the next session or legd restores it.
    use leg_daemon::rt::resume_latency::{QosPaths, restore_leftovers};
    let paths = QosPaths::default();
    let left: Vec<_> = paths
        .all_markers()
        .into_iter()
        .filter(|m| m.pid == pid)
        .collect();
    // The child ran pinned to one CPU (`--cpu auto`), so it held that CPU's file when it could.
    let per_cpu_writable = leg_daemon::rt::sched::online_cpus() > 1
        && leg_daemon::rt::sched::current_cpus().iter().all(|&cpu| {
            std::fs::File::options()
                .write(true)
                .open(paths.qos_file(cpu))
                .is_ok()
        });
    assert_eq!(
        left.len(),
        usize::from(per_cpu_writable),
        "markers of the killed session: {left:?}"
    );
    for m in &left {
        assert!(!m.holder_alive());
        let v = std::fs::read_to_string(paths.qos_file(m.cpu)).unwrap();
        assert_eq!(
            v.trim(),
            "n/a",
            "CPU {} left polling by the killed session",
            m.cpu
        );
    }
    let restored = restore_leftovers(&paths);
    for m in &left {
        assert!(restored.contains(&m.cpu), "{restored:?}");
        let v = std::fs::read_to_string(paths.qos_file(m.cpu)).unwrap();
        assert_eq!(v.trim(), m.original, "CPU {} restored", m.cpu);
        assert!(!m.path.exists());
    }
    let fixed = dir.path().join("kill-recovered.mcap");
    let o = leg()
        .args(["recover", "-o"])
        .arg(&fixed)
        .arg(&tmp)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = Session::load(&fixed).unwrap();
    // Chunks are flushed every 0.5 s: at most about a second is lost of the ≥ 2 s recorded.
    assert!(
        s.sensors.len() > 1000,
        "{} samples recovered",
        s.sensors.len()
    );
    assert!(s.torque.len() > 1000);
}

/// What a session whose recording failed leaves on disk.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kept {
    /// The file could take the closing records once cut back to its last flush (disk full, a
    /// file-size limit): it is under its final name, with the fault and the stop event.
    Salvaged,
    /// Nothing more could be written (the device still fails): the `.tmp`, whole records only,
    /// for `leg recover`.
    Temporary,
}

/// A recording that cannot be written is a fault like any other: the session run as `leg run`
/// ends through the fault path with code `recording` — torque zero and quick stop at the drive,
/// the summary printed with the writer's error (`os_error`), a failed exit — and what was written
/// is `kept`: salvaged under `out`, or in the `.tmp`, which `leg recover` restores to `recovered`.
fn assert_recording_fault_path(
    r: &Run,
    out: &Path,
    recovered: &Path,
    os_error: &str,
    cycles: u64,
    kept: Kept,
) {
    assert!(
        !r.status.success(),
        "a write failure must fail the run: {}",
        r.stderr
    );
    assert_eq!(r.report["fault_code"], "recording", "report {}", r.report);
    let error = r.report["recording_error"]
        .as_str()
        .unwrap_or_else(|| panic!("no recording_error: {}", r.report));
    let tmp = leg_recorder::writer::temp_path(out);
    assert!(
        error.contains(&tmp.display().to_string()) && error.contains(os_error),
        "recording_error {error:?} names neither the file nor {os_error:?}"
    );
    // The summary says how the experiment ended and where what was written is.
    let summary = r.report["summary"].as_str().unwrap();
    assert!(
        summary.contains("ended by fault: the recording failed"),
        "{summary}"
    );
    assert!(r.stderr.contains("ended by a fault"), "{}", r.stderr);
    // Ended early by the fault, not by the end of the experiment.
    let n = r.report["cycles"].as_u64().unwrap();
    assert!(n > 500 && n < cycles, "{n} cycles of {cycles}");
    // Torque zero at the drive when the cycle stopped it (quick stop), and not left enabled.
    let sim = &r.report["sim_drive"];
    assert_eq!(sim["quick_stop_seen"], true, "no quick stop: {sim}");
    assert_ne!(
        sim["state"], "Operation enabled",
        "motor left enabled: {sim}"
    );
    assert_eq!(
        sim["torque_at_stop_nm"].as_f64(),
        Some(0.0),
        "the set-point was not zero when the drive was stopped: {sim}"
    );
    assert_eq!(
        r.report["drive_state"], "Switch on disabled",
        "{}",
        r.report
    );
    assert_eq!(
        r.report["recording_salvaged"],
        kept == Kept::Salvaged,
        "{}",
        r.report
    );
    let s = match kept {
        Kept::Salvaged => {
            assert!(summary.contains("CUT SHORT"), "{summary}");
            assert!(r.stderr.contains("cut short"), "{}", r.stderr);
            assert!(
                !tmp.exists(),
                "the salvaged recording kept its temporary name"
            );
            let s = Session::load(out).expect("the salvaged recording is readable as it is");
            // The fault and the stop reached the file after the failure.
            assert!(
                s.faults.iter().any(|f| f.message.contains("recording")),
                "no recording fault in {:?}",
                s.faults
            );
            assert_eq!(s.events.last().map(|e| e.kind.as_str()), Some("stop"));
            let meta = &s.metadata["recorder"];
            assert_eq!(meta["clean_finish"], "false");
            assert!(meta["write_failure"].contains(os_error), "{meta:?}");
            assert_eq!(
                r.report["messages"].as_u64(),
                Some(
                    (s.drive.len()
                        + s.sensors.len()
                        + s.torque.len()
                        + s.timing.len()
                        + s.events.len()
                        + s.faults.len()
                        + s.estimates.len()
                        + s.stats.len()) as u64
                ),
                "the report counts what the file holds"
            );
            s
        }
        Kept::Temporary => {
            assert!(
                summary.contains("INCOMPLETE")
                    && summary.contains(&format!("leg recover {}", tmp.display())),
                "{summary}"
            );
            assert!(r.stderr.contains("leg recover"), "{}", r.stderr);
            // Never deleted, never renamed as if complete; restored by `leg recover`.
            assert!(!out.exists(), "an incomplete recording got the final name");
            assert!(tmp.exists(), "the temporary file was not kept");
            let o = leg()
                .args(["recover", "-o"])
                .arg(recovered)
                .arg(&tmp)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            Session::load(recovered).expect("the recovered recording is readable")
        }
    };
    assert!(
        s.torque.len() > 200 && s.sensors.len() > 200 && s.drive.len() > 200,
        "{} torque commands, {} samples, {} TPDO sets kept",
        s.torque.len(),
        s.sensors.len(),
        s.drive.len()
    );
}

use leg_tests::Tmpfs;

#[test]
fn disk_full_mid_experiment_ends_through_the_fault_path() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    // The issue's case: a 1 MiB filesystem, full after about 3 s of an 8 s experiment.
    let exp = experiment(dir.path(), "full", 8.0, 1.0);
    let disk = Tmpfs::mount(&dir.path().join("disk"), "1m");
    let out = disk.0.join("full.mcap");
    let r = run_sim(&exp, &out, &[]);
    assert_recording_fault_path(
        &r,
        &out,
        &dir.path().join("full-recovered.mcap"),
        "No space left on device",
        8000,
        Kept::Salvaged,
    );
    // Stock readers read the salvaged file (it has no summary section) to its stop event.
    let v: Value = serde_json::from_str(
        leg_tests::run_python("salvaged_decode.py", &[out.to_str().unwrap()]).trim(),
    )
    .unwrap();
    assert_eq!(v["last_event"], "stop", "{v}");
    assert_eq!(v["recorder"]["clean_finish"], "false", "{v}");
    let s = Session::load(&out).unwrap();
    assert_eq!(v["counts"]["/sensors/board"], s.sensors.len(), "{v}");
    assert!(
        v["faults"].as_array().is_some_and(|f| f
            .iter()
            .any(|m| m.as_str().is_some_and(|m| m.starts_with("recording")))),
        "{v}"
    );
}

#[test]
fn file_size_limit_mid_experiment_ends_through_the_fault_path() {
    use std::os::unix::process::CommandExt;
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "fsize", 8.0, 1.0);
    let out = dir.path().join("fsize.mcap");
    let limit: libc::rlim_t = 512 * 1024;
    let mut cmd = leg();
    cmd.args(["run", "--sim", "--quiet", "--json", "--no-live", "-o"])
        .arg(&out)
        .arg(&exp);
    // SAFETY: runs in the forked child before exec; `setrlimit` is async-signal-safe and the
    // closure touches nothing but its copied limit.
    unsafe {
        cmd.pre_exec(move || {
            let l = libc::rlimit {
                rlim_cur: limit,
                rlim_max: limit,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &l) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    let o = cmd.output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    // Without SIGXFSZ ignored the kernel kills `leg` at the limit: no report at all.
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(o.status.signal(), None, "killed by a signal: {stderr}");
    let report = stdout
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str::<Value>(l).ok())
        .unwrap_or_else(|| panic!("no JSON report; stdout {stdout}\nstderr {stderr}"));
    let r = Run {
        status: o.status,
        report,
        stderr,
    };
    assert_recording_fault_path(
        &r,
        &out,
        &dir.path().join("fsize-recovered.mcap"),
        "File too large",
        8000,
        Kept::Salvaged,
    );
    assert!(std::fs::metadata(&out).unwrap().len() <= limit);
}

#[test]
fn a_write_error_mid_experiment_ends_through_the_fault_path() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "eio", 4.0, 1.0);
    let out = dir.path().join("eio.mcap");
    // Every write of the recording's file fails with EIO from t = 1 s on.
    let r = run_sim(&exp, &out, &["--inject", "record-error@1.0"]);
    assert_recording_fault_path(
        &r,
        &out,
        &dir.path().join("eio-recovered.mcap"),
        "os error 5",
        4000,
        Kept::Temporary,
    );
}

/// A daemon session's MCAP log times are Unix times (what viewers put on their timeline): each is
/// the message's monotonic host time plus one offset taken at the session's start, recorded in the
/// `session` metadata, so that they never jump within the session.
#[test]
fn daemon_recordings_carry_unix_log_times_that_never_jump() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "clock", 1.0, 1.0);
    let out = dir.path().join("clock.mcap");
    let before = leg_recorder::writer::unix_now_ns();
    let r = run_sim(&exp, &out, &[]);
    let after = leg_recorder::writer::unix_now_ns();
    assert!(r.status.success(), "{}", r.stderr);
    let s = Session::load(&out).unwrap();
    assert_eq!(s.metadata["session"]["log_time"], "unix");
    let offset: i64 = s.metadata["session"]["log_time_offset_ns"].parse().unwrap();
    let scan = leg_recorder::scan::Scan::of(&std::fs::read(&out).unwrap());
    let id = *scan
        .channels
        .iter()
        .find(|(_, c)| c.topic == "/sensors/board")
        .unwrap()
        .0;
    let log_times: Vec<u64> = scan
        .messages
        .iter()
        .filter(|m| m.channel_id == id)
        .map(|m| m.log_time)
        .collect();
    assert_eq!(log_times.len(), s.sensors.len());
    assert!(s.sensors.len() > 500);
    for (log, m) in log_times.iter().zip(&s.sensors) {
        assert_eq!(
            *log as i128 - m.host_time_ns as i128,
            offset as i128,
            "sample {}: the log time is not host time + the session's offset",
            m.seq
        );
    }
    // Unix times of this run, while the host times in the messages stay monotonic.
    assert!(
        log_times[0] >= before && *log_times.last().unwrap() <= after,
        "log times {}…{} outside the run {before}…{after}",
        log_times[0],
        log_times.last().unwrap()
    );
    assert!(
        s.sensors[0].host_time_ns < before / 2,
        "host times are not monotonic ones"
    );
}

/// A rig file: the shipped one with `from` replaced by `to`.
fn rig_with(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    let text =
        std::fs::read_to_string(leg_tests::workspace_root().join("configs/rig.toml")).unwrap();
    assert!(text.contains(from), "the shipped rig has no {from:?}");
    let p = dir.join(name);
    std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    p
}

/// The drive profile: a drive whose 0x60A9 contradicts the rig is refused before it is enabled
/// (nothing recorded, nothing moved); a drive without 0x60A9 whose velocity unit the rig gets
/// wrong ends the experiment through the fault path (code `velocity_unit`) as soon as the knee
/// moves; a rig that states the drive's unit runs clean.
#[test]
fn the_drive_s_velocity_unit_is_checked_before_and_during_the_experiment() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let exp = experiment(dir.path(), "units", 3.0, 1.0);

    // 0x60A9 says increments per second, the rig says rpm: refused, not enabled.
    let out = dir.path().join("refused.mcap");
    let o = leg()
        .args(["run", "--sim", "--quiet", "--no-live", "-o"])
        .arg(&out)
        .arg(&exp)
        .args(["--sim-drive-velocity-unit", "increments-per-s"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        stderr.contains("drive profile:") && stderr.contains("the rig says motor rpm"),
        "{stderr}"
    );
    assert!(stderr.contains("the drive was not enabled"), "{stderr}");
    assert!(!out.exists() && !leg_recorder::writer::temp_path(&out).exists());

    // The rig says increments per second; the drive reports rpm and has no 0x60A9.
    let rig = rig_with(
        dir.path(),
        "inc.toml",
        "velocity_unit = \"rpm\"",
        "velocity_unit = \"increments_per_s\"",
    );
    let out = dir.path().join("mismatch.mcap");
    let r = run_sim(
        &exp,
        &out,
        &[
            "--rig",
            rig.to_str().unwrap(),
            "--sim-drive-velocity-unit",
            "rpm",
            "--sim-drive-no-si-unit",
        ],
    );
    assert_fault_path(&r, &out, "velocity_unit");
    assert!(
        r.report["fault"]
            .as_str()
            .is_some_and(|f| f.contains("check [drive] velocity_unit")),
        "{}",
        r.report
    );
    let s = Session::load(&out).unwrap();
    let profile = s.events.iter().find(|e| e.kind == "drive_profile").unwrap();
    assert!(profile.detail.contains("no 0x60A9"), "{}", profile.detail);

    // Both say increments per second: the experiment runs to its end.
    let out = dir.path().join("agree.mcap");
    let r = run_sim(
        &exp,
        &out,
        &[
            "--rig",
            rig.to_str().unwrap(),
            "--sim-drive-velocity-unit",
            "increments-per-s",
        ],
    );
    assert!(r.status.success(), "{}\n{}", r.stderr, r.report);
    assert!(r.report["fault"].is_null(), "{}", r.report);
}
