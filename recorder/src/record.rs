//! [`Record`]: one message destined for one channel.

use prost::Message;

use crate::schema::{Topic, pb};

/// A message for one of the session's channels.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    /// Drive feedback.
    Drive(pb::DriveFeedback),
    /// Sensor-board sample.
    Sensor(pb::SensorSample),
    /// Torque command.
    Torque(pb::TorqueCommand),
    /// Loop timing.
    Timing(pb::LoopTiming),
    /// Experiment event.
    Event(pb::ExperimentEvent),
    /// Fault.
    Fault(pb::Fault),
    /// Live estimate.
    Estimate(pb::LiveEstimate),
    /// Recorder statistics.
    Stats(pb::RecorderStats),
}

impl Record {
    /// The channel the record belongs to.
    pub fn topic(&self) -> Topic {
        match self {
            Record::Drive(_) => Topic::DriveFeedback,
            Record::Sensor(_) => Topic::SensorBoard,
            Record::Torque(_) => Topic::TorqueCommand,
            Record::Timing(_) => Topic::LoopTiming,
            Record::Event(_) => Topic::ExperimentEvents,
            Record::Fault(_) => Topic::Faults,
            Record::Estimate(_) => Topic::LiveEstimate,
            Record::Stats(_) => Topic::RecorderStats,
        }
    }

    /// Host receive time in ns (the MCAP log time).
    pub fn host_time_ns(&self) -> u64 {
        match self {
            Record::Drive(m) => m.host_time_ns,
            Record::Sensor(m) => m.host_time_ns,
            Record::Torque(m) => m.host_time_ns,
            Record::Timing(m) => m.host_time_ns,
            Record::Event(m) => m.host_time_ns,
            Record::Fault(m) => m.host_time_ns,
            Record::Estimate(m) => m.host_time_ns,
            Record::Stats(m) => m.host_time_ns,
        }
    }

    /// Device time in ns (the MCAP publish time); the host time when the source has no clock.
    pub fn device_time_ns(&self) -> u64 {
        let secs = match self {
            Record::Drive(m) => m.device_time_s,
            Record::Sensor(m) => m.board_time_s,
            Record::Torque(m) => m.device_time_s,
            Record::Event(m) => m.device_time_s,
            _ => f64::NAN,
        };
        if secs.is_finite() && secs >= 0.0 {
            (secs * 1e9).round() as u64
        } else {
            self.host_time_ns()
        }
    }

    /// Append the protobuf encoding to `buf`, with `negative_zero_mask` set from the values.
    pub fn encode_into(&self, buf: &mut Vec<u8>) {
        // Encoding into a Vec cannot run out of capacity, so the Result is always Ok.
        let _ = match self {
            Record::Drive(m) => {
                let mask = neg_zero_mask(&[m.q2_opt_rad]);
                if mask != m.negative_zero_mask {
                    let mut c = *m;
                    c.negative_zero_mask = mask;
                    c.encode(buf)
                } else {
                    m.encode(buf)
                }
            }
            Record::Sensor(m) => {
                let mask = neg_zero_mask(&sensor_si(m));
                if mask != m.negative_zero_mask {
                    let mut c = *m;
                    c.negative_zero_mask = mask;
                    c.encode(buf)
                } else {
                    m.encode(buf)
                }
            }
            Record::Torque(m) => m.encode(buf),
            Record::Timing(m) => m.encode(buf),
            Record::Event(m) => m.encode(buf),
            Record::Fault(m) => m.encode(buf),
            Record::Estimate(m) => m.encode(buf),
            Record::Stats(m) => m.encode(buf),
        };
    }

    /// Decode a message of channel `topic`, restoring the sign of zeros from `negative_zero_mask`.
    pub fn decode(topic: Topic, data: &[u8]) -> Result<Record, prost::DecodeError> {
        Ok(match topic {
            Topic::DriveFeedback => {
                let mut m = pb::DriveFeedback::decode(data)?;
                if m.negative_zero_mask & 1 != 0 && m.q2_opt_rad == 0.0 {
                    m.q2_opt_rad = -0.0;
                }
                Record::Drive(m)
            }
            Topic::SensorBoard => {
                let mut m = pb::SensorSample::decode(data)?;
                if m.negative_zero_mask != 0 {
                    let mask = m.negative_zero_mask;
                    for (k, v) in sensor_si_mut(&mut m).into_iter().enumerate() {
                        if mask & (1 << k) != 0 && *v == 0.0 {
                            *v = -0.0;
                        }
                    }
                }
                Record::Sensor(m)
            }
            Topic::TorqueCommand => Record::Torque(pb::TorqueCommand::decode(data)?),
            Topic::LoopTiming => Record::Timing(pb::LoopTiming::decode(data)?),
            Topic::ExperimentEvents => Record::Event(pb::ExperimentEvent::decode(data)?),
            Topic::Faults => Record::Fault(pb::Fault::decode(data)?),
            Topic::LiveEstimate => Record::Estimate(pb::LiveEstimate::decode(data)?),
            Topic::RecorderStats => Record::Stats(pb::RecorderStats::decode(data)?),
        })
    }
}

/// Bit k set when `values[k]` is −0.0.
fn neg_zero_mask(values: &[f64]) -> u32 {
    values
        .iter()
        .enumerate()
        .filter(|(_, v)| **v == 0.0 && v.is_sign_negative())
        .fold(0, |m, (k, _)| m | (1 << k))
}

/// The sensor sample's SI values in `negative_zero_mask` bit order.
fn sensor_si(m: &pb::SensorSample) -> [f64; 10] {
    [
        m.board_time_s,
        m.tau2_meas_nm,
        m.q1_hall_rad,
        m.q2_hall_rad,
        m.accel_x_m_s2,
        m.accel_y_m_s2,
        m.accel_z_m_s2,
        m.gyro_x_rad_s,
        m.gyro_y_rad_s,
        m.gyro_z_rad_s,
    ]
}

fn sensor_si_mut(m: &mut pb::SensorSample) -> [&mut f64; 10] {
    [
        &mut m.board_time_s,
        &mut m.tau2_meas_nm,
        &mut m.q1_hall_rad,
        &mut m.q2_hall_rad,
        &mut m.accel_x_m_s2,
        &mut m.accel_y_m_s2,
        &mut m.accel_z_m_s2,
        &mut m.gyro_x_rad_s,
        &mut m.gyro_y_rad_s,
        &mut m.gyro_z_rad_s,
    ]
}

macro_rules! from_message {
    ($($t:ident => $v:ident),* $(,)?) => {
        $(impl From<pb::$t> for Record {
            fn from(m: pb::$t) -> Self {
                Record::$v(m)
            }
        })*
    };
}
from_message!(
    DriveFeedback => Drive,
    SensorSample => Sensor,
    TorqueCommand => Torque,
    LoopTiming => Timing,
    ExperimentEvent => Event,
    Fault => Fault,
    LiveEstimate => Estimate,
    RecorderStats => Stats,
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encode_decode_round_trip_per_topic() {
        let recs = [
            Record::Sensor(pb::SensorSample {
                seq: 7,
                host_time_ns: 123,
                board_time_s: 0.1 + 0.2,
                tau2_meas_nm: -0.0,
                accel_y_m_s2: -9.81,
                hall_pivot_counts: 16383,
                gyro_z_counts: -42,
                ..Default::default()
            }),
            Record::Drive(pb::DriveFeedback {
                position_counts: -1_000_000_000_000,
                q2_opt_rad: f64::NAN,
                ..Default::default()
            }),
            Record::Event(pb::ExperimentEvent {
                kind: "start".into(),
                detail: "{\"x\":1}".into(),
                ..Default::default()
            }),
        ];
        for r in recs {
            let mut buf = Vec::new();
            r.encode_into(&mut buf);
            let back = Record::decode(r.topic(), &buf).unwrap();
            // NaN != NaN, so compare the encodings.
            let mut again = Vec::new();
            back.encode_into(&mut again);
            assert_eq!(buf, again);
            assert_eq!(back.topic(), r.topic());
            if let Record::Sensor(m) = &back {
                assert!(m.tau2_meas_nm == 0.0 && m.tau2_meas_nm.is_sign_negative());
                assert_eq!(m.negative_zero_mask, 0b10);
            }
        }
    }
}
