//! The lengths inside an MCAP record, checked before the record is parsed.
//!
//! The `mcap` crate parses a record's strings with binrw, which reserves a string's declared length
//! (a `u32`, up to 4 GiB) before it reads the bytes. A damaged or hostile length therefore costs an
//! allocation of that size before the parse fails. [`lengths_fit`] walks the record's layout (MCAP
//! specification, "Records") and checks every length-prefixed field against the bytes the record
//! really holds, so that only records whose parse is bounded by their own size reach the parser.

use mcap::records::op;

/// A forward-only view of a record body.
struct Fields<'a> {
    rest: &'a [u8],
}

impl<'a> Fields<'a> {
    /// Skip `n` fixed-size bytes.
    fn skip(&mut self, n: usize) -> Option<()> {
        self.rest = self.rest.get(n..)?;
        Some(())
    }

    fn u32(&mut self) -> Option<u32> {
        let (head, rest) = self.rest.split_first_chunk::<4>()?;
        self.rest = rest;
        Some(u32::from_le_bytes(*head))
    }

    fn u64(&mut self) -> Option<u64> {
        let (head, rest) = self.rest.split_first_chunk::<8>()?;
        self.rest = rest;
        Some(u64::from_le_bytes(*head))
    }

    /// A `u32`-prefixed string whose bytes lie inside the record.
    fn string(&mut self) -> Option<()> {
        let len = usize::try_from(self.u32()?).ok()?;
        self.skip(len)
    }

    /// A `u32`-prefixed map of `u32`-prefixed strings: the map and each string inside the record.
    fn string_map(&mut self) -> Option<()> {
        let len = usize::try_from(self.u32()?).ok()?;
        let map = self.rest.get(..len)?;
        let mut entries = Fields { rest: map };
        while !entries.rest.is_empty() {
            entries.string()?;
            entries.string()?;
        }
        self.skip(len)
    }

    /// A `u32`-prefixed run of fixed-size entries (an int map or an array of pairs).
    fn fixed_map(&mut self) -> Option<()> {
        let len = usize::try_from(self.u32()?).ok()?;
        self.skip(len)
    }
}

/// Whether every length-prefixed field of the record with opcode `op` lies inside `body`.
///
/// Records without length-prefixed fields, and opcodes this reader does not know, pass: their
/// parse reads fixed-size fields only, and fails cleanly when the body is short.
pub(crate) fn lengths_fit(opcode: u8, body: &[u8]) -> bool {
    let mut f = Fields { rest: body };
    let checked = match opcode {
        op::HEADER => f.string().and_then(|()| f.string()),
        op::SCHEMA => f
            .skip(2)
            .and_then(|()| f.string())
            .and_then(|()| f.string()),
        op::CHANNEL => f
            .skip(4)
            .and_then(|()| f.string())
            .and_then(|()| f.string())
            .and_then(|()| f.string_map()),
        op::CHUNK => f.skip(28).and_then(|()| f.string()),
        op::MESSAGE_INDEX => f.skip(2).and_then(|()| f.fixed_map()),
        op::CHUNK_INDEX => f
            .skip(32)
            .and_then(|()| f.fixed_map())
            .and_then(|()| f.skip(8))
            .and_then(|()| f.string()),
        op::ATTACHMENT => f
            .skip(16)
            .and_then(|()| f.string())
            .and_then(|()| f.string())
            .and_then(|()| {
                // The data, then a CRC: the parser slices both without a check of its own.
                let data = usize::try_from(f.u64()?).ok()?;
                f.skip(data.checked_add(4)?)
            }),
        op::ATTACHMENT_INDEX => f
            .skip(40)
            .and_then(|()| f.string())
            .and_then(|()| f.string()),
        op::STATISTICS => f.skip(42).and_then(|()| f.fixed_map()),
        op::METADATA => f.string().and_then(|()| f.string_map()),
        op::METADATA_INDEX => f.skip(16).and_then(|()| f.string()),
        _ => Some(()),
    };
    checked.is_some()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    fn channel(topic_len: u32) -> Vec<u8> {
        let mut b = vec![1, 0, 2, 0];
        b.extend_from_slice(&topic_len.to_le_bytes());
        b.extend_from_slice(b"/topic");
        b.extend(string("protobuf"));
        let mut map = string("k");
        map.extend(string("v"));
        b.extend_from_slice(&(map.len() as u32).to_le_bytes());
        b.extend(map);
        b
    }

    #[test]
    fn a_whole_record_passes_and_every_overlong_length_is_caught() {
        assert!(lengths_fit(op::CHANNEL, &channel(6)));
        for bad in [7, 1000, u32::MAX] {
            assert!(
                !lengths_fit(op::CHANNEL, &channel(bad)),
                "topic length {bad}"
            );
        }
        // A string inside the metadata map that runs past the map.
        let mut b = channel(6);
        let at = b.len() - 5; // the value's length field
        b[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(!lengths_fit(op::CHANNEL, &b));
        // Cut anywhere: never passes, never panics.
        let whole = channel(6);
        for cut in 0..whole.len() {
            assert!(!lengths_fit(op::CHANNEL, &whole[..cut]), "cut at {cut}");
        }
    }

    #[test]
    fn an_attachment_needs_room_for_its_data_and_crc() {
        let mut b = vec![0u8; 16];
        b.extend(string("rig.toml"));
        b.extend(string("text/plain"));
        b.extend_from_slice(&3u64.to_le_bytes());
        b.extend_from_slice(b"abc");
        assert!(!lengths_fit(op::ATTACHMENT, &b), "no CRC");
        b.extend_from_slice(&[0; 4]);
        assert!(lengths_fit(op::ATTACHMENT, &b));
        let at = b.len() - 15;
        b[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(!lengths_fit(op::ATTACHMENT, &b));
    }

    #[test]
    fn records_without_strings_pass() {
        assert!(lengths_fit(op::MESSAGE, &[0; 22]));
        assert!(lengths_fit(op::DATA_END, &[0; 4]));
        assert!(lengths_fit(0x80, &[]));
    }
}
