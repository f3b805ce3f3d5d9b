//! What a session writes into its recording besides the logger's streams: the session's
//! description (rig, experiment, devices, attached files) and the conversion of a sensor-board
//! sample into its recorder message.

use std::collections::BTreeMap;

use leg_drivers::sensor_board::link::ReceivedSample;
use leg_estimator::bench::{RawReadings, SiReadings};
use leg_estimator::sensors::calibration::Calibration;
use leg_recorder::SessionInfo;
use leg_recorder::convert::sensor_sample;
use leg_recorder::info::AttachmentFile;
use leg_recorder::record::Record;

use crate::devices::rt_links::{MonoClock, reading};

use super::options::SessionOptions;

/// The recording's session description: rig, experiment, devices, the experiment and rig files.
pub(super) fn session_info(o: &SessionOptions) -> SessionInfo {
    let mut info = SessionInfo::new("daemon");
    info.rig = Some(o.rig.clone());
    let mut exp = BTreeMap::new();
    exp.insert("name".to_string(), o.spec.name.clone());
    exp.insert("duration_s".to_string(), o.spec.duration_s.to_string());
    exp.insert(
        "mode".to_string(),
        format!("{:?}", o.spec.mode).to_lowercase(),
    );
    if let Some([a, b]) = o.spec.segments.identification_s {
        exp.insert("identification_s".to_string(), format!("{a},{b}"));
    }
    if let Some([a, b]) = o.spec.segments.validation_s {
        exp.insert("validation_s".to_string(), format!("{a},{b}"));
    }
    info.experiment = exp;
    info.session
        .insert("devices".to_string(), o.devices.describe());
    info.session
        .insert("seed".to_string(), o.devices.seed.to_string());
    // Drive records are numbered by TPDO set (one per SYNC), gaps meaning sets lost.
    info.session
        .insert("drive_seq".to_string(), "tpdo_set".to_string());
    if o.devices.lockstep() && o.devices.all_simulated() {
        // One board sample and one TPDO set per SYNC: the aligner pairs them by SYNC.
        info.session
            .insert("pairing".to_string(), "one_to_one".to_string());
    }
    info.attachments.push(AttachmentFile {
        name: "experiment.toml".into(),
        media_type: "application/toml".into(),
        data: o.spec_text.clone().into_bytes(),
    });
    info.attachments.push(AttachmentFile {
        name: "rig.toml".into(),
        media_type: "application/toml".into(),
        data: o
            .rig_text
            .clone()
            .unwrap_or_else(|| leg_estimator::config::DEFAULT_RIG_TOML.to_string())
            .into_bytes(),
    });
    info
}

/// A sensor-board sample as its recorder message (raw codes and SI values).
pub(super) fn sensor_record(s: &ReceivedSample, cal: &Calibration, clock: &MonoClock) -> Record {
    let r = reading(s, cal, clock);
    let p = &s.frame.payload;
    let raw = RawReadings {
        optical_counts: 0,
        hall_counts: p.hall_counts.map(u32::from),
        shunt_code: p.shunt_code,
        accel_counts: p.accel_counts,
        gyro_counts: p.gyro_counts,
        imu_fresh: p
            .status
            .contains(leg_drivers::sensor_board::StatusFlags::IMU_FRESH),
    };
    let si = SiReadings {
        q2_opt_rad: f64::NAN,
        q1_hall_rad: r.q1_hall_rad,
        q2_hall_rad: r.q2_hall_rad,
        current_a: r.current_a,
        tau2_meas_nm: r.tau2_nm,
        accel_m_s2: r.accel_m_s2,
        gyro_rad_s: r.gyro_rad_s,
    };
    Record::Sensor(sensor_sample(
        u64::from(s.frame.seq),
        r.rx_ns,
        s.frame.board_time_us as f64 * 1e-6,
        &raw,
        &si,
    ))
}
