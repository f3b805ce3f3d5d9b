//! A linear scan of an MCAP file that collects schemas, channels, messages, metadata and attachments
//! and stops at the first damage (truncation, a half-written chunk), reporting where.

mod fields;
mod records;

use std::collections::BTreeMap;

use mcap::records::Record as McapRecord;

pub use records::RECORD_LIMIT;
use records::Records;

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
    /// Bytes of the file that hold whole top-level records (from the start, magic included): where a
    /// truncated or damaged file stops being readable. Equal to the file's length for a complete file.
    pub intact_bytes: u64,
    /// The file's length.
    pub file_bytes: u64,
}

/// Length of the leading magic of an MCAP file.
const MAGIC_LEN: usize = 8;
/// Opcode of the footer record, after which only the closing magic follows.
const OP_FOOTER: u8 = 0x02;

/// Bytes of `bytes` from the start that hold whole, readable top-level MCAP records (opcode,
/// little-endian u64 length, body; a chunk's records decompressed and parsed too): the offset of the
/// first record that is cut off or cannot be read, or the file's length when every record is whole.
/// The closing magic counts once the footer is whole.
pub fn intact_prefix(bytes: &[u8]) -> u64 {
    if bytes.len() < MAGIC_LEN {
        return 0;
    }
    let mut at = MAGIC_LEN;
    while let Some(head) = bytes.get(at..at + 9) {
        let op = head[0];
        let mut len = [0u8; 8];
        len.copy_from_slice(&head[1..9]);
        let end = u64::try_from(at + 9)
            .ok()
            .and_then(|start| start.checked_add(u64::from_le_bytes(len)))
            .and_then(|e| usize::try_from(e).ok())
            .filter(|&e| e <= bytes.len());
        let Some(end) = end else { break };
        if !readable(&bytes[at..end]) {
            break;
        }
        at = end;
        if op == OP_FOOTER {
            at = (at + MAGIC_LEN).min(bytes.len());
            break;
        }
    }
    at as u64
}

/// Whether one top-level record (opcode, length, body) parses, its lengths within its bytes and
/// within [`RECORD_LIMIT`] (and, for a chunk, every record inside it).
fn readable(record: &[u8]) -> bool {
    Records::of_record(record).all(|r| r.is_ok())
}

impl Scan {
    /// Scan `bytes` (a whole MCAP file, possibly truncated) until the end or the first damage.
    pub fn of(bytes: &[u8]) -> Scan {
        let mut scan = Scan {
            intact_bytes: intact_prefix(bytes),
            file_bytes: bytes.len() as u64,
            ..Scan::default()
        };
        for rec in Records::of_file(bytes) {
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
                    scan.damage = Some(e);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::RecorderError;
    use crate::info::SessionInfo;
    use crate::reader::Session;
    use crate::record::Record;
    use crate::schema::pb;
    use crate::writer::{SessionWriter, WriterOptions, temp_path};

    fn sample(i: u64) -> Record {
        Record::Sensor(pb::SensorSample {
            seq: i,
            host_time_ns: i * 1000,
            q1_hall_rad: i as f64,
            ..Default::default()
        })
    }

    #[test]
    fn the_damage_is_reported_where_whole_records_end() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut w =
            SessionWriter::create(&path, &SessionInfo::new("test"), &WriterOptions::default())
                .unwrap();
        for i in 0..2000 {
            w.write(&sample(i)).unwrap();
        }
        w.flush().unwrap();
        let tmp = temp_path(&path);
        let first_part = std::fs::metadata(&tmp).unwrap().len();
        for i in 2000..4000 {
            w.write(&sample(i)).unwrap();
        }
        w.flush().unwrap();
        let unfinished = std::fs::read(&tmp).unwrap();
        w.finish(0).unwrap();
        let full = std::fs::read(&path).unwrap();

        // A complete file is intact to its last byte.
        let scan = Scan::of(&full);
        assert!(scan.damage.is_none());
        assert_eq!(scan.intact_bytes, full.len() as u64);

        // Cut inside the second chunk: whole records end where the first flush ended, wherever the
        // cut falls inside that chunk.
        for extra in [1usize, 100, 2000] {
            let cut = first_part as usize + extra;
            assert!(cut < unfinished.len());
            let damaged = dir.path().join(format!("cut{extra}.mcap"));
            std::fs::write(&damaged, &unfinished[..cut]).unwrap();
            match Session::load(&damaged) {
                Err(RecorderError::Damaged {
                    offset_bytes,
                    file_bytes,
                    ..
                }) => {
                    assert_eq!(offset_bytes, first_part, "cut at {cut}");
                    assert_eq!(file_bytes, cut as u64);
                }
                other => panic!("cut at {cut}: {other:?}"),
            }
        }
        // The message says where and what to run.
        let damaged = dir.path().join("cut1.mcap");
        let e = Session::load(&damaged).unwrap_err().to_string();
        assert!(e.contains(&format!("byte {first_part} of")), "{e}");
        assert!(e.contains("leg recover"), "{e}");
        // The unfinished file itself (both chunks flushed, no summary) ends with whole records.
        assert_eq!(Scan::of(&unfinished).intact_bytes, unfinished.len() as u64);
    }
}
