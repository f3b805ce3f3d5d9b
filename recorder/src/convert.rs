//! Conversions between the bench's own types and recording messages:
//! simulated [`BenchSample`]s → records (`leg sim`), interchange CSV rows → records (`leg import`),
//! and a recorded [`Session`] → interchange rows at the native sample times (`leg export`).

use std::collections::HashMap;
use std::path::Path;

use leg_estimator::RigConfig;
use leg_estimator::bench::{BenchSample, RawReadings, SiReadings};
use leg_estimator::interchange::InterchangeRow;
use leg_estimator::sensors::calibration::Calibration;

use crate::error::RecorderError;
use crate::info::SessionInfo;
use crate::reader::Session;
use crate::record::Record;
use crate::schema::pb;
use crate::writer::{SessionWriter, WriteSummary, WriterOptions};

/// CiA 402 statusword "operation enabled" (ready, switched on, operation enabled, voltage enabled,
/// quick stop inactive).
pub const STATUSWORD_OPERATION_ENABLED: u32 = 0x0237;

/// Host time in ns for a session time in seconds (negative times are clamped to 0).
pub fn host_ns(t_s: f64) -> u64 {
    if t_s.is_finite() && t_s > 0.0 {
        (t_s * 1e9).round() as u64
    } else {
        0
    }
}

/// Torque in per mille of the rated torque referred to the knee, as sent in 0x6071 / read in 0x6077.
fn permille(tau_nm: f64, rated_knee_nm: f64) -> i32 {
    let p = (tau_nm / rated_knee_nm * 1000.0).round();
    p.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i32
}

/// The records of one simulated bench step: drive feedback, sensor sample, torque command and loop
/// timing. Host time is the simulated time (`t_s` in ns); `limited` says whether the command was clipped.
pub fn bench_step_records(
    s: &BenchSample,
    rig: &RigConfig,
    cal: &Calibration,
    limited: bool,
) -> [Record; 4] {
    let host = host_ns(s.t_s);
    let rated = rig.motor.rated_knee_torque_nm();
    let vel_counts = (s.truth.qd[1] * cal.optical_counts_per_rad).round();
    let velocity_counts_s = vel_counts.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
    let torque_actual_permille = permille(s.tau_applied_nm, rated);
    let drive = pb::DriveFeedback {
        seq: s.step,
        host_time_ns: host,
        device_time_s: s.t_s,
        raw_valid: true,
        position_counts: s.raw.optical_counts,
        velocity_counts_s,
        torque_actual_permille,
        statusword: STATUSWORD_OPERATION_ENABLED,
        q2_opt_rad: s.si.q2_opt_rad,
        qd2_opt_rad_s: f64::from(velocity_counts_s) / cal.optical_counts_per_rad,
        torque_actual_nm: f64::from(torque_actual_permille) * rated / 1000.0,
        negative_zero_mask: 0,
    };
    let sensor = sensor_sample(s.step, host, s.t_s, &s.raw, &s.si);
    let torque = pb::TorqueCommand {
        seq: s.step,
        host_time_ns: host,
        device_time_s: s.t_s,
        raw_valid: true,
        target_torque_permille: permille(s.tau_applied_nm, rated),
        tau2_cmd_nm: s.tau_applied_nm,
        limited,
    };
    let period = (rig.dt() * 1e9).round() as u64;
    let timing = pb::LoopTiming {
        seq: s.step,
        host_time_ns: host,
        period_ns: period,
        nominal_period_ns: period,
        compute_ns: 0,
        overruns: 0,
    };
    [
        Record::Drive(drive),
        Record::Sensor(sensor),
        Record::Torque(torque),
        Record::Timing(timing),
    ]
}

/// The sensor-board record of one sample from its raw counts and their calibration (the bench's
/// samples and the daemon's received frames both become records through this).
pub fn sensor_sample(
    seq: u64,
    host_time_ns: u64,
    board_time_s: f64,
    r: &RawReadings,
    si: &SiReadings,
) -> pb::SensorSample {
    pb::SensorSample {
        seq,
        host_time_ns,
        board_time_s,
        raw_valid: true,
        hall_pivot_counts: r.hall_counts[0],
        hall_knee_counts: r.hall_counts[1],
        shunt_code: u32::from(r.shunt_code),
        accel_x_counts: i32::from(r.accel_counts[0]),
        accel_y_counts: i32::from(r.accel_counts[1]),
        accel_z_counts: i32::from(r.accel_counts[2]),
        gyro_x_counts: i32::from(r.gyro_counts[0]),
        gyro_y_counts: i32::from(r.gyro_counts[1]),
        gyro_z_counts: i32::from(r.gyro_counts[2]),
        imu_fresh: r.imu_fresh,
        q1_hall_rad: si.q1_hall_rad,
        q2_hall_rad: si.q2_hall_rad,
        current_a: si.current_a,
        tau2_meas_nm: si.tau2_meas_nm,
        accel_x_m_s2: si.accel_m_s2[0],
        accel_y_m_s2: si.accel_m_s2[1],
        accel_z_m_s2: si.accel_m_s2[2],
        gyro_x_rad_s: si.gyro_rad_s[0],
        gyro_y_rad_s: si.gyro_rad_s[1],
        gyro_z_rad_s: si.gyro_rad_s[2],
        negative_zero_mask: 0,
    }
}

/// The records of one interchange row (sample index `k`): sensor sample, drive feedback and torque
/// command. The SI values are the CSV's; raw fields are 0 with `raw_valid = false`; values the CSV
/// lacks (drive speed and torque) are NaN; `current_a` is `tau2 / (k_t · N)` of `rig`. Host time is
/// `t` in ns, shifted by `-t_origin` (so that it is never negative).
pub fn row_records(row: &InterchangeRow, k: u64, t_origin: f64, rig: &RigConfig) -> [Record; 3] {
    let host = host_ns(row.t - t_origin);
    let sensor = pb::SensorSample {
        seq: k,
        host_time_ns: host,
        board_time_s: row.t,
        raw_valid: false,
        imu_fresh: true,
        q1_hall_rad: row.q1_hall,
        q2_hall_rad: row.q2_hall,
        current_a: row.tau2 / rig.motor.knee_torque_per_amp(),
        tau2_meas_nm: row.tau2,
        accel_x_m_s2: row.ax,
        accel_y_m_s2: row.ay,
        accel_z_m_s2: row.az,
        gyro_x_rad_s: row.gx,
        gyro_y_rad_s: row.gy,
        gyro_z_rad_s: row.gz,
        ..Default::default()
    };
    let drive = pb::DriveFeedback {
        seq: k,
        host_time_ns: host,
        device_time_s: row.t,
        raw_valid: false,
        q2_opt_rad: row.q2_opt,
        qd2_opt_rad_s: f64::NAN,
        torque_actual_nm: f64::NAN,
        ..Default::default()
    };
    let torque = pb::TorqueCommand {
        seq: k,
        host_time_ns: host,
        device_time_s: row.t,
        raw_valid: false,
        target_torque_permille: 0,
        tau2_cmd_nm: row.tau2,
        limited: row.tau2.abs() > rig.limits.knee_torque_nm,
    };
    [
        Record::Sensor(sensor),
        Record::Drive(drive),
        Record::Torque(torque),
    ]
}

/// An experiment event record.
pub fn event(host_time_ns: u64, device_time_s: f64, kind: &str, detail: &str) -> Record {
    Record::Event(pb::ExperimentEvent {
        host_time_ns,
        device_time_s,
        kind: kind.into(),
        detail: detail.into(),
    })
}

/// Write interchange rows as a session (`leg import`): `info.rig` should hold the rig. An existing
/// `path` is refused unless `overwrite`.
pub fn import_rows(
    path: &Path,
    rows: &[InterchangeRow],
    rig: &RigConfig,
    info: &SessionInfo,
    overwrite: bool,
) -> Result<WriteSummary, RecorderError> {
    let opts = WriterOptions {
        overwrite,
        viewer: Some(crate::viewer::LegGeometry::of(rig)),
        ..WriterOptions::default()
    };
    let mut w = SessionWriter::create(path, info, &opts)?;
    let t_origin = rows.first().map_or(0.0, |r| r.t.min(0.0));
    if let Some(first) = rows.first() {
        w.write(&event(
            host_ns(first.t - t_origin),
            first.t,
            "start",
            "import",
        ))?;
    }
    for (k, row) in rows.iter().enumerate() {
        for r in row_records(row, k as u64, t_origin, rig) {
            w.write(&r)?;
        }
    }
    if let Some(last) = rows.last() {
        w.write(&event(host_ns(last.t - t_origin), last.t, "stop", "import"))?;
    }
    w.finish(0)
}

/// The interchange rows of a session at the native sample times: one row per sensor-board sample,
/// joined with the drive feedback of the same `seq` (or else the latest one received before it).
/// Lossless for sessions written by `leg import` and `leg sim`.
pub fn session_rows(session: &Session) -> Result<Vec<InterchangeRow>, RecorderError> {
    if session.sensors.is_empty() {
        return Err(RecorderError::Invalid {
            path: session.path.clone(),
            message: "no sensor-board samples (/sensors/board)".into(),
        });
    }
    if session.drive.is_empty() {
        return Err(RecorderError::Invalid {
            path: session.path.clone(),
            message: "no drive feedback (/drive/feedback): q2_opt is unknown".into(),
        });
    }
    let by_seq: HashMap<u64, usize> = session
        .drive
        .iter()
        .enumerate()
        .map(|(i, d)| (d.seq, i))
        .collect();
    let mut drive_sorted: Vec<&pb::DriveFeedback> = session.drive.iter().collect();
    drive_sorted.sort_by_key(|d| d.host_time_ns);
    let mut rows = Vec::with_capacity(session.sensors.len());
    for s in &session.sensors {
        let d = match by_seq.get(&s.seq) {
            Some(&i) => &session.drive[i],
            None => {
                let n = drive_sorted.partition_point(|d| d.host_time_ns <= s.host_time_ns);
                drive_sorted[n.saturating_sub(1)]
            }
        };
        rows.push(sensor_row(s, d.q2_opt_rad));
    }
    Ok(rows)
}

/// The interchange row of a sensor sample with the given optical knee angle (`t` = board time).
pub fn sensor_row(s: &pb::SensorSample, q2_opt: f64) -> InterchangeRow {
    InterchangeRow {
        t: s.board_time_s,
        tau2: s.tau2_meas_nm,
        q2_opt,
        q1_hall: s.q1_hall_rad,
        q2_hall: s.q2_hall_rad,
        ax: s.accel_x_m_s2,
        ay: s.accel_y_m_s2,
        az: s.accel_z_m_s2,
        gx: s.gyro_x_rad_s,
        gy: s.gyro_y_rad_s,
        gz: s.gyro_z_rad_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize) -> Vec<InterchangeRow> {
        (0..n)
            .map(|k| {
                let t = k as f64 * 0.001;
                InterchangeRow {
                    t,
                    tau2: (t * 7.0).sin() * 0.3,
                    q2_opt: 0.1 + t,
                    q1_hall: -0.2 * t,
                    q2_hall: 0.1 + t + 1e-17,
                    ax: 0.1,
                    ay: 9.81 - t,
                    az: 0.0,
                    gx: -0.0,
                    gy: 1e-300,
                    gz: -t / 3.0,
                }
            })
            .collect()
    }

    #[test]
    fn import_then_export_is_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        let rig = RigConfig::default();
        let mut info = SessionInfo::new("import");
        info.rig = Some(rig.clone());
        let input = rows(2500);
        let sum = import_rows(&path, &input, &rig, &info, false).unwrap();
        assert_eq!(
            sum.per_topic[crate::schema::Topic::SensorBoard.index()],
            2500
        );
        let s = Session::load(&path).unwrap();
        let out = session_rows(&s).unwrap();
        assert_eq!(out.len(), input.len());
        for (a, b) in input.iter().zip(&out) {
            assert_eq!(a.values().map(f64::to_bits), b.values().map(f64::to_bits));
        }
        assert_eq!(s.rig().unwrap(), rig);
        assert!(
            s.drive
                .iter()
                .all(|d| !d.raw_valid && d.qd2_opt_rad_s.is_nan())
        );
    }
}
