//! Ending a recording whose writing failed: [`SessionWriter::salvage`].
//!
//! After a failed write the `mcap` writer's state (an open chunk, partly on disk) cannot be
//! trusted, and the crate can only write a file from its start. What is certain is where the file
//! last ended with a whole record: the end of the last successful flush. The salvage cuts the file
//! back to that point and appends, as plain MCAP records outside chunks, the messages that came
//! after the failure (the fault, the stop event), a `recorder` metadata record that says the
//! recording is cut short, the data-end record and a footer without a summary section — a valid
//! MCAP file that every reader can read linearly. These few record layouts (MCAP specification,
//! "Records") are encoded here by hand because no library continues an existing file.

use std::collections::BTreeMap;
use std::io::{Seek, SeekFrom, Write};
use std::path::PathBuf;

use mcap::records::op;

use super::SessionWriter;
use crate::error::RecorderError;
use crate::info::META_RECORDER;
use crate::output::persist;
use crate::record::Record;
use crate::schema::Topic;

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

impl SessionWriter {
    /// End a recording whose writing failed with `failure`: cut the temporary file back to its
    /// last successful flush, append `tail` (the records that came after the failure, in order),
    /// a `recorder` metadata record with `clean_finish = false`, the failure and the messages lost
    /// (`discarded` of them after the failure, besides those after the last flush), and the closing
    /// records; sync it and give it its final name (never replacing a file, as
    /// [`finish`](Self::finish)).
    ///
    /// The appended bytes go through the same [`WriteErrorSwitch`](super::WriteErrorSwitch) as
    /// every other write. When they cannot be written (the disk is still full, the device still
    /// fails) the file is cut back to the last flush again and stays at its temporary name, whole
    /// records only, for `leg recover`; the error is returned.
    pub fn salvage(
        self,
        tail: &[Record],
        discarded: u64,
        dropped: u64,
        failure: &str,
    ) -> Result<Salvage, RecorderError> {
        let written_before = self.messages_written();
        let SessionWriter {
            path,
            tmp,
            overwrite,
            mcap,
            channel_ids,
            mut sequence,
            flushed: (flushed_end, flushed_per_topic),
            ..
        } = self;
        // The file without the `mcap` writer: neither its finish (which its drop would attempt)
        // nor the bytes still in its buffer reach the file.
        let (mut file, _unwritten) = mcap.into_inner().into_parts();
        let io = |e| RecorderError::io(&tmp, e);
        file.file.set_len(flushed_end).map_err(io)?;
        let mut buf = Vec::new();
        let mut bytes = Vec::new();
        let mut per_topic = flushed_per_topic;
        for record in tail {
            let t = record.topic().index();
            buf.clear();
            record.encode_into(&mut buf);
            let mut body = Vec::with_capacity(22 + buf.len());
            body.extend_from_slice(&channel_ids[t].to_le_bytes());
            body.extend_from_slice(&sequence[t].to_le_bytes());
            body.extend_from_slice(&record.host_time_ns().to_le_bytes());
            body.extend_from_slice(&record.device_time_ns().to_le_bytes());
            body.extend_from_slice(&buf);
            put_record(&mut bytes, op::MESSAGE, &body);
            sequence[t] = sequence[t].wrapping_add(1);
            per_topic[t] += 1;
        }
        let flushed: u64 = flushed_per_topic.iter().sum();
        let messages: u64 = per_topic.iter().sum();
        let lost = written_before.saturating_sub(flushed) + discarded;
        let mut meta = BTreeMap::new();
        meta.insert("messages_written".into(), messages.to_string());
        meta.insert("messages_dropped".into(), dropped.to_string());
        meta.insert("clean_finish".into(), "false".into());
        meta.insert("write_failure".into(), failure.to_string());
        meta.insert("messages_lost_in_failure".into(), lost.to_string());
        for t in Topic::ALL {
            meta.insert(
                format!("count:{}", t.name()),
                per_topic[t.index()].to_string(),
            );
        }
        let mut body = Vec::new();
        put_string(&mut body, META_RECORDER);
        put_string_map(&mut body, &meta);
        put_record(&mut bytes, op::METADATA, &body);
        // Data end without a CRC (0: not computed), a footer without a summary section.
        put_record(&mut bytes, op::DATA_END, &0u32.to_le_bytes());
        put_record(&mut bytes, op::FOOTER, &[0; 20]);
        bytes.extend_from_slice(MAGIC);

        let written = file
            .seek(SeekFrom::Start(flushed_end))
            .and_then(|_| file.write_all(&bytes))
            .and_then(|()| file.flush())
            .and_then(|()| file.file.sync_all());
        if let Err(e) = written {
            // Back to whole records only: what `leg recover` then restores.
            let _ = file.file.set_len(flushed_end);
            return Err(io(e));
        }
        drop(file);
        persist(&tmp, &path, overwrite)?;
        Ok(Salvage {
            path,
            messages,
            appended: tail.len() as u64,
            lost,
        })
    }
}
