//! Fuzz the SDO client's response handling: a transfer (upload, or download of a fuzzed length)
//! fed arbitrary server frames and timeouts never panics, only ever sends 8-byte frames to the
//! server's COB-ID, and ends idle once it reports an outcome.
#![no_main]

use std::time::{Duration, Instant};

use leg_drivers::can::CanFrame;
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::sdo::{MAX_UPLOAD, SdoClient};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&op, rest)) = data.split_first() else {
        return;
    };
    let Ok(node) = NodeId::new(5) else { return };
    let t0 = Instant::now();
    let mut c = SdoClient::new(node, Duration::from_millis(100));
    let payload: Vec<u8> = (0..usize::from(op & 0x3F)).map(|i| i as u8).collect();
    let first = if op & 0x80 == 0 || payload.is_empty() {
        c.upload(0x1008, 0, t0)
    } else {
        c.download(0x2001, op & 0x07, &payload, t0)
    };
    let Ok(first) = first else { return };
    assert_eq!(first.id(), 0x605);
    let mut now = t0;
    for chunk in rest.chunks(9) {
        let (ctl, body) = match chunk.split_first() {
            Some((c, b)) => (*c, b),
            None => continue,
        };
        now += Duration::from_millis(u64::from(ctl & 0x7F));
        let step = if ctl & 0x80 != 0 {
            c.poll(now)
        } else {
            let id = if ctl & 0x40 != 0 { 0x585 } else { 0x586 };
            let Ok(f) = CanFrame::new(id, &body[..body.len().min(8)]) else {
                continue;
            };
            c.on_frame(&f, now)
        };
        if let Some(f) = step.send {
            assert_eq!(f.id(), 0x605);
            assert_eq!(f.dlc(), 8);
        }
        if let Some(done) = step.done {
            assert!(!c.is_busy());
            if let Ok(v) = done {
                assert!(v.len() <= MAX_UPLOAD);
            }
            return;
        }
    }
});
