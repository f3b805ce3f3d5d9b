//! The records of an MCAP byte stream in file order, chunks opened, every record checked by
//! [`lengths_fit`](super::fields::lengths_fit) before it is parsed.
//!
//! This is `mcap::read::ChunkFlattener` with two differences that bound what a damaged file can
//! cost: every record's lengths are checked against its bytes before the `mcap` parser sees it,
//! and no record (a message, a schema, an attachment, a record inside a chunk) may declare more
//! than [`RECORD_LIMIT`] bytes. The byte-level state machine is the `mcap` crate's own sans-IO
//! [`LinearReader`]; only the loop that feeds it is here.

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::fields::lengths_fit;

/// The largest record this reader accepts, in bytes: 64 MiB. The project's recordings hold records
/// of a few kilobytes (chunks of 1 MiB, attachments of a few kilobytes); a length beyond this is
/// read as damage rather than allocated.
pub const RECORD_LIMIT: usize = 64 << 20;

/// Records of an MCAP stream, parsed and owned.
pub(crate) struct Records<'a> {
    reader: LinearReader,
    input: &'a [u8],
    done: bool,
}

impl<'a> Records<'a> {
    /// The records of a whole file (`bytes` starts with the magic); a missing closing magic is
    /// not damage.
    pub(crate) fn of_file(bytes: &'a [u8]) -> Self {
        Self::with(bytes, false)
    }

    /// The records inside one top-level chunk record, `bytes` being that record (opcode, length
    /// and body).
    pub(crate) fn of_record(bytes: &'a [u8]) -> Self {
        Self::with(bytes, true)
    }

    fn with(input: &'a [u8], skip_start_magic: bool) -> Self {
        let options = LinearReaderOptions::default()
            .with_skip_start_magic(skip_start_magic)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LIMIT);
        Self {
            reader: LinearReader::new_with_options(options),
            input,
            done: false,
        }
    }
}

impl Iterator for Records<'_> {
    type Item = Result<Record<'static>, String>;

    fn next(&mut self) -> Option<Self::Item> {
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
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    let parsed = if lengths_fit(opcode, data) {
                        mcap::parse_record(opcode, data)
                            .map(Record::into_owned)
                            .map_err(|e| e.to_string())
                    } else {
                        Err(format!(
                            "a record (opcode {opcode:#04x}, {} bytes) declares a field longer than itself",
                            data.len()
                        ))
                    };
                    self.done = parsed.is_err();
                    return Some(parsed);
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
