//! Property tests: the sensor-board decoder recovers after garbage, truncated frames and flipped
//! bits — every intact frame is delivered, in order; damaged frames are counted, not delivered.

use leg_drivers::sensor_board::frame::encode_frame;
use leg_drivers::sensor_board::{Decoder, SensorFrame, SensorPayload, StatusFlags};
use proptest::prelude::*;

/// One piece of the simulated line.
#[derive(Debug, Clone)]
enum Piece {
    Intact,
    Garbage(Vec<u8>),
    /// Keep this fraction (in 1/1000) of the encoded frame, at least one byte after the delimiter.
    Truncated(u16),
    /// Flip these bits of the encoded frame (indices taken modulo its length, delimiters spared).
    Flipped(Vec<usize>),
}

fn piece() -> impl Strategy<Value = Piece> {
    prop_oneof![
        4 => Just(Piece::Intact),
        1 => proptest::collection::vec(any::<u8>(), 1..200).prop_map(Piece::Garbage),
        1 => proptest::collection::vec(1u8..=255, 1..80).prop_map(Piece::Garbage),
        1 => (0u16..1000).prop_map(Piece::Truncated),
        1 => proptest::collection::vec(any::<usize>(), 1..4).prop_map(Piece::Flipped),
    ]
}

fn payload() -> impl Strategy<Value = SensorPayload> {
    (
        any::<[i16; 3]>(),
        any::<[i16; 3]>(),
        any::<f32>(),
        any::<f32>(),
        any::<[u16; 2]>(),
        any::<u16>(),
        any::<u16>(),
    )
        .prop_map(|(a, g, sa, sg, h, sh, st)| SensorPayload {
            accel_counts: a,
            gyro_counts: g,
            accel_scale_m_s2: sa,
            gyro_scale_rad_s: sg,
            hall_counts: h,
            shunt_code: sh,
            status: StatusFlags(st),
        })
}

struct Line {
    bytes: Vec<u8>,
    intact: Vec<SensorFrame>,
    damaged: u64,
    non_intact_pieces: u64,
}

fn build(pieces: &[Piece], payloads: &[SensorPayload], seq0: u32, t0: u64) -> Line {
    let mut line = Line {
        bytes: Vec::new(),
        intact: Vec::new(),
        damaged: 0,
        non_intact_pieces: 0,
    };
    let mut seq = seq0;
    let mut next_frame = |k: usize| {
        let f = SensorFrame {
            seq,
            board_time_us: t0.wrapping_add(u64::from(seq) * 1000),
            payload: payloads[k % payloads.len()],
        };
        seq = seq.wrapping_add(1);
        f
    };
    // Always start and end with an intact frame, so that every lost sequence number is visible.
    let all = std::iter::once(&Piece::Intact)
        .chain(pieces)
        .chain(std::iter::once(&Piece::Intact));
    for (k, p) in all.enumerate() {
        match p {
            Piece::Intact => {
                let f = next_frame(k);
                encode_frame(&f, &mut line.bytes);
                line.intact.push(f);
            }
            Piece::Garbage(g) => {
                line.bytes.extend_from_slice(g);
                line.non_intact_pieces += 1;
            }
            Piece::Truncated(frac) => {
                let mut w = Vec::new();
                encode_frame(&next_frame(k), &mut w);
                let inner = w.len() - 2;
                let keep = 1 + (usize::from(*frac) * (inner - 1)) / 1000; // 1 ..= inner − 1 + 1
                line.bytes.extend_from_slice(&w[..1 + keep.min(inner - 1)]);
                line.damaged += 1;
                line.non_intact_pieces += 1;
            }
            Piece::Flipped(bits) => {
                let mut w = Vec::new();
                encode_frame(&next_frame(k), &mut w);
                let inner_bits = (w.len() - 2) * 8;
                let mut flipped = std::collections::BTreeSet::new();
                for b in bits {
                    flipped.insert(b % inner_bits);
                }
                for b in flipped {
                    w[1 + b / 8] ^= 1 << (b % 8);
                }
                line.bytes.extend_from_slice(&w);
                line.damaged += 1;
                line.non_intact_pieces += 1;
            }
        }
    }
    line
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn every_intact_frame_is_decoded_and_every_damaged_one_counted(
        pieces in proptest::collection::vec(piece(), 0..40),
        payloads in proptest::collection::vec(payload(), 1..8),
        seq0 in any::<u32>(),
        t0 in any::<u64>(),
        chunk in 1usize..300,
    ) {
        let line = build(&pieces, &payloads, seq0, t0);
        let mut d = Decoder::new();
        let mut got = Vec::new();
        for c in line.bytes.chunks(chunk) {
            d.feed(c, |f| got.push(f));
        }
        let s = d.stats();
        prop_assert_eq!(&got, &line.intact, "delivered frames are exactly the intact ones");
        prop_assert_eq!(s.frames, line.intact.len() as u64);
        prop_assert!(s.rejected() >= line.damaged, "rejected {} < damaged {}", s.rejected(), line.damaged);
        prop_assert_eq!(s.frames_missed, line.damaged, "each damaged frame is one missing sequence number");
        prop_assert_eq!(s.bytes, line.bytes.len() as u64);
        if line.damaged > 0 {
            prop_assert!(s.resyncs >= 1);
        }
        prop_assert!(s.resyncs <= line.non_intact_pieces);
    }

    #[test]
    fn arbitrary_bytes_never_panic_and_counters_stay_consistent(
        data in proptest::collection::vec(any::<u8>(), 0..4000),
    ) {
        let mut d = Decoder::new();
        let n = d.feed_collect(&data).len() as u64;
        let s = d.stats();
        prop_assert_eq!(s.frames, n);
        prop_assert_eq!(s.bytes, data.len() as u64);
        prop_assert!(s.discarded_bytes <= s.bytes);
        prop_assert!(s.resyncs <= s.rejected());
    }
}
