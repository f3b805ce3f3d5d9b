//! What each fuzz target checks, as a plain function of the input bytes. `fuzz/targets/fuzz_targets/*.rs`
//! hand libFuzzer's inputs to these functions; `tests/corpus.rs` replays the committed corpus
//! (`fuzz/corpus/<target>/`) through the same functions in the ordinary test suite. A check
//! panics on a violated property; everything else (an error for bad input) is the expected outcome.
//!
//! Targets: the byte-level protocol decoders of the drivers (sensor board, SLCAN, SDO responses)
//! and every loader a user feeds: the rig and experiment TOML, the interchange CSV, the MCAP reader
//! and the `legd` request parser.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

use std::time::{Duration, Instant};

use leg_daemon::experiment::ExperimentSpec;
use leg_daemon::server::protocol::Request;
use leg_drivers::can::CanFrame;
use leg_drivers::can::slcan_codec::{SlcanDecoder, SlcanEvent, encode_frame};
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::sdo::{MAX_UPLOAD, SdoClient};
use leg_drivers::sensor_board::frame::{encode_frame_vec, parse_message};
use leg_drivers::sensor_board::{Decoder, SensorFrame, SensorPayload, StatusFlags};
use leg_estimator::RigConfig;
use leg_estimator::interchange::{read_csv, write_csv};
use leg_recorder::Session;
use leg_recorder::scan::{Scan, intact_prefix};

/// A fuzz target: its name (the corpus directory and the cargo-fuzz binary) and its check.
pub type Target = (&'static str, fn(&[u8]));

/// Every target, in the order the fuzz script runs them.
pub const TARGETS: &[Target] = &[
    ("sensor_board_decoder", sensor_board_decoder),
    ("slcan_parser", slcan_parser),
    ("sdo_response", sdo_response),
    ("rig_toml", rig_toml),
    ("experiment_toml", experiment_toml),
    ("interchange_csv", interchange_csv),
    ("mcap_reader", mcap_reader),
    ("legd_request", legd_request),
];

/// The sensor-board decoder: arbitrary bytes, fed in chunks of a size the first byte chooses, never
/// panic; the counters stay consistent; every delivered frame re-encodes to a frame that decodes to
/// itself; an intact frame after the arbitrary input is always recovered.
pub fn sensor_board_decoder(data: &[u8]) {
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
    let _ = parse_message(bytes);
    let marker = SensorFrame {
        seq: 0xDEAD_BEEF,
        board_time_us: 42,
        payload: SensorPayload {
            shunt_code: 7,
            status: StatusFlags(1),
            ..Default::default()
        },
    };
    assert_eq!(d.feed_collect(&encode_frame_vec(&marker)), vec![marker]);
}

/// The SLCAN decoder: arbitrary bytes never panic, and every decoded frame re-encodes to a line that
/// decodes to the same frame.
pub fn slcan_parser(data: &[u8]) {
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
}

/// The SDO client's response handling: a transfer (an upload, or a download of a length the first
/// byte chooses) fed arbitrary server frames and time-outs never panics, only ever sends 8-byte
/// frames to the server's COB-ID, and is idle once it reports an outcome.
pub fn sdo_response(data: &[u8]) {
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
}

/// A rig file: any text either is refused with an error or gives a rig that passes validation and
/// survives writing and reading back unchanged.
pub fn rig_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(rig) = RigConfig::from_toml_str(text, "fuzz.toml") else {
        return;
    };
    let written = rig.to_toml_string();
    let back = RigConfig::from_toml_str(&written, "written.toml")
        .unwrap_or_else(|e| panic!("an accepted rig does not read back: {e}\n{written}"));
    assert_eq!(back, rig, "the rig changed through writing it");
}

/// An experiment file: any text either is refused with an error or gives an experiment that
/// survives writing and reading back unchanged.
pub fn experiment_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(spec) = ExperimentSpec::from_toml_str(text, "fuzz.toml") else {
        return;
    };
    let written = spec.to_toml_string();
    let back = ExperimentSpec::from_toml_str(&written, "written.toml")
        .unwrap_or_else(|e| panic!("an accepted experiment does not read back: {e}\n{written}"));
    assert_eq!(back, spec, "the experiment changed through writing it");
}

/// The interchange CSV: any bytes either are refused with an error or give rows that write and read
/// back to the same values (bit for bit, NaN included).
pub fn interchange_csv(data: &[u8]) {
    let Ok(rows) = read_csv(data, "fuzz.csv") else {
        return;
    };
    let mut written = Vec::new();
    write_csv(&mut written, &rows).unwrap_or_else(|e| panic!("writing rows to memory: {e}"));
    let back = read_csv(written.as_slice(), "written.csv")
        .unwrap_or_else(|e| panic!("rows that were read do not read back: {e}"));
    assert_eq!(back.len(), rows.len());
    for (a, b) in rows.iter().zip(&back) {
        let (a, b) = (a.values(), b.values());
        assert!(
            a.iter()
                .zip(b.iter())
                .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan())),
            "a row changed through writing it"
        );
    }
}

/// The MCAP reader: any bytes never panic; the intact prefix lies within the input and a complete
/// scan covers all of it; a scan without damage decodes to a session or an error.
pub fn mcap_reader(data: &[u8]) {
    let intact = intact_prefix(data);
    assert!(intact <= data.len() as u64);
    let scan = Scan::of(data);
    assert_eq!(scan.intact_bytes, intact);
    assert_eq!(scan.file_bytes, data.len() as u64);
    if scan.damage.is_none() {
        let _ = Session::from_scan(std::path::Path::new("fuzz.mcap"), scan);
    }
}

/// The `legd` request parser: any line either is refused with a message or gives a request that
/// survives writing and parsing back unchanged.
pub fn legd_request(data: &[u8]) {
    let Ok(line) = std::str::from_utf8(data) else {
        return;
    };
    match Request::parse(line) {
        Err(message) => assert!(!message.is_empty()),
        Ok(r) => {
            let text = serde_json::to_string(&r).unwrap_or_else(|e| panic!("serializing: {e}"));
            assert_eq!(
                Request::parse(&text),
                Ok(r),
                "the request changed through writing it"
            );
        }
    }
}
