//! Rig configuration: the shipped file equals the built-in defaults, partial files are accepted, and bad
//! files get errors that name the file, the key and what is wrong.

use leg_estimator::RigConfig;
use leg_estimator::config::ConfigError;

fn err(text: &str) -> String {
    match RigConfig::from_toml_str(text, "bad.toml") {
        Ok(_) => panic!("config was accepted:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn shipped_default_rig_equals_builtin_defaults() {
    let shipped = RigConfig::load_or_default(None).expect("embedded default parses");
    assert_eq!(shipped, RigConfig::default());
    let from_file = RigConfig::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/rig.toml"
    )))
    .expect("configs/rig.toml parses");
    assert_eq!(from_file, RigConfig::default());
}

#[test]
fn a_file_with_only_imu_distance_and_gravity_is_accepted() {
    let cfg = RigConfig::from_toml_str(
        "[leg]\ngravity_m_s2 = 9.80665\n[sensors.imu]\ndistance_m = 0.17\n",
        "min.toml",
    )
    .expect("partial rig accepted");
    assert_eq!(cfg.leg.gravity_m_s2, 9.80665);
    assert_eq!(cfg.sensors.imu.distance_m, 0.17);
    assert_eq!(cfg.leg.m1_kg, RigConfig::default().leg.m1_kg);
}

#[test]
fn unknown_key_is_named() {
    let e = err("[leg]\nmass_kg = 3.0\n");
    assert!(e.starts_with("bad.toml: key `leg"), "{e}");
    assert!(e.contains("mass_kg"), "{e}");
}

#[test]
fn wrong_type_is_named_with_its_key() {
    let e = err("[sensors.imu]\ndistance_m = \"twenty\"\n");
    assert!(
        e.contains("bad.toml") && e.contains("sensors.imu.distance_m"),
        "{e}"
    );
}

#[test]
fn out_of_range_values_are_named() {
    let e = err("[leg]\nm1_kg = -1.0\n");
    assert!(
        e.contains("bad.toml: key `leg.m1_kg`") && e.contains("> 0"),
        "{e}"
    );
    let e = err("[sensors.imu]\naccel_range_g = 3\n");
    assert!(e.contains("sensors.imu.accel_range_g"), "{e}");
    let e = err("[limits]\nknee_angle_min_rad = 1.0\nknee_angle_max_rad = 0.5\n");
    assert!(e.contains("limits.knee_angle_min_rad"), "{e}");
    let e = err("[sensors.imu]\nrate_hz = 300.0\n");
    assert!(
        e.contains("sensors.imu.rate_hz") && e.contains("divide"),
        "{e}"
    );
}

#[test]
fn syntax_error_names_the_file() {
    let e = err("[leg\n");
    assert!(e.starts_with("bad.toml:"), "{e}");
}

#[test]
fn missing_file_names_the_path() {
    let e = RigConfig::load(std::path::Path::new("/nonexistent/rig.toml")).unwrap_err();
    assert!(matches!(e, ConfigError::Read { .. }));
    assert!(e.to_string().contains("/nonexistent/rig.toml"));
}

#[test]
fn config_round_trips_through_toml() {
    let mut cfg = RigConfig::default();
    cfg.effects.cogging.enabled = true;
    let text = cfg.to_toml_string();
    let back = RigConfig::from_toml_str(&text, "round-trip").expect("serialized config parses");
    assert_eq!(back, cfg);
}

#[test]
fn lockstep_watchdogs_raise_what_a_host_stall_trips_and_keep_the_rest() {
    let w = RigConfig::default().watchdogs;
    let l = w.for_lockstep();
    assert_eq!(l.stall_limit_ms, w.lockstep_stall_limit_ms);
    assert_eq!(l.heartbeat_timeout_ms, w.lockstep_stall_limit_ms);
    assert_eq!(
        u32::from(l.drive_rpdo_timeout_ms),
        w.lockstep_stall_limit_ms
    );
    assert_eq!(l.sensor_timeout_ms, w.sensor_timeout_ms);
    assert_eq!(l.period_us, w.period_us);
    // Never lowered; a disabled drive deadline stays disabled.
    let mut big = w.clone();
    big.heartbeat_timeout_ms = 5000;
    big.drive_rpdo_timeout_ms = 0;
    let l = big.for_lockstep();
    assert_eq!(l.heartbeat_timeout_ms, 5000);
    assert_eq!(l.drive_rpdo_timeout_ms, 0);
}

#[test]
fn device_settings_are_checked_by_their_one_parse() {
    let e = err("[devices]\nsim_mode = \"lock-step\"\n");
    assert!(
        e.contains("bad.toml: key `devices.sim_mode`")
            && e.contains("\"lockstep\" or \"realtime\""),
        "{e}"
    );
    let e = err("[devices]\nboard = \"\"\n");
    assert!(
        e.contains("devices.board") && e.contains("serial port"),
        "{e}"
    );
    let cfg = RigConfig::from_toml_str(
        "[devices]\ndrive = \"socketcan:can0\"\nboard = \"/dev/ttyACM1\"\nsim_mode = \"realtime\"\n",
        "real.toml",
    )
    .expect("real devices accepted");
    assert_eq!(
        cfg.devices.drive,
        leg_estimator::config::DriveSetting::Can("socketcan:can0".into())
    );
    let back = RigConfig::from_toml_str(&cfg.to_toml_string(), "round-trip").unwrap();
    assert_eq!(back, cfg);
}
