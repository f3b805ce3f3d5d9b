//! `leg recover`: rewrite a truncated recording (crashed writer, `NAME.mcap.tmp`) into a valid file.
//!
//! The input is scanned record by record until the end or the first damage (see [`crate::scan`]);
//! every schema, channel, message, metadata record and attachment read before that point is written
//! to a new file with a summary section, plus a `recovery` metadata record saying what happened.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::error::RecorderError;
use crate::info::META_RECOVERY;
use crate::output::{check_new_output, create_exclusive, persist};
use crate::scan::Scan;

/// The temporary name `leg recover` writes `output` under: `output` + `.recover.tmp`.
pub fn recover_temp_path(output: &Path) -> PathBuf {
    let mut s = output.as_os_str().to_os_string();
    s.push(".recover.tmp");
    PathBuf::from(s)
}

/// What a recovery did.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryReport {
    /// Output file.
    pub output: PathBuf,
    /// Messages restored.
    pub messages: usize,
    /// Channels restored.
    pub channels: usize,
    /// Metadata records restored.
    pub metadata: usize,
    /// Attachments restored.
    pub attachments: usize,
    /// Why the scan stopped, or None if the input was complete.
    pub damage: Option<String>,
    /// Log time of the last restored message, ns.
    pub last_log_time_ns: Option<u64>,
}

/// Recover `input` into `output`, refusing an existing `output` (before reading `input`) unless
/// `overwrite`. The new file is written as `output.recover.tmp` (exclusively; not `output.tmp`,
/// which is typically the input) and renamed without replacing a file that appeared meanwhile.
pub fn recover(
    input: &Path,
    output: &Path,
    overwrite: bool,
) -> Result<RecoveryReport, RecorderError> {
    check_new_output(output, overwrite)?;
    let bytes = std::fs::read(input).map_err(|e| RecorderError::io(input, e))?;
    let scan = Scan::of(&bytes);
    if scan.channels.is_empty() && scan.messages.is_empty() {
        return Err(RecorderError::Invalid {
            path: input.to_path_buf(),
            message: format!(
                "nothing recoverable: {}",
                scan.damage.as_deref().unwrap_or("no channels")
            ),
        });
    }
    let tmp = recover_temp_path(output);
    let mcap_err = |e| RecorderError::mcap(&tmp, e);
    let file = create_exclusive(output, &tmp)?;
    let mut w = mcap::WriteOptions::new()
        .profile("")
        .library(concat!(
            "leg-recorder ",
            env!("CARGO_PKG_VERSION"),
            " (recover)"
        ))
        .compression(Some(mcap::Compression::Zstd))
        .create(BufWriter::new(file))
        .map_err(mcap_err)?;
    let mut schema_ids = BTreeMap::new();
    for (id, s) in &scan.schemas {
        let new = w
            .add_schema(&s.name, &s.encoding, &s.data)
            .map_err(mcap_err)?;
        schema_ids.insert(*id, new);
    }
    let mut channel_ids = BTreeMap::new();
    for (id, c) in &scan.channels {
        let schema = schema_ids.get(&c.schema_id).copied().unwrap_or(0);
        let new = w
            .add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)
            .map_err(mcap_err)?;
        channel_ids.insert(*id, new);
    }
    for (name, metadata) in &scan.metadata {
        w.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata: metadata.clone(),
        })
        .map_err(mcap_err)?;
    }
    for a in &scan.attachments {
        w.attach(&mcap::Attachment {
            log_time: a.log_time,
            create_time: a.create_time,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            data: Cow::Borrowed(&a.data),
        })
        .map_err(mcap_err)?;
    }
    let mut restored = 0usize;
    let mut last = None;
    for m in &scan.messages {
        let Some(&channel_id) = channel_ids.get(&m.channel_id) else {
            continue;
        };
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &m.data,
        )
        .map_err(mcap_err)?;
        restored += 1;
        last = Some(last.map_or(m.log_time, |l: u64| l.max(m.log_time)));
    }
    let mut meta = BTreeMap::new();
    meta.insert("recovered_from".into(), input.display().to_string());
    meta.insert("input_bytes".into(), bytes.len().to_string());
    meta.insert("messages_recovered".into(), restored.to_string());
    meta.insert(
        "damage".into(),
        scan.damage.clone().unwrap_or_else(|| "none".into()),
    );
    w.write_metadata(&mcap::records::Metadata {
        name: META_RECOVERY.into(),
        metadata: meta,
    })
    .map_err(mcap_err)?;
    w.finish().map_err(mcap_err)?;
    let file = w
        .into_inner()
        .into_inner()
        .map_err(|e| RecorderError::io(&tmp, e.into_error()))?;
    file.sync_all().map_err(|e| RecorderError::io(&tmp, e))?;
    drop(file);
    persist(&tmp, output, overwrite)?;
    Ok(RecoveryReport {
        output: output.to_path_buf(),
        messages: restored,
        channels: channel_ids.len(),
        metadata: scan.metadata.len(),
        attachments: scan.attachments.len(),
        damage: scan.damage,
        last_log_time_ns: last,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Session;
    use crate::info::SessionInfo;
    use crate::record::Record;
    use crate::schema::pb;
    use crate::writer::{SessionWriter, WriterOptions};

    #[test]
    fn truncated_file_recovers_every_flushed_message() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut info = SessionInfo::new("test");
        info.experiment.insert("name".into(), "truncation".into());
        let mut w = SessionWriter::create(&path, &info, &WriterOptions::default()).unwrap();
        for i in 0..3000u64 {
            w.write(&Record::Sensor(pb::SensorSample {
                seq: i,
                host_time_ns: i * 1000,
                q1_hall_rad: i as f64,
                ..Default::default()
            }))
            .unwrap();
            if i == 1999 {
                w.flush().unwrap();
            }
        }
        let tmp = crate::output::temp_path(&path);
        let first_part = std::fs::metadata(&tmp).unwrap().len() as usize;
        w.flush().unwrap();
        let full = std::fs::read(&tmp).unwrap();
        // Not finished: the temporary file lacks the summary and end magic. Cut it mid-way through
        // the second chunk (its header is ~60 bytes; its data follows) as well.
        let cut = first_part + 100;
        assert!(cut < full.len());
        let damaged = dir.path().join("damaged.mcap.tmp");
        std::fs::write(&damaged, &full[..cut]).unwrap();
        drop(w);
        assert!(Session::load(&damaged).is_err());
        let out = dir.path().join("fixed.mcap");
        let rep = recover(&damaged, &out, false).unwrap();
        assert!(rep.damage.is_some());
        assert_eq!(rep.messages, 2000);
        let s = Session::load(&out).unwrap();
        assert_eq!(s.sensors.len(), 2000);
        assert!(s.sensors.iter().enumerate().all(|(i, m)| m.seq == i as u64));
        assert_eq!(s.metadata["experiment"]["name"], "truncation");
        assert!(s.metadata.contains_key("recovery"));
    }
}
