//! A linear scan of an MCAP file that collects schemas, channels, messages, metadata and attachments
//! and stops at the first damage (truncation, a half-written chunk), reporting where.

use std::collections::BTreeMap;

use mcap::read::{ChunkFlattener, Options};
use mcap::records::Record as McapRecord;

/// A schema record.
#[derive(Debug, Clone, PartialEq)]
pub struct ScannedSchema {
    /// Schema id.
    pub id: u16,
    /// Schema name.
    pub name: String,
    /// Schema encoding.
    pub encoding: String,
    /// Schema data.
    pub data: Vec<u8>,
}

/// A message record (payload undecoded).
#[derive(Debug, Clone, PartialEq)]
pub struct ScannedMessage {
    /// Channel id.
    pub channel_id: u16,
    /// Sequence number on its channel.
    pub sequence: u32,
    /// Log time (host time), ns.
    pub log_time: u64,
    /// Publish time (device time), ns.
    pub publish_time: u64,
    /// Protobuf payload.
    pub data: Vec<u8>,
}

/// An attachment record.
#[derive(Debug, Clone, PartialEq)]
pub struct ScannedAttachment {
    /// Log time, ns.
    pub log_time: u64,
    /// Creation time, ns.
    pub create_time: u64,
    /// File name.
    pub name: String,
    /// Media type.
    pub media_type: String,
    /// Content.
    pub data: Vec<u8>,
}

/// Everything a scan found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scan {
    /// Schemas by id.
    pub schemas: BTreeMap<u16, ScannedSchema>,
    /// Channels by id.
    pub channels: BTreeMap<u16, mcap::records::Channel>,
    /// Messages in file order.
    pub messages: Vec<ScannedMessage>,
    /// Metadata records in file order (name, map).
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Attachments in file order.
    pub attachments: Vec<ScannedAttachment>,
    /// Whether the data-end record was reached (the writer finished).
    pub reached_data_end: bool,
    /// The error that stopped the scan, if any.
    pub damage: Option<String>,
}

impl Scan {
    /// Scan `bytes` (a whole MCAP file, possibly truncated) until the end or the first damage.
    pub fn of(bytes: &[u8]) -> Scan {
        let mut scan = Scan::default();
        let reader = match ChunkFlattener::new_with_options(bytes, Options::IgnoreEndMagic.into()) {
            Ok(r) => r,
            Err(e) => {
                scan.damage = Some(e.to_string());
                return scan;
            }
        };
        for rec in reader {
            match rec {
                Ok(McapRecord::Schema { header, data }) => {
                    scan.schemas.insert(
                        header.id,
                        ScannedSchema {
                            id: header.id,
                            name: header.name,
                            encoding: header.encoding,
                            data: data.into_owned(),
                        },
                    );
                }
                Ok(McapRecord::Channel(c)) => {
                    scan.channels.insert(c.id, c);
                }
                Ok(McapRecord::Message { header, data }) => scan.messages.push(ScannedMessage {
                    channel_id: header.channel_id,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                }),
                Ok(McapRecord::Metadata(m)) => scan.metadata.push((m.name, m.metadata)),
                Ok(McapRecord::Attachment { header, data, .. }) => {
                    scan.attachments.push(ScannedAttachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data: data.into_owned(),
                    })
                }
                Ok(McapRecord::DataEnd(_)) => {
                    scan.reached_data_end = true;
                    // The summary section repeats schemas and channels; the data section is complete.
                    break;
                }
                Ok(_) => {}
                Err(e) => {
                    scan.damage = Some(e.to_string());
                    break;
                }
            }
        }
        if !scan.reached_data_end && scan.damage.is_none() {
            scan.damage = Some("file ends before the data-end record".into());
        }
        scan
    }

    /// The first metadata record called `name`.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| m)
    }
}
