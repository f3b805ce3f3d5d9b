//! The records that end a salvaged recording ([`SessionWriter::salvage`](super::SessionWriter::salvage)).
//!
//! After a failed write the `mcap` writer's state (an open chunk, partly on disk) cannot be
//! trusted, and the crate can only write a file from its start. What is certain is where the file
//! last ended with a whole record: the end of the last successful flush. The salvage cuts the file
//! back to that point and appends what [`Tail`] encodes: plain MCAP records outside chunks for the
//! messages that came after the failure (the fault, the stop event), a metadata record, the
//! data-end record and a footer without a summary section — a valid MCAP file that every reader can
//! read linearly. These few record layouts (MCAP specification, "Records") are encoded here by hand
//! because no library continues an existing file.

use std::collections::BTreeMap;
use std::path::PathBuf;

use mcap::records::op;

/// The MCAP magic that closes a file.
const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// What a salvage saved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Salvage {
    /// The recording, under its final name.
    pub path: PathBuf,
    /// Messages in it: those flushed before the failure and those appended after it.
    pub messages: u64,
    /// Of those, the messages appended after the failure.
    pub appended: u64,
    /// Messages lost with the failure: written after the last flush, or discarded after the
    /// failure (all but events and faults).
    pub lost: u64,
}

fn put_record(out: &mut Vec<u8>, opcode: u8, body: &[u8]) {
    out.push(opcode);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

fn put_string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

fn put_string_map(out: &mut Vec<u8>, map: &BTreeMap<String, String>) {
    let mut entries = Vec::new();
    for (k, v) in map {
        put_string(&mut entries, k);
        put_string(&mut entries, v);
    }
    out.extend_from_slice(&(entries.len() as u32).to_le_bytes());
    out.extend_from_slice(&entries);
}

/// The bytes appended to a salvaged recording, built message by message.
#[derive(Debug, Default)]
pub(crate) struct Tail {
    bytes: Vec<u8>,
}

impl Tail {
    /// A message record (outside any chunk).
    pub(crate) fn message(&mut self, header: &mcap::records::MessageHeader, data: &[u8]) {
        let mut body = Vec::with_capacity(22 + data.len());
        body.extend_from_slice(&header.channel_id.to_le_bytes());
        body.extend_from_slice(&header.sequence.to_le_bytes());
        body.extend_from_slice(&header.log_time.to_le_bytes());
        body.extend_from_slice(&header.publish_time.to_le_bytes());
        body.extend_from_slice(data);
        put_record(&mut self.bytes, op::MESSAGE, &body);
    }

    /// The metadata record `name`, then the data-end record (no CRC: 0), a footer without a
    /// summary section and the closing magic: the bytes to append.
    pub(crate) fn close(mut self, name: &str, metadata: &BTreeMap<String, String>) -> Vec<u8> {
        let mut body = Vec::new();
        put_string(&mut body, name);
        put_string_map(&mut body, metadata);
        put_record(&mut self.bytes, op::METADATA, &body);
        put_record(&mut self.bytes, op::DATA_END, &0u32.to_le_bytes());
        put_record(&mut self.bytes, op::FOOTER, &[0; 20]);
        self.bytes.extend_from_slice(MAGIC);
        self.bytes
    }
}
