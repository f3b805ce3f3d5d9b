//! [`Session`]: a whole recording decoded channel by channel.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use leg_estimator::RigConfig;

use crate::error::RecorderError;
use crate::info::{META_RECORDER, META_RIG};
use crate::record::Record;
use crate::scan::{Scan, ScannedAttachment};
use crate::schema::{Topic, pb};

/// Per-channel facts of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSummary {
    /// Topic name.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Message encoding.
    pub encoding: String,
    /// Number of messages.
    pub count: usize,
    /// Log time of the first message, ns.
    pub first_ns: Option<u64>,
    /// Log time of the last message, ns.
    pub last_ns: Option<u64>,
}

/// A decoded recording.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Session {
    /// The file it was read from.
    pub path: PathBuf,
    /// Metadata records (name → key/value map; the first record of each name).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Attachments.
    pub attachments: Vec<ScannedAttachment>,
    /// Channels in id order.
    pub channels: Vec<ChannelSummary>,
    /// Drive feedback in file order.
    pub drive: Vec<pb::DriveFeedback>,
    /// Sensor-board samples.
    pub sensors: Vec<pb::SensorSample>,
    /// Torque commands.
    pub torque: Vec<pb::TorqueCommand>,
    /// Loop timing.
    pub timing: Vec<pb::LoopTiming>,
    /// Experiment events.
    pub events: Vec<pb::ExperimentEvent>,
    /// Faults.
    pub faults: Vec<pb::Fault>,
    /// Live estimates.
    pub estimates: Vec<pb::LiveEstimate>,
    /// Recorder statistics.
    pub stats: Vec<pb::RecorderStats>,
    /// Messages on channels this version does not know (topic → count).
    pub unknown_topics: BTreeMap<String, usize>,
}

impl Session {
    /// Read and decode a finished recording. A damaged (crashed, truncated) file is an error that
    /// points to `leg recover`.
    pub fn load(path: &Path) -> Result<Session, RecorderError> {
        crate::memory::ensure_fits_in_memory(path, crate::memory::MCAP_MEMORY_PER_BYTE)?;
        let bytes = std::fs::read(path).map_err(|e| RecorderError::io(path, e))?;
        let scan = Scan::of(&bytes);
        if let Some(reason) = &scan.damage {
            return Err(RecorderError::Damaged {
                path: path.to_path_buf(),
                offset_bytes: scan.intact_bytes,
                file_bytes: scan.file_bytes,
                reason: reason.clone(),
            });
        }
        Session::from_scan(path, scan)
    }

    /// Decode the messages of a scan.
    pub fn from_scan(path: &Path, scan: Scan) -> Result<Session, RecorderError> {
        let mut s = Session {
            path: path.to_path_buf(),
            ..Session::default()
        };
        for (name, m) in &scan.metadata {
            s.metadata.entry(name.clone()).or_insert_with(|| m.clone());
        }
        let mut per_channel: BTreeMap<u16, (usize, Option<u64>, Option<u64>)> = BTreeMap::new();
        for m in &scan.messages {
            let e = per_channel.entry(m.channel_id).or_insert((0, None, None));
            e.0 += 1;
            e.1 = Some(e.1.map_or(m.log_time, |v: u64| v.min(m.log_time)));
            e.2 = Some(e.2.map_or(m.log_time, |v: u64| v.max(m.log_time)));
        }
        for (id, c) in &scan.channels {
            let (count, first_ns, last_ns) =
                per_channel.get(id).copied().unwrap_or((0, None, None));
            s.channels.push(ChannelSummary {
                topic: c.topic.clone(),
                schema: scan
                    .schemas
                    .get(&c.schema_id)
                    .map(|x| x.name.clone())
                    .unwrap_or_default(),
                encoding: c.message_encoding.clone(),
                count,
                first_ns,
                last_ns,
            });
        }
        let mut index_on_topic: BTreeMap<u16, usize> = BTreeMap::new();
        for m in &scan.messages {
            let Some(ch) = scan.channels.get(&m.channel_id) else {
                return Err(RecorderError::Invalid {
                    path: path.to_path_buf(),
                    message: format!("message on unknown channel id {}", m.channel_id),
                });
            };
            let idx = index_on_topic.entry(m.channel_id).or_insert(0);
            let Some(topic) = Topic::from_name(&ch.topic) else {
                // The viewer channels are derived from the others: nothing to decode (they are
                // listed in `channels`).
                if crate::viewer::ViewerTopic::from_name(&ch.topic).is_some() {
                    continue;
                }
                *s.unknown_topics.entry(ch.topic.clone()).or_insert(0) += 1;
                continue;
            };
            let rec = Record::decode(topic, &m.data).map_err(|source| RecorderError::Decode {
                path: path.to_path_buf(),
                topic: ch.topic.clone(),
                index: *idx,
                source,
            })?;
            *idx += 1;
            match rec {
                Record::Drive(x) => s.drive.push(x),
                Record::Sensor(x) => s.sensors.push(x),
                Record::Torque(x) => s.torque.push(x),
                Record::Timing(x) => s.timing.push(x),
                Record::Event(x) => s.events.push(x),
                Record::Fault(x) => s.faults.push(x),
                Record::Estimate(x) => s.estimates.push(x),
                Record::Stats(x) => s.stats.push(x),
            }
        }
        s.attachments = scan.attachments;
        Ok(s)
    }

    /// The rig configuration stored in the `rig` metadata record.
    pub fn rig(&self) -> Result<RigConfig, RecorderError> {
        let toml = self
            .metadata
            .get(META_RIG)
            .and_then(|m| m.get("toml"))
            .ok_or_else(|| RecorderError::Invalid {
                path: self.path.clone(),
                message: "no `rig` metadata record with a `toml` key".into(),
            })?;
        RigConfig::from_toml_str(toml, &format!("{} (metadata `rig`)", self.path.display()))
            .map_err(|e| RecorderError::Invalid {
                path: self.path.clone(),
                message: e.to_string(),
            })
    }

    /// The first experiment event of this kind (`start`, `stop`, `cpu_latency`, …), if any.
    pub fn event(&self, kind: &str) -> Option<&pb::ExperimentEvent> {
        self.events.iter().find(|e| e.kind == kind)
    }

    /// Messages the recorder reported as dropped: from the `recorder` metadata of a clean finish,
    /// otherwise the last `/recorder/stats` message; `None` if neither exists.
    pub fn recorder_dropped(&self) -> Option<u64> {
        self.metadata
            .get(META_RECORDER)
            .and_then(|m| m.get("messages_dropped"))
            .and_then(|v| v.parse().ok())
            .or_else(|| self.stats.last().map(|s| s.messages_dropped))
    }
}
