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

    /// Append the protobuf encoding to `buf`.
    pub fn encode_into(&self, buf: &mut Vec<u8>) {
        // Encoding into a Vec cannot run out of capacity, so the Result is always Ok.
        let _ = match self {
            Record::Drive(m) => m.encode(buf),
            Record::Sensor(m) => m.encode(buf),
            Record::Torque(m) => m.encode(buf),
            Record::Timing(m) => m.encode(buf),
            Record::Event(m) => m.encode(buf),
            Record::Fault(m) => m.encode(buf),
            Record::Estimate(m) => m.encode(buf),
            Record::Stats(m) => m.encode(buf),
        };
    }

    /// Decode a message of channel `topic`.
    pub fn decode(topic: Topic, data: &[u8]) -> Result<Record, prost::DecodeError> {
        Ok(match topic {
            Topic::DriveFeedback => Record::Drive(pb::DriveFeedback::decode(data)?),
            Topic::SensorBoard => Record::Sensor(pb::SensorSample::decode(data)?),
            Topic::TorqueCommand => Record::Torque(pb::TorqueCommand::decode(data)?),
            Topic::LoopTiming => Record::Timing(pb::LoopTiming::decode(data)?),
            Topic::ExperimentEvents => Record::Event(pb::ExperimentEvent::decode(data)?),
            Topic::Faults => Record::Fault(pb::Fault::decode(data)?),
            Topic::LiveEstimate => Record::Estimate(pb::LiveEstimate::decode(data)?),
            Topic::RecorderStats => Record::Stats(pb::RecorderStats::decode(data)?),
        })
    }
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
        }
    }
}
