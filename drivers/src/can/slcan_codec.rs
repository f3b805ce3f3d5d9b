//! Sans-IO codec of the SLCAN (Lawicel ASCII) protocol spoken by CANable/USBtin adapters and by
//! python-can's `slcan` interface.
//!
//! Lines end with CR (`\r`); a lone BEL (`\x07`) is an error reply. Frames are `tIIILDD…` (11-bit),
//! `TIIIIIIIILDD…` (29-bit), `rIIIL` / `RIIIIIIIIL` (remote), optionally followed by a 4-hex-digit
//! millisecond timestamp when the adapter's timestamps are on. Adapters acknowledge commands with a
//! bare CR (or `z` / `Z` after a transmitted frame); some peers send no acknowledgement at all, so the
//! decoder reports acknowledgements as events and never depends on them.

use super::frame::CanFrame;

/// Longest line the decoder accepts before declaring it garbage (an extended frame with 8 bytes and a
/// timestamp is 31 characters).
pub const MAX_LINE: usize = 40;

/// Something the decoder recognised in the byte stream.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SlcanEvent {
    /// A received CAN frame with the adapter's timestamp (ms) if present.
    Frame {
        /// The frame.
        frame: CanFrame,
        /// Adapter timestamp in milliseconds, if the line carried one.
        timestamp_ms: Option<u16>,
    },
    /// A bare CR: the previous command succeeded.
    Ack,
    /// `z` or `Z`: a transmitted frame was accepted by the adapter.
    TransmitAck,
    /// BEL: the adapter refused the previous command.
    Error,
    /// Another command or reply line (e.g. `O`, `S8`, `V1013` from the other end), kept verbatim.
    Other(String),
    /// A line that could not be decoded (garbage, wrong length, bad hex); the decoder resynchronises at
    /// the next CR.
    Invalid(InvalidLine),
}

/// Why a line was rejected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum InvalidLine {
    /// Longer than [`MAX_LINE`].
    TooLong,
    /// A frame line whose hex digits or length do not parse.
    BadFrame(String),
}

/// Incremental SLCAN decoder: feed bytes, collect events. Never panics on any input.
#[derive(Debug, Default, Clone)]
pub struct SlcanDecoder {
    line: Vec<u8>,
    overflow: bool,
}

impl SlcanDecoder {
    /// A decoder with an empty line buffer.
    pub fn new() -> Self {
        Self {
            line: Vec::with_capacity(MAX_LINE),
            overflow: false,
        }
    }

    /// Feed one byte; returns the event it completes, if any.
    pub fn push(&mut self, byte: u8) -> Option<SlcanEvent> {
        match byte {
            b'\r' => {
                let ev = if self.overflow {
                    SlcanEvent::Invalid(InvalidLine::TooLong)
                } else {
                    decode_line(&self.line)
                };
                self.line.clear();
                self.overflow = false;
                Some(ev)
            }
            0x07 => {
                self.line.clear();
                self.overflow = false;
                Some(SlcanEvent::Error)
            }
            b'\n' => None,
            b => {
                if self.line.len() >= MAX_LINE {
                    self.overflow = true;
                } else {
                    self.line.push(b);
                }
                None
            }
        }
    }

    /// Feed a slice; appends the completed events to `out`.
    pub fn push_slice(&mut self, bytes: &[u8], out: &mut Vec<SlcanEvent>) {
        out.extend(bytes.iter().filter_map(|&b| self.push(b)));
    }
}

fn hex_val(b: u8) -> Option<u32> {
    (b as char).to_digit(16)
}

fn hex(s: &[u8]) -> Option<u32> {
    s.iter()
        .try_fold(0u32, |acc, &b| Some((acc << 4) | hex_val(b)?))
}

fn decode_line(line: &[u8]) -> SlcanEvent {
    let Some(&kind) = line.first() else {
        return SlcanEvent::Ack;
    };
    let (id_len, extended, remote) = match kind {
        b't' => (3, false, false),
        b'T' => (8, true, false),
        b'r' => (3, false, true),
        b'R' => (8, true, true),
        b'z' | b'Z' if line.len() == 1 => return SlcanEvent::TransmitAck,
        _ => return SlcanEvent::Other(String::from_utf8_lossy(line).into_owned()),
    };
    match decode_frame(&line[1..], id_len, extended, remote) {
        Some((frame, timestamp_ms)) => SlcanEvent::Frame {
            frame,
            timestamp_ms,
        },
        None => SlcanEvent::Invalid(InvalidLine::BadFrame(
            String::from_utf8_lossy(line).into_owned(),
        )),
    }
}

fn decode_frame(
    body: &[u8],
    id_len: usize,
    extended: bool,
    remote: bool,
) -> Option<(CanFrame, Option<u16>)> {
    let id = hex(body.get(..id_len)?)?;
    let dlc = hex_val(*body.get(id_len)?)?;
    if dlc > 8 {
        return None;
    }
    let rest = body.get(id_len + 1..)?;
    let data_chars = if remote { 0 } else { 2 * dlc as usize };
    let (data_hex, ts_hex) = (rest.get(..data_chars)?, rest.get(data_chars..)?);
    let timestamp_ms = match ts_hex.len() {
        0 => None,
        4 => Some(hex(ts_hex)? as u16),
        _ => return None,
    };
    let frame = if remote {
        CanFrame::remote(id, extended, dlc as u8).ok()?
    } else {
        let mut data = [0u8; 8];
        for (i, pair) in data_hex.chunks_exact(2).enumerate() {
            data[i] = hex(pair)? as u8;
        }
        CanFrame::with_id(id, extended, &data[..dlc as usize]).ok()?
    };
    Some((frame, timestamp_ms))
}

const HEX: &[u8; 16] = b"0123456789ABCDEF";

fn push_hex(out: &mut Vec<u8>, value: u32, digits: usize) {
    for i in (0..digits).rev() {
        out.push(HEX[((value >> (4 * i)) & 0xF) as usize]);
    }
}

/// Append the SLCAN transmit command for `frame` (terminated by CR) to `out`.
pub fn encode_frame(frame: &CanFrame, out: &mut Vec<u8>) {
    let (kind, digits) = match (frame.is_extended(), frame.is_remote()) {
        (false, false) => (b't', 3),
        (true, false) => (b'T', 8),
        (false, true) => (b'r', 3),
        (true, true) => (b'R', 8),
    };
    out.push(kind);
    push_hex(out, frame.id(), digits);
    out.push(b'0' + frame.dlc());
    for &b in frame.data() {
        push_hex(out, u32::from(b), 2);
    }
    out.push(b'\r');
}

/// SLCAN bit-rate command code (`S0`…`S8`) for a CAN bit rate in bit/s, if it is a standard one.
pub fn bitrate_code(bitrate: u32) -> Option<u8> {
    const RATES: [u32; 9] = [
        10_000, 20_000, 50_000, 100_000, 125_000, 250_000, 500_000, 800_000, 1_000_000,
    ];
    RATES.iter().position(|&r| r == bitrate).map(|i| i as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_all(bytes: &[u8]) -> Vec<SlcanEvent> {
        let mut d = SlcanDecoder::new();
        let mut out = Vec::new();
        d.push_slice(bytes, &mut out);
        out
    }

    #[test]
    fn encodes_the_lawicel_forms() {
        let mut out = Vec::new();
        encode_frame(
            &CanFrame::new(0x60A, &[0x40, 0x18, 0x10, 0x01]).unwrap(),
            &mut out,
        );
        encode_frame(
            &CanFrame::with_id(0x1ABCDEF0, true, &[0xFF]).unwrap(),
            &mut out,
        );
        encode_frame(&CanFrame::remote(0x70A, false, 1).unwrap(), &mut out);
        encode_frame(&CanFrame::remote(0x1F, true, 0).unwrap(), &mut out);
        encode_frame(&CanFrame::new(0x080, &[]).unwrap(), &mut out);
        assert_eq!(
            out,
            b"t60A440181001\rT1ABCDEF01FF\rr70A1\rR0000001F0\rt0800\r"
        );
    }

    #[test]
    fn round_trips_frames() {
        let frames = [
            CanFrame::new(0x7FF, &[0, 1, 2, 3, 4, 5, 6, 0xFF]).unwrap(),
            CanFrame::with_id(0x1FFF_FFFF, true, &[]).unwrap(),
            CanFrame::remote(0x123, false, 8).unwrap(),
        ];
        let mut bytes = Vec::new();
        for f in &frames {
            encode_frame(f, &mut bytes);
        }
        let got: Vec<_> = decode_all(&bytes)
            .into_iter()
            .map(|e| match e {
                SlcanEvent::Frame {
                    frame,
                    timestamp_ms: None,
                } => frame,
                other => panic!("unexpected {other:?}"),
            })
            .collect();
        assert_eq!(got, frames);
    }

    #[test]
    fn recognises_acks_errors_timestamps_and_commands() {
        let ev = decode_all(b"\rz\rZ\r\x07t1231AB1234\rS8\rV1013\r\n");
        assert_eq!(ev[0], SlcanEvent::Ack);
        assert_eq!(ev[1], SlcanEvent::TransmitAck);
        assert_eq!(ev[2], SlcanEvent::TransmitAck);
        assert_eq!(ev[3], SlcanEvent::Error);
        assert_eq!(
            ev[4],
            SlcanEvent::Frame {
                frame: CanFrame::new(0x123, &[0xAB]).unwrap(),
                timestamp_ms: Some(0x1234)
            }
        );
        assert_eq!(ev[5], SlcanEvent::Other("S8".into()));
        assert_eq!(ev[6], SlcanEvent::Other("V1013".into()));
        assert_eq!(ev.len(), 7);
    }

    #[test]
    fn rejects_malformed_frames_and_resynchronises() {
        let ev = decode_all(b"t12\rt1239\rt123201\rt12G0\rtxyz\r");
        assert_eq!(ev.len(), 5);
        assert!(
            ev.iter()
                .all(|e| matches!(e, SlcanEvent::Invalid(InvalidLine::BadFrame(_)))),
            "{ev:?}"
        );
        let mut long = vec![b't'; 100];
        long.extend_from_slice(b"\rt0010\r");
        let ev = decode_all(&long);
        assert_eq!(ev[0], SlcanEvent::Invalid(InvalidLine::TooLong));
        assert!(matches!(ev[1], SlcanEvent::Frame { .. }));
    }

    #[test]
    fn bitrate_codes_follow_the_lawicel_table() {
        assert_eq!(bitrate_code(1_000_000), Some(8));
        assert_eq!(bitrate_code(125_000), Some(4));
        assert_eq!(bitrate_code(10_000), Some(0));
        assert_eq!(bitrate_code(333_333), None);
    }

    proptest::proptest! {
        #[test]
        fn never_panics_and_recovers_after_garbage(garbage in proptest::collection::vec(proptest::num::u8::ANY, 0..200),
                                                   id in 0u32..0x800, data in proptest::collection::vec(proptest::num::u8::ANY, 0..9)) {
            let frame = CanFrame::with_id(id, false, &data).unwrap();
            let mut bytes = garbage.clone();
            bytes.push(b'\r');
            encode_frame(&frame, &mut bytes);
            let ev = decode_all(&bytes);
            let last = ev.last().cloned();
            proptest::prop_assert_eq!(last, Some(SlcanEvent::Frame { frame, timestamp_ms: None }));
        }
    }
}
