//! Consistent Overhead Byte Stuffing (COBS, Cheshire & Baker 1999): removes every 0x00 from a
//! message so that 0x00 can delimit frames on the wire.
//!
//! The encoding replaces each zero by the distance to the next zero; a run of 254 non-zero bytes
//! gets a 0xFF code with no implied zero. Overhead: one byte per started 254 bytes.

/// Errors decoding a COBS segment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CobsError {
    /// A code byte was zero (zeros never appear inside an encoded segment).
    #[error("zero byte at offset {offset} inside a COBS segment")]
    ZeroInside {
        /// Offset of the zero byte in the segment.
        offset: usize,
    },
    /// A code byte points past the end of the segment.
    #[error("COBS code at offset {offset} runs {missing} bytes past the end of the segment")]
    Overrun {
        /// Offset of the code byte.
        offset: usize,
        /// How many bytes are missing.
        missing: usize,
    },
    /// The decoded message does not fit the output buffer.
    #[error("decoded COBS message longer than {capacity} bytes")]
    TooLong {
        /// Capacity of the output buffer.
        capacity: usize,
    },
}

/// Maximum encoded length of a message of `len` bytes (without delimiters).
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Encode `data`, appending the encoded bytes (which contain no 0x00) to `out`.
pub fn encode_into(data: &[u8], out: &mut Vec<u8>) {
    out.reserve(max_encoded_len(data.len()));
    let mut code_at = out.len();
    out.push(0); // placeholder for the first code byte
    let mut code: u8 = 1;
    for &b in data {
        if b == 0 {
            out[code_at] = code;
            code_at = out.len();
            out.push(0);
            code = 1;
        } else {
            out.push(b);
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = out.len();
                out.push(0);
                code = 1;
            }
        }
    }
    out[code_at] = code;
}

/// Decode one COBS segment (the bytes between two delimiters) into `out`, which is cleared first.
/// At most `capacity` decoded bytes are accepted. Never panics.
pub fn decode_into(segment: &[u8], out: &mut Vec<u8>, capacity: usize) -> Result<(), CobsError> {
    out.clear();
    let mut i = 0;
    while i < segment.len() {
        let code = segment[i];
        if code == 0 {
            return Err(CobsError::ZeroInside { offset: i });
        }
        let run = usize::from(code) - 1;
        let end = i + 1 + run;
        if end > segment.len() {
            return Err(CobsError::Overrun {
                offset: i,
                missing: end - segment.len(),
            });
        }
        let chunk = &segment[i + 1..end];
        if let Some(z) = chunk.iter().position(|&b| b == 0) {
            return Err(CobsError::ZeroInside { offset: i + 1 + z });
        }
        let implied_zero = code != 0xFF && end < segment.len();
        let grow = run + usize::from(implied_zero);
        if out.len() + grow > capacity {
            return Err(CobsError::TooLong { capacity });
        }
        out.extend_from_slice(chunk);
        if implied_zero {
            out.push(0);
        }
        i = end;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    fn enc(data: &[u8]) -> Vec<u8> {
        let mut v = Vec::new();
        encode_into(data, &mut v);
        v
    }

    #[test]
    fn known_vectors_from_the_cobs_paper_examples() {
        assert_eq!(enc(&[]), vec![0x01]);
        assert_eq!(enc(&[0x00]), vec![0x01, 0x01]);
        assert_eq!(enc(&[0x00, 0x00]), vec![0x01, 0x01, 0x01]);
        assert_eq!(
            enc(&[0x11, 0x22, 0x00, 0x33]),
            vec![0x03, 0x11, 0x22, 0x02, 0x33]
        );
        assert_eq!(
            enc(&[0x11, 0x00, 0x00, 0x00]),
            vec![0x02, 0x11, 0x01, 0x01, 0x01]
        );
        let run: Vec<u8> = (1..=254).collect();
        let mut want = vec![0xFF];
        want.extend_from_slice(&run);
        want.push(0x01);
        assert_eq!(enc(&run), want);
    }

    #[test]
    fn rejects_overrun_and_inner_zero() {
        let mut out = Vec::new();
        assert_eq!(
            decode_into(&[0x05, 1, 2], &mut out, 100),
            Err(CobsError::Overrun {
                offset: 0,
                missing: 2
            })
        );
        assert_eq!(
            decode_into(&[0x02, 1, 0], &mut out, 100),
            Err(CobsError::ZeroInside { offset: 2 })
        );
        assert_eq!(
            decode_into(&[0x03, 1, 2, 0x01], &mut out, 1),
            Err(CobsError::TooLong { capacity: 1 })
        );
    }

    proptest! {
        #[test]
        fn round_trip_and_no_zero_in_encoding(data in proptest::collection::vec(any::<u8>(), 0..700)) {
            let e = enc(&data);
            prop_assert!(!e.contains(&0));
            prop_assert!(e.len() <= max_encoded_len(data.len()));
            let mut out = Vec::new();
            prop_assert_eq!(decode_into(&e, &mut out, data.len()), Ok(()));
            prop_assert_eq!(out, data);
        }

        #[test]
        fn decode_never_panics(seg in proptest::collection::vec(any::<u8>(), 0..600)) {
            let mut out = Vec::new();
            let _ = decode_into(&seg, &mut out, 300);
            prop_assert!(out.len() <= 300);
        }
    }
}
