//! The records of an MCAP byte stream in file order, chunks opened, every record checked by
//! [`lengths_fit`](super::fields::lengths_fit) before it is parsed.
//!
//! This does the job of `mcap::read::ChunkFlattener` with three differences that bound what a
//! damaged file can cost: every record's lengths are checked against its bytes before the `mcap`
//! parser sees it; no record (a message, a schema, an attachment, a chunk, a record inside a chunk)
//! may declare more than [`RECORD_LIMIT`] bytes; and the records of an uncompressed chunk are
//! walked here, each checked to lie inside the chunk (the `mcap` 0.26 reader subtracts a record's
//! declared length from the chunk's remaining bytes unchecked, which overflows on a damaged chunk:
//! found by the `mcap_reader` fuzz target). The byte-level state machine for the file and for
//! compressed chunks is the `mcap` crate's own sans-IO [`LinearReader`]; only the loops that feed it
//! are here.

use std::collections::VecDeque;

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::fields::lengths_fit;

/// The largest record this reader accepts, in bytes: 64 MiB. The project's recordings hold records
/// of a few kilobytes (chunks of 1 MiB, attachments of a few kilobytes); a length beyond this is
/// read as damage rather than allocated.
pub const RECORD_LIMIT: usize = 64 << 20;

type Item = Result<Record<'static>, String>;

/// Records of an MCAP stream, parsed and owned.
pub(crate) struct Records<'a> {
    reader: LinearReader,
    input: &'a [u8],
    /// Records of the chunk being read, and the damage that ended it, if any.
    pending: VecDeque<Item>,
    done: bool,
}

impl<'a> Records<'a> {
    /// The records of a whole file (`bytes` starts with the magic); a missing closing magic is
    /// not damage.
    pub(crate) fn of_file(bytes: &'a [u8]) -> Self {
        Self::with(bytes, false)
    }

    /// The records in one top-level record, `bytes` being that record (opcode, length and body):
    /// itself, or for a chunk the records inside it.
    pub(crate) fn of_record(bytes: &'a [u8]) -> Self {
        Self::with(bytes, true)
    }

    fn with(input: &'a [u8], skip_start_magic: bool) -> Self {
        Self {
            reader: LinearReader::new_with_options(
                options(skip_start_magic).with_emit_chunks(true),
            ),
            input,
            pending: VecDeque::new(),
            done: false,
        }
    }
}

fn options(skip_start_magic: bool) -> LinearReaderOptions {
    LinearReaderOptions::default()
        .with_skip_start_magic(skip_start_magic)
        .with_skip_end_magic(true)
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(RECORD_LIMIT)
}

/// One record's body, checked and parsed.
fn parse(opcode: u8, body: &[u8]) -> Item {
    if !lengths_fit(opcode, body) {
        return Err(format!(
            "a record (opcode {opcode:#04x}, {} bytes) declares a field longer than itself",
            body.len()
        ));
    }
    mcap::parse_record(opcode, body)
        .map(Record::into_owned)
        .map_err(|e| e.to_string())
}

/// The records inside the chunk record with body `body`, into `out`, ending with the damage if
/// there is any.
fn open_chunk(body: &[u8], out: &mut VecDeque<Item>) {
    let (header, data) = match parse(op::CHUNK, body) {
        Ok(Record::Chunk { header, data }) => (header, data),
        Ok(_) => return out.push_back(Err("a chunk record that is not a chunk".into())),
        Err(e) => return out.push_back(Err(e)),
    };
    if header.compression.is_empty() {
        return walk_uncompressed(&header, &data, out);
    }
    // Compressed: the `mcap` reader decompresses, on this one chunk record.
    let mut record = Vec::with_capacity(9 + body.len());
    record.push(op::CHUNK);
    record.extend_from_slice(&(body.len() as u64).to_le_bytes());
    record.extend_from_slice(body);
    let mut reader = LinearReader::new_with_options(options(true));
    let mut input = record.as_slice();
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(input.len());
                reader.insert(n).copy_from_slice(&input[..n]);
                reader.notify_read(n);
                input = &input[n..];
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                let item = parse(opcode, data);
                let failed = item.is_err();
                out.push_back(item);
                if failed {
                    return;
                }
            }
            Err(e) => return out.push_back(Err(e.to_string())),
        }
    }
}

/// The records of an uncompressed chunk: each header whole, each body inside the chunk, the CRC
/// of the records (when the writer gave one) checked first.
fn walk_uncompressed(header: &mcap::records::ChunkHeader, data: &[u8], out: &mut VecDeque<Item>) {
    if header.uncompressed_crc != 0 {
        let calculated = crc32fast::hash(data);
        if calculated != header.uncompressed_crc {
            return out.push_back(Err(format!(
                "chunk CRC mismatch: saved {:#010x}, calculated {calculated:#010x}",
                header.uncompressed_crc
            )));
        }
    }
    let mut rest = data;
    while !rest.is_empty() {
        let Some((head, after)) = rest.split_first_chunk::<9>() else {
            return out.push_back(Err("a chunk ends inside a record header".into()));
        };
        let opcode = head[0];
        let mut len = [0u8; 8];
        len.copy_from_slice(&head[1..]);
        let len = u64::from_le_bytes(len);
        let body = usize::try_from(len)
            .ok()
            .filter(|&l| l <= RECORD_LIMIT)
            .and_then(|l| after.get(..l));
        let Some(body) = body else {
            return out.push_back(Err(format!(
                "a record in a chunk (opcode {opcode:#04x}) declares {len} bytes; the chunk holds {}",
                after.len()
            )));
        };
        let item = parse(opcode, body);
        let failed = item.is_err();
        out.push_back(item);
        if failed {
            return;
        }
        rest = &after[body.len()..];
    }
}

impl Iterator for Records<'_> {
    type Item = Item;

    fn next(&mut self) -> Option<Item> {
        if let Some(item) = self.pending.pop_front() {
            self.done = item.is_err();
            return Some(item);
        }
        if self.done {
            return None;
        }
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let n = need.min(self.input.len());
                    self.reader.insert(n).copy_from_slice(&self.input[..n]);
                    self.reader.notify_read(n);
                    self.input = &self.input[n..];
                }
                Ok(LinearReadEvent::Record { opcode, data }) if opcode == op::CHUNK => {
                    open_chunk(data, &mut self.pending);
                    if let Some(item) = self.pending.pop_front() {
                        self.done = item.is_err();
                        return Some(item);
                    }
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    let item = parse(opcode, data);
                    self.done = item.is_err();
                    return Some(item);
                }
                Err(e) => {
                    self.done = true;
                    return Some(Err(e.to_string()));
                }
            }
        }
        self.done = true;
        None
    }
}
