//! Fuzz the SLCAN decoder: arbitrary bytes never panic, and every decoded frame re-encodes to a
//! line that decodes to the same frame.
#![no_main]

use leg_drivers::can::slcan_codec::{SlcanDecoder, SlcanEvent, encode_frame};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut d = SlcanDecoder::new();
    let mut events = Vec::new();
    d.push_slice(data, &mut events);
    for ev in events {
        if let SlcanEvent::Frame { frame, .. } = ev {
            let mut line = Vec::new();
            encode_frame(&frame, &mut line);
            let mut d2 = SlcanDecoder::new();
            let mut back = Vec::new();
            d2.push_slice(&line, &mut back);
            assert_eq!(
                back,
                vec![SlcanEvent::Frame {
                    frame,
                    timestamp_ms: None
                }]
            );
        }
    }
});
