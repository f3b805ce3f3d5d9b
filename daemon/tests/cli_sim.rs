//! `leg sim` end to end: the noise-free CSV obeys the IMU measurement model when checked independently
//! (numpy, central differences of the Hall columns); runs are reproducible for a seed; bad input fails
//! with a message naming the problem.

use std::process::Command;

fn leg() -> Command {
    Command::new(env!("CARGO_BIN_EXE_leg"))
}

#[test]
fn noise_free_sim_obeys_the_imu_kinematics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("nn.csv");
    let st = leg()
        .args(["sim", "--no-noise", "--seconds", "20", "-o"])
        .arg(&csv)
        .status()
        .expect("run leg");
    assert!(st.success());
    let rig = leg_estimator::RigConfig::default();
    let l_s = rig.sensors.imu.distance_m.to_string();
    let g = rig.leg.gravity_m_s2.to_string();
    let out = leg_tests::run_python(
        "check_sim_kinematics.py",
        &[csv.to_str().expect("utf-8"), &l_s, &g],
    );
    let v: serde_json::Value = serde_json::from_str(&out).expect("checker output");
    let f = |k: &str| v[k].as_f64().expect("number");
    eprintln!("max residuals: {v}");
    // Central differences over 2 ms cannot follow the friction switch at velocity reversals exactly;
    // everything else is at the finite-difference truncation level (see docs/simulation.md).
    assert!(
        f("ax") < 0.01,
        "a_x residual {} m/s² (scale {})",
        f("ax"),
        f("ax_scale")
    );
    assert!(f("ay") < 1e-3, "a_y residual {}", f("ay"));
    assert!(f("gz") < 1e-3, "g_z residual {}", f("gz"));
    assert_eq!(f("az"), 0.0);
    assert_eq!(f("gxy"), 0.0);
    assert!(
        f("ax_scale") > 1.0 && f("gz_scale") > 0.5,
        "the excitation must actually move the leg"
    );
}

#[test]
fn same_seed_gives_identical_files_and_other_seeds_differ() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = |name: &str, seed: &str| {
        let p = dir.path().join(name);
        let st = leg()
            .args(["sim", "--seconds", "2", "--seed", seed, "-o"])
            .arg(&p)
            .status()
            .expect("run leg");
        assert!(st.success());
        std::fs::read(p).expect("read csv")
    };
    let a = run("a.csv", "5");
    let b = run("b.csv", "5");
    let c = run("c.csv", "6");
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(
        String::from_utf8_lossy(&a).lines().count(),
        2001,
        "header + 2 s at 1 kHz"
    );
}

#[test]
fn bad_rig_file_fails_naming_file_and_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, "[sensors.imu]\ndistance_m = -0.2\n").expect("write");
    let out = leg()
        .args(["sim", "--seconds", "1", "--rig"])
        .arg(&rig)
        .args(["-o"])
        .arg(dir.path().join("x.csv"))
        .output()
        .expect("run leg");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("rig.toml") && err.contains("sensors.imu.distance_m"),
        "{err}"
    );
    assert!(
        !err.contains("Stack backtrace"),
        "errors are reported without a backtrace: {err}"
    );
}
