//! Streaming, sans-IO decoder: bytes in, [`SensorFrame`]s out, with link-quality counters.
//!
//! The decoder splits the byte stream at 0x00 delimiters, COBS-decodes each segment and checks
//! length, CRC and version. Rejected segments are counted, never delivered; after one the decoder
//! is "out of sync" until the next valid frame, which counts as one resynchronization. Bytes seen
//! before the first delimiter (the reader may start mid-frame) are discarded silently unless they
//! happen to form a valid frame. Memory is bounded: a segment longer than any valid frame is
//! dropped as it grows. No input makes it panic (see the fuzz target in `drivers/fuzz`).

use super::cobs::{self, CobsError};
use super::frame::{self, DELIMITER, FrameError, MAX_FRAME_LEN, SensorFrame};

/// Counters of one decoder (monotonic since creation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Bytes fed.
    pub bytes: u64,
    /// Valid frames delivered.
    pub frames: u64,
    /// Segments rejected because the CRC did not match.
    pub crc_errors: u64,
    /// Segments rejected as invalid COBS.
    pub framing_errors: u64,
    /// Segments rejected for their length (too short, length field mismatch, or over-long).
    pub length_errors: u64,
    /// Frames with an unknown protocol version or too short a payload.
    pub version_errors: u64,
    /// Discontinuities of the sequence number between consecutive valid frames.
    pub seq_gaps: u64,
    /// Frames known lost: the sum of forward sequence jumps minus one.
    pub frames_missed: u64,
    /// Times the decoder went from out of sync (after a rejected segment) back to a valid frame.
    pub resyncs: u64,
    /// Bytes that were not part of a delivered frame or a delimiter.
    pub discarded_bytes: u64,
}

impl DecoderStats {
    /// All rejected segments, whatever the cause.
    pub fn rejected(&self) -> u64 {
        self.crc_errors + self.framing_errors + self.length_errors + self.version_errors
    }
}

/// The streaming decoder.
#[derive(Debug, Clone)]
pub struct Decoder {
    segment: Vec<u8>,
    message: Vec<u8>,
    overflow: bool,
    seen_delimiter: bool,
    out_of_sync: bool,
    last_seq: Option<u32>,
    last_error: Option<FrameError>,
    stats: DecoderStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// A decoder that has seen nothing yet.
    pub fn new() -> Self {
        Self {
            segment: Vec::with_capacity(cobs::max_encoded_len(MAX_FRAME_LEN)),
            message: Vec::with_capacity(MAX_FRAME_LEN),
            overflow: false,
            seen_delimiter: false,
            out_of_sync: false,
            last_seq: None,
            last_error: None,
            stats: DecoderStats::default(),
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// The most recent rejection, for diagnostics.
    pub fn last_error(&self) -> Option<FrameError> {
        self.last_error
    }

    /// Feed one byte; returns a frame when this byte completed a valid one.
    pub fn push(&mut self, byte: u8) -> Option<SensorFrame> {
        self.stats.bytes += 1;
        if byte != DELIMITER {
            if self.segment.len() < cobs::max_encoded_len(MAX_FRAME_LEN) {
                self.segment.push(byte);
            } else {
                self.overflow = true;
                self.stats.discarded_bytes += 1;
            }
            return None;
        }
        let first = !self.seen_delimiter;
        self.seen_delimiter = true;
        let result = self.finish_segment(first);
        self.segment.clear();
        self.overflow = false;
        result
    }

    /// Feed a chunk of bytes, calling `on_frame` for each valid frame, in order.
    pub fn feed(&mut self, data: &[u8], mut on_frame: impl FnMut(SensorFrame)) {
        for &b in data {
            if let Some(f) = self.push(b) {
                on_frame(f);
            }
        }
    }

    /// Feed a chunk and collect the valid frames.
    pub fn feed_collect(&mut self, data: &[u8]) -> Vec<SensorFrame> {
        let mut v = Vec::new();
        self.feed(data, |f| v.push(f));
        v
    }

    fn finish_segment(&mut self, first: bool) -> Option<SensorFrame> {
        if self.segment.is_empty() && !self.overflow {
            return None; // back-to-back delimiters
        }
        let seg_len = self.segment.len() as u64;
        let parsed = if self.overflow {
            Err(FrameError::Length {
                got: MAX_FRAME_LEN + 1,
                expected: 0,
            })
        } else {
            cobs::decode_into(&self.segment, &mut self.message, MAX_FRAME_LEN)
                .map_err(FrameError::from)
                .and_then(|()| frame::parse_message(&self.message))
        };
        match parsed {
            Ok(f) => {
                self.stats.frames += 1;
                if self.out_of_sync {
                    self.stats.resyncs += 1;
                    self.out_of_sync = false;
                }
                self.track_sequence(&f);
                Some(f)
            }
            Err(e) => {
                self.stats.discarded_bytes += seg_len;
                if first {
                    // The reader most likely started in the middle of a frame: not an error.
                    return None;
                }
                self.last_error = Some(e);
                self.out_of_sync = true;
                match e {
                    FrameError::Crc { .. } => self.stats.crc_errors += 1,
                    FrameError::Cobs(CobsError::TooLong { .. }) | FrameError::Length { .. } => {
                        self.stats.length_errors += 1
                    }
                    FrameError::Cobs(_) => self.stats.framing_errors += 1,
                    FrameError::Version(_) | FrameError::ShortPayload(_) => {
                        self.stats.version_errors += 1
                    }
                }
                None
            }
        }
    }

    fn track_sequence(&mut self, f: &SensorFrame) {
        if let Some(last) = self.last_seq {
            let jump = f.seq.wrapping_sub(last);
            if jump != 1 {
                self.stats.seq_gaps += 1;
                if jump != 0 && jump < 1 << 31 {
                    self.stats.frames_missed += u64::from(jump - 1);
                }
            }
        }
        self.last_seq = Some(f.seq);
    }
}

#[cfg(test)]
mod tests {
    use super::super::frame::{SensorPayload, encode_frame};
    use super::*;

    fn frame(seq: u32) -> SensorFrame {
        SensorFrame {
            seq,
            board_time_us: u64::from(seq) * 1000,
            payload: SensorPayload {
                shunt_code: seq as u16,
                ..Default::default()
            },
        }
    }

    #[test]
    fn decodes_back_to_back_frames_split_anywhere() {
        let mut wire = Vec::new();
        for s in 0..20 {
            encode_frame(&frame(s), &mut wire);
        }
        for chunk in [1, 3, 7, 49, 1000] {
            let mut d = Decoder::new();
            let got: Vec<_> = wire.chunks(chunk).flat_map(|c| d.feed_collect(c)).collect();
            assert_eq!(got, (0..20).map(frame).collect::<Vec<_>>(), "chunk {chunk}");
            let s = d.stats();
            assert_eq!(
                (s.rejected(), s.seq_gaps, s.resyncs, s.discarded_bytes),
                (0, 0, 0, 0)
            );
        }
    }

    #[test]
    fn start_mid_frame_is_not_an_error() {
        let mut wire = Vec::new();
        encode_frame(&frame(1), &mut wire);
        encode_frame(&frame(2), &mut wire);
        let mut d = Decoder::new();
        assert_eq!(d.feed_collect(&wire[10..]), vec![frame(2)]);
        assert_eq!(d.stats().rejected(), 0);
        assert_eq!(d.stats().discarded_bytes, 38);
    }

    #[test]
    fn counts_gaps_restarts_and_resyncs() {
        let mut wire = Vec::new();
        encode_frame(&frame(1), &mut wire);
        encode_frame(&frame(4), &mut wire); // 2 and 3 lost
        wire.extend_from_slice(&[0x00, 0x13, 0x37, 0x00, 0x05, 0x00]); // two bad segments
        encode_frame(&frame(5), &mut wire);
        encode_frame(&frame(0), &mut wire); // board restarted
        let mut d = Decoder::new();
        assert_eq!(d.feed_collect(&wire).len(), 4);
        let s = d.stats();
        assert_eq!(s.seq_gaps, 2);
        assert_eq!(s.frames_missed, 2);
        assert_eq!(s.rejected(), 2);
        assert_eq!(
            s.resyncs, 1,
            "consecutive bad segments are one loss of sync"
        );
    }

    #[test]
    fn over_long_segment_is_dropped_with_bounded_memory() {
        let mut d = Decoder::new();
        d.push(0);
        for _ in 0..100_000 {
            assert!(d.push(0x42).is_none());
        }
        assert!(d.segment.len() <= cobs::max_encoded_len(MAX_FRAME_LEN));
        d.push(0);
        assert_eq!(d.stats().length_errors, 1);
        let mut wire = Vec::new();
        encode_frame(&frame(9), &mut wire);
        assert_eq!(d.feed_collect(&wire), vec![frame(9)]);
        assert_eq!(d.stats().resyncs, 1);
    }
}
