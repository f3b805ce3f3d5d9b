//! The sensor-board frame: layout of one decoded message, its CRC, and conversion to and from
//! [`SensorFrame`]. See `docs/protocol-sensor-board.md` for the byte-by-byte table.
//!
//! Decoded message (little-endian):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 1 | protocol version ([`PROTOCOL_VERSION`]) |
//! | 1 | 1 | payload length L (≥ [`PAYLOAD_LEN_V1`]) |
//! | 2 | 4 | sequence number (u32, +1 per frame, wraps) |
//! | 6 | 8 | board timestamp, µs since board start (u64) |
//! | 14 | L | payload ([`SensorPayload`]) |
//! | 14 + L | 4 | CRC-32C (Castagnoli) of bytes 0 … 13 + L |

use super::cobs;

/// Protocol version this crate speaks.
pub const PROTOCOL_VERSION: u8 = 1;
/// Header length (version, payload length, sequence, timestamp).
pub const HEADER_LEN: usize = 14;
/// Payload length of version 1.
pub const PAYLOAD_LEN_V1: usize = 28;
/// CRC length.
pub const CRC_LEN: usize = 4;
/// Decoded length of a version-1 frame written by this crate.
pub const FRAME_LEN_V1: usize = HEADER_LEN + PAYLOAD_LEN_V1 + CRC_LEN;
/// Longest decoded message accepted (header + 255-byte payload + CRC).
pub const MAX_FRAME_LEN: usize = HEADER_LEN + 255 + CRC_LEN;
/// The frame delimiter on the wire.
pub const DELIMITER: u8 = 0x00;

/// The CRC used by the protocol: CRC-32C (Castagnoli; poly 0x1EDC6F41 reflected, init and xorout
/// 0xFFFFFFFF; check value of "123456789" is 0xE3069283).
pub const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// Status flags reported by the board with every frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct StatusFlags(pub u16);

impl StatusFlags {
    /// The IMU produced a new sample for this frame (otherwise its last sample is repeated).
    pub const IMU_FRESH: u16 = 1 << 0;
    /// The IMU did not answer or reported an error; IMU fields are not valid.
    pub const IMU_FAULT: u16 = 1 << 1;
    /// The pivot Hall encoder reported a magnet or communication error.
    pub const HALL_PIVOT_FAULT: u16 = 1 << 2;
    /// The knee Hall encoder reported a magnet or communication error.
    pub const HALL_KNEE_FAULT: u16 = 1 << 3;
    /// The shunt ADC code is at the end of its range.
    pub const SHUNT_SATURATED: u16 = 1 << 4;
    /// First frame after the board (re)started: sequence and clock start over.
    pub const BOARD_RESET: u16 = 1 << 5;

    /// Whether every bit of `mask` is set.
    pub fn contains(self, mask: u16) -> bool {
        self.0 & mask == mask
    }

    /// These flags with `mask` set or cleared.
    pub fn with(self, mask: u16, on: bool) -> Self {
        if on {
            Self(self.0 | mask)
        } else {
            Self(self.0 & !mask)
        }
    }
}

/// The measurements of one frame, as raw device values plus the scales to convert them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorPayload {
    /// Accelerometer counts in the sensor frame (x_s, y_s, z_s).
    pub accel_counts: [i16; 3],
    /// Gyroscope counts in the sensor frame (x_s, y_s, z_s).
    pub gyro_counts: [i16; 3],
    /// Accelerometer scale [m/s² per count].
    pub accel_scale_m_s2: f32,
    /// Gyroscope scale [rad/s per count].
    pub gyro_scale_rad_s: f32,
    /// Hall encoder readings (pivot, knee), absolute counts.
    pub hall_counts: [u16; 2],
    /// Current-shunt ADC code.
    pub shunt_code: u16,
    /// Status flags.
    pub status: StatusFlags,
}

impl SensorPayload {
    /// Proper acceleration [m/s²] (counts × scale).
    pub fn accel_m_s2(&self) -> [f64; 3] {
        self.accel_counts
            .map(|c| f64::from(c) * f64::from(self.accel_scale_m_s2))
    }

    /// Angular rate [rad/s] (counts × scale).
    pub fn gyro_rad_s(&self) -> [f64; 3] {
        self.gyro_counts
            .map(|c| f64::from(c) * f64::from(self.gyro_scale_rad_s))
    }
}

/// One decoded frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFrame {
    /// Sequence number (+1 per frame sent, wrapping).
    pub seq: u32,
    /// Board timestamp of the sample instant [µs since board start].
    pub board_time_us: u64,
    /// Measurements.
    pub payload: SensorPayload,
}

/// Why a decoded message was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The segment was not valid COBS.
    #[error("framing: {0}")]
    Cobs(#[from] cobs::CobsError),
    /// Shorter than a header plus CRC, or the length field disagrees with the message length.
    #[error("length: message of {got} bytes, header announces {expected}")]
    Length {
        /// Decoded length.
        got: usize,
        /// Length implied by the header (0 if the header itself is incomplete).
        expected: usize,
    },
    /// The CRC does not match.
    #[error("CRC mismatch: computed {computed:#010x}, frame carries {carried:#010x}")]
    Crc {
        /// CRC computed over the message.
        computed: u32,
        /// CRC carried by the message.
        carried: u32,
    },
    /// A protocol version this decoder does not know.
    #[error("unsupported protocol version {0} (this decoder speaks {PROTOCOL_VERSION})")]
    Version(u8),
    /// The payload is shorter than the version requires.
    #[error("payload of {0} bytes is shorter than the {PAYLOAD_LEN_V1} bytes version 1 requires")]
    ShortPayload(usize),
}

/// Serialize `frame` as a decoded message (header, payload, CRC), without COBS.
pub fn write_message(frame: &SensorFrame, out: &mut Vec<u8>) {
    let start = out.len();
    out.push(PROTOCOL_VERSION);
    out.push(PAYLOAD_LEN_V1 as u8);
    out.extend_from_slice(&frame.seq.to_le_bytes());
    out.extend_from_slice(&frame.board_time_us.to_le_bytes());
    let p = &frame.payload;
    for v in p.accel_counts.iter().chain(&p.gyro_counts) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&p.accel_scale_m_s2.to_le_bytes());
    out.extend_from_slice(&p.gyro_scale_rad_s.to_le_bytes());
    for v in p.hall_counts.iter().chain([&p.shunt_code, &p.status.0]) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let crc = CRC.checksum(&out[start..]);
    out.extend_from_slice(&crc.to_le_bytes());
}

/// Append the wire form of `frame` to `out`: delimiter, COBS-encoded message, delimiter.
///
/// The leading delimiter terminates whatever partial data the receiver holds (for example after
/// a reset mid-frame), so every frame sent intact is received intact; the empty segment between two
/// back-to-back frames is ignored by the decoder.
pub fn encode_frame(frame: &SensorFrame, out: &mut Vec<u8>) {
    let mut msg = Vec::with_capacity(FRAME_LEN_V1);
    write_message(frame, &mut msg);
    out.push(DELIMITER);
    cobs::encode_into(&msg, out);
    out.push(DELIMITER);
}

/// The wire form of `frame` as a new vector (see [`encode_frame`]).
pub fn encode_frame_vec(frame: &SensorFrame) -> Vec<u8> {
    let mut v = Vec::with_capacity(cobs::max_encoded_len(FRAME_LEN_V1) + 2);
    encode_frame(frame, &mut v);
    v
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

/// Parse a decoded message (COBS already removed). Never panics.
pub fn parse_message(msg: &[u8]) -> Result<SensorFrame, FrameError> {
    if msg.len() < HEADER_LEN + CRC_LEN {
        return Err(FrameError::Length {
            got: msg.len(),
            expected: 0,
        });
    }
    let payload_len = usize::from(msg[1]);
    let expected = HEADER_LEN + payload_len + CRC_LEN;
    if msg.len() != expected {
        return Err(FrameError::Length {
            got: msg.len(),
            expected,
        });
    }
    let (body, crc_bytes) = msg.split_at(msg.len() - CRC_LEN);
    let carried = u32::from_le_bytes([crc_bytes[0], crc_bytes[1], crc_bytes[2], crc_bytes[3]]);
    let computed = CRC.checksum(body);
    if computed != carried {
        return Err(FrameError::Crc { computed, carried });
    }
    if msg[0] != PROTOCOL_VERSION {
        return Err(FrameError::Version(msg[0]));
    }
    if payload_len < PAYLOAD_LEN_V1 {
        return Err(FrameError::ShortPayload(payload_len));
    }
    let seq = u32::from_le_bytes([msg[2], msg[3], msg[4], msg[5]]);
    let mut ts = [0u8; 8];
    ts.copy_from_slice(&msg[6..14]);
    let p = &msg[HEADER_LEN..];
    let i16_at = |k: usize| le_u16(p, 2 * k) as i16;
    let f32_at = |at: usize| f32::from_le_bytes([p[at], p[at + 1], p[at + 2], p[at + 3]]);
    Ok(SensorFrame {
        seq,
        board_time_us: u64::from_le_bytes(ts),
        payload: SensorPayload {
            accel_counts: [i16_at(0), i16_at(1), i16_at(2)],
            gyro_counts: [i16_at(3), i16_at(4), i16_at(5)],
            accel_scale_m_s2: f32_at(12),
            gyro_scale_rad_s: f32_at(16),
            hall_counts: [le_u16(p, 20), le_u16(p, 22)],
            shunt_code: le_u16(p, 24),
            status: StatusFlags(le_u16(p, 26)),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SensorFrame {
        SensorFrame {
            seq: 0x0102_0304,
            board_time_us: 0x1122_3344_5566_7788,
            payload: SensorPayload {
                accel_counts: [-1, 2, -32767],
                gyro_counts: [300, -400, 0],
                accel_scale_m_s2: 0.000_598_5,
                gyro_scale_rad_s: 0.000_152_7,
                hall_counts: [16383, 1],
                shunt_code: 2048,
                status: StatusFlags(StatusFlags::IMU_FRESH | StatusFlags::BOARD_RESET),
            },
        }
    }

    #[test]
    fn crc_is_crc32c() {
        assert_eq!(CRC.checksum(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn message_layout_matches_the_documented_offsets() {
        let mut m = Vec::new();
        write_message(&sample(), &mut m);
        assert_eq!(m.len(), FRAME_LEN_V1);
        assert_eq!(m[0], PROTOCOL_VERSION);
        assert_eq!(usize::from(m[1]), PAYLOAD_LEN_V1);
        assert_eq!(&m[2..6], &[0x04, 0x03, 0x02, 0x01]);
        assert_eq!(&m[6..14], &[0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11]);
        assert_eq!(&m[14..16], &(-1i16).to_le_bytes());
        assert_eq!(&m[20..22], &(300i16).to_le_bytes());
        assert_eq!(&m[26..30], &0.000_598_5f32.to_le_bytes());
        assert_eq!(&m[34..36], &16383u16.to_le_bytes());
        assert_eq!(&m[38..40], &2048u16.to_le_bytes());
        assert_eq!(&m[40..42], &0x21u16.to_le_bytes());
        assert_eq!(&m[42..46], &CRC.checksum(&m[..42]).to_le_bytes());
        assert_eq!(parse_message(&m), Ok(sample()));
    }

    #[test]
    fn wire_form_is_delimited_and_zero_free_inside() {
        let w = encode_frame_vec(&sample());
        assert_eq!(w[0], DELIMITER);
        assert_eq!(w[w.len() - 1], DELIMITER);
        assert!(!w[1..w.len() - 1].contains(&0));
        assert_eq!(w.len(), FRAME_LEN_V1 + 3, "one COBS byte + two delimiters");
    }

    #[test]
    fn longer_payload_of_a_later_minor_revision_is_accepted() {
        let mut m = Vec::new();
        write_message(&sample(), &mut m);
        m.truncate(HEADER_LEN + PAYLOAD_LEN_V1);
        m[1] = (PAYLOAD_LEN_V1 + 2) as u8;
        m.extend_from_slice(&[0xAA, 0xBB]);
        let crc = CRC.checksum(&m);
        m.extend_from_slice(&crc.to_le_bytes());
        assert_eq!(parse_message(&m), Ok(sample()));
    }

    #[test]
    fn rejections_name_the_cause() {
        let mut m = Vec::new();
        write_message(&sample(), &mut m);
        let mut bad = m.clone();
        bad[20] ^= 0x10;
        assert!(matches!(parse_message(&bad), Err(FrameError::Crc { .. })));
        assert!(matches!(
            parse_message(&m[..m.len() - 1]),
            Err(FrameError::Length {
                got: 45,
                expected: 46
            })
        ));
        let mut v2 = m.clone();
        v2[0] = 2;
        let crc = CRC.checksum(&v2[..42]);
        v2[42..].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(parse_message(&v2), Err(FrameError::Version(2)));
        assert!(matches!(
            parse_message(&[1, 0]),
            Err(FrameError::Length { got: 2, .. })
        ));
    }
}
