//! The viewer channels, their messages and the record that carries one.

use foxglove::Encode;
use foxglove::messages::{FrameTransforms, Log, SceneUpdate};

/// The viewer channels, in channel-id order after [`crate::schema::Topic::ALL`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ViewerTopic {
    /// The leg's frames (measured and estimated), `foxglove.FrameTransforms`.
    Transforms,
    /// The links, joints and IMU drawn in those frames, `foxglove.SceneUpdate`.
    Scene,
    /// Events and faults as log lines, `foxglove.Log`.
    Log,
}

impl ViewerTopic {
    /// Every viewer channel.
    pub const ALL: [ViewerTopic; 3] = [
        ViewerTopic::Transforms,
        ViewerTopic::Scene,
        ViewerTopic::Log,
    ];

    /// The MCAP topic (and live channel) name.
    pub fn name(self) -> &'static str {
        match self {
            ViewerTopic::Transforms => "/leg/transforms",
            ViewerTopic::Scene => "/leg/scene",
            ViewerTopic::Log => "/leg/log",
        }
    }

    /// The schema: its name and its protobuf FileDescriptorSet, as the Foxglove SDK defines them.
    pub fn schema(self) -> (String, std::borrow::Cow<'static, [u8]>) {
        let s = match self {
            ViewerTopic::Transforms => FrameTransforms::get_schema(),
            ViewerTopic::Scene => SceneUpdate::get_schema(),
            ViewerTopic::Log => Log::get_schema(),
        };
        match s {
            Some(s) => (s.name, s.data),
            // The SDK's protobuf messages always carry their schema.
            None => (String::new(), std::borrow::Cow::Borrowed(&[])),
        }
    }

    /// Position in [`ViewerTopic::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The viewer channel with this name.
    pub fn from_name(name: &str) -> Option<ViewerTopic> {
        ViewerTopic::ALL.into_iter().find(|t| t.name() == name)
    }
}

/// The message of one viewer channel.
#[derive(Debug, Clone, PartialEq)]
pub enum ViewerMessage {
    /// The leg's frames.
    Transforms(FrameTransforms),
    /// The leg's drawing.
    Scene(SceneUpdate),
    /// An event or a fault.
    Log(Log),
}

/// One viewer message and the host time it belongs to (the recording adds the session's log-time
/// offset, as for every record).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewerRecord {
    /// Host time [ns] (CLOCK_MONOTONIC in daemon sessions) of the data it was derived from.
    pub host_time_ns: u64,
    /// The message.
    pub message: ViewerMessage,
}

impl ViewerRecord {
    /// Its channel.
    pub fn topic(&self) -> ViewerTopic {
        match self.message {
            ViewerMessage::Transforms(_) => ViewerTopic::Transforms,
            ViewerMessage::Scene(_) => ViewerTopic::Scene,
            ViewerMessage::Log(_) => ViewerTopic::Log,
        }
    }

    /// Append the protobuf encoding to `buf`.
    pub fn encode_into(&self, buf: &mut Vec<u8>) {
        // Encoding into a Vec cannot run out of capacity.
        let _ = match &self.message {
            ViewerMessage::Transforms(m) => Encode::encode(m, buf),
            ViewerMessage::Scene(m) => Encode::encode(m, buf),
            ViewerMessage::Log(m) => Encode::encode(m, buf),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_viewer_topic_has_a_foxglove_protobuf_schema() {
        for t in ViewerTopic::ALL {
            let (name, data) = t.schema();
            assert!(name.starts_with("foxglove."), "{name}");
            assert!(data.len() > 100, "{name}: {} bytes", data.len());
            assert_eq!(ViewerTopic::from_name(t.name()), Some(t));
            assert!(crate::schema::Topic::from_name(t.name()).is_none());
        }
    }
}
