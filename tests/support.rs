//! Shared support for tests that need an independent peer (Python packages in the test venv).
//!
//! [`python`] returns the interpreter of the pinned test venv. It uses `$LEG_PYTHON` when set (the test
//! script sets it), otherwise runs `scripts/setup-test-env.sh`, which installs the venv idempotently.
//! It panics — failing the test — when the peer cannot be set up: such tests never skip silently.
//! [`Tmpfs`] mounts a small file system for the disk-full tests.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// A small tmpfs mounted for one test on a directory (its field), unmounted when dropped.
pub struct Tmpfs(pub PathBuf);

impl Tmpfs {
    /// Mount a tmpfs of `size` (e.g. `1m`) on `dir`. Fails, never skips: the tests run as root
    /// here and in CI.
    pub fn mount(dir: &Path, size: &str) -> Self {
        std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        let o = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .output()
            .unwrap_or_else(|e| panic!("running mount: {e}"));
        assert!(
            o.status.success(),
            "mounting a {size} tmpfs on {} failed (the test needs root): {}",
            dir.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        Self(dir.to_path_buf())
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Path of the test venv's Python interpreter, setting the venv up if needed.
pub fn python() -> PathBuf {
    static PY: OnceLock<PathBuf> = OnceLock::new();
    PY.get_or_init(|| {
        if let Some(p) = std::env::var_os("LEG_PYTHON") {
            return PathBuf::from(p);
        }
        let script = workspace_root().join("scripts/setup-test-env.sh");
        let out = Command::new("bash")
            .arg(&script)
            .output()
            .unwrap_or_else(|e| panic!("cannot run {}: {e}", script.display()));
        assert!(
            out.status.success(),
            "the Python test peer could not be set up ({}):\n{}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        let last = stdout.lines().last().unwrap_or_default().trim().to_string();
        assert!(!last.is_empty(), "setup script printed no interpreter path");
        PathBuf::from(last)
    })
    .clone()
}

/// Run a Python script from `tests/python/` with arguments; panics with its stderr on failure and
/// returns its stdout.
pub fn run_python(script: &str, args: &[&str]) -> String {
    let path = workspace_root().join("tests/python").join(script);
    let out = Command::new(python())
        .arg(&path)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", path.display()));
    assert!(
        out.status.success(),
        "{} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        path.display(),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Simulate `seconds` of the default multisine knee torque on the MuJoCo leg of
/// `tests/python/mujoco_leg_session.py`, built from `rig`'s physical parameters and sensor noise, with
/// the extra input keys `extra` (e.g. `{"knee_armature": 0.003}`; with `"position_mode"` the knee torque
/// comes from the script's PD loop instead), and read the interchange CSV it writes.
pub fn mujoco_leg_session(
    rig: &leg_estimator::RigConfig,
    seconds: f64,
    seed: u64,
    extra: serde_json::Value,
) -> Vec<leg_estimator::interchange::InterchangeRow> {
    let l = &rig.leg;
    let rate = 1000.0;
    let n = (seconds * rate) as usize;
    let ex = leg_estimator::excitation::Multisine::default_knee_torque();
    let tau: Vec<f64> = (0..n)
        .map(|k| {
            ex.value(k as f64 / rate, seconds)
                .clamp(-rig.limits.knee_torque_nm, rig.limits.knee_torque_nm)
        })
        .collect();
    let imu = &rig.sensors.imu;
    let knee_torque_per_amp = rig.motor.torque_constant_nm_a * rig.motor.gear_ratio;
    let mut input = serde_json::json!({
        "params": {
            "l1": l.l1_m, "lc1": l.lc1_m, "m1": l.m1_kg, "i1": l.i1_kg_m2,
            "lc2": l.lc2_m, "m2": l.m2_kg, "i2": l.i2_kg_m2,
            "b1": l.viscous_pivot_nm_s_rad, "b2": l.viscous_knee_nm_s_rad,
            "fc1": l.coulomb_pivot_nm, "fc2": l.coulomb_knee_nm,
            "vs": rig.simulation.coulomb_smoothing_rad_s,
            "l_s": imu.distance_m, "g": l.gravity_m_s2,
        },
        "tau": tau,
        "rate_hz": rate,
        "substeps": 10,
        "noise": {
            "accel": imu.accel_noise_density_m_s2_rthz * imu.rate_hz.sqrt(),
            "gyro": imu.gyro_noise_density_rad_s_rthz * imu.rate_hz.sqrt(),
            "torque": rig.sensors.shunt.noise_a * knee_torque_per_amp,
            "hall_counts": rig.sensors.hall.noise_counts,
            "hall_bits": rig.sensors.hall.bits,
            "optical_counts_per_rad": rig.sensors.optical.counts_per_rev as f64 * rig.motor.gear_ratio
                / std::f64::consts::TAU,
        },
        "seed": seed,
    });
    if let (Some(obj), Some(add)) = (input.as_object_mut(), extra.as_object()) {
        for (k, v) in add {
            obj.insert(k.clone(), v.clone());
        }
        // A position-mode session computes its torque in the loop instead.
        if obj.contains_key("position_mode") {
            obj.remove("tau");
        }
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("session.json");
    let csv = dir.path().join("session.csv");
    std::fs::write(&json, input.to_string()).expect("write input");
    let out = run_python(
        "mujoco_leg_session.py",
        &[
            json.to_str().expect("utf-8 path"),
            csv.to_str().expect("utf-8 path"),
        ],
    );
    eprintln!("mujoco: {}", out.trim());
    let rows = leg_estimator::interchange::read_csv_file(&csv)
        .expect("MuJoCo CSV reads as an interchange session");
    assert_eq!(rows.len(), n, "MuJoCo wrote every sample");
    rows
}
