//! Fuzz the sensor-board decoder: arbitrary bytes, fed in arbitrary chunks, must never panic; the
//! counters must stay consistent; every delivered frame must re-encode to a frame that decodes to
//! itself; and an intact frame appended after the arbitrary input must always be recovered.
#![no_main]

use leg_drivers::sensor_board::frame::{encode_frame_vec, parse_message};
use leg_drivers::sensor_board::{Decoder, SensorFrame, SensorPayload, StatusFlags};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let (split, bytes) = match data.split_first() {
        Some((s, rest)) => (usize::from(*s).max(1), rest),
        None => (1, data),
    };
    let mut d = Decoder::new();
    let mut got: Vec<SensorFrame> = Vec::new();
    for c in bytes.chunks(split) {
        d.feed(c, |f| got.push(f));
    }
    let s = d.stats();
    assert_eq!(s.frames, got.len() as u64);
    assert_eq!(s.bytes, bytes.len() as u64);
    assert!(s.discarded_bytes <= s.bytes);
    assert!(s.resyncs <= s.rejected());
    for f in &got {
        let mut again = Decoder::new();
        assert_eq!(again.feed_collect(&encode_frame_vec(f)), vec![*f]);
    }
    // Parsing the raw input as a message never panics either.
    let _ = parse_message(bytes);
    // Recovery: an intact frame after any garbage is delivered.
    let marker = SensorFrame {
        seq: 0xDEAD_BEEF,
        board_time_us: 42,
        payload: SensorPayload {
            shunt_code: 7,
            status: StatusFlags(1),
            ..Default::default()
        },
    };
    let tail = d.feed_collect(&encode_frame_vec(&marker));
    assert_eq!(tail, vec![marker]);
});
