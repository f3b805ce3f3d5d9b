//! `leg board check`: what a few seconds of sensor-board samples say about the board, judged
//! against what an identification needs. Pure: samples and link counters in, a report out.
//!
//! Every limit here comes from the hardware or the identification, never from the simulator:
//!
//! | check | fails when | why |
//! |---|---|---|
//! | sample rate (board clock) | more than 1 % from the control rate (`watchdogs.period_us`) | the cycle expects one sample per period |
//! | samples received | fewer than 90 % of the rate × the time listened | a link that loses samples loses identification data |
//! | rejected frames (CRC, COBS, length, version) | more than 0.1 % of the frames | a noisy line; a few are reported as a warning |
//! | frames missed (sequence gaps) | more than 0.1 % | the same |
//! | board clock (the mapping's offset host − board, its rate error) | a step between two samples more than [`CLOCK_JUMP_S`] away from their sequence distance | the time mapping (and every time stamp after it) would be wrong |
//! | Hall encoders | a fault flag in any frame | the benchmark is missing |
//! | IMU | never fresh, every reading identical (stuck), or the mean magnitude at rest more than 5 % from g | the identification uses the IMU |
//!
//! Warnings (exit 0): the board clock's rate error beyond [`DRIFT_WARN_PPM`] (a watch crystal is
//! within ±50 ppm), a Hall reading at rest more than [`HALL_REST_WARN_RAD`] from zero (a wrong
//! zero, or a leg not hanging still), a shunt offset with the drive disabled beyond 2 % of full
//! scale, a sample arriving more than [`LATE_WARN_S`] after its board time.

use std::time::Instant;

use leg_drivers::sensor_board::frame::StatusFlags;
use leg_drivers::sensor_board::{LinkStats, ReceivedSample};
use leg_estimator::RigConfig;
use leg_estimator::sensors::calibration::Calibration;

/// A step of the board clock between two samples this far [s] from what their sequence numbers
/// say is a jump.
pub const CLOCK_JUMP_S: f64 = 0.005;
/// Board clock rate error [ppm] beyond which a warning is given.
pub const DRIFT_WARN_PPM: f64 = 200.0;
/// Hall angle at rest [rad] beyond which a warning is given (about 3°).
pub const HALL_REST_WARN_RAD: f64 = 0.05;
/// Delay [s] from a sample's board time to its arrival beyond which a warning is given.
pub const LATE_WARN_S: f64 = 0.05;

/// How one check came out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Fine.
    Ok,
    /// Worth a look; does not spoil an identification.
    Warn(String),
    /// Would spoil an identification.
    Fail(String),
}

/// One line of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// What was checked.
    pub what: &'static str,
    /// What was measured.
    pub value: String,
    /// The verdict.
    pub verdict: Verdict,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BoardReport {
    /// One line per check, in the order of the table above.
    pub checks: Vec<Check>,
}

impl BoardReport {
    /// Whether no check failed.
    pub fn passed(&self) -> bool {
        !self
            .checks
            .iter()
            .any(|c| matches!(c.verdict, Verdict::Fail(_)))
    }

    /// The report as text, a line per check.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for c in &self.checks {
            let v = match &c.verdict {
                Verdict::Ok => "ok".to_string(),
                Verdict::Warn(w) => format!("WARNING: {w}"),
                Verdict::Fail(f) => format!("FAIL: {f}"),
            };
            s.push_str(&format!("{:<22} {:<48} {v}\n", c.what, c.value));
        }
        s.push_str(if self.passed() {
            "board check passed\n"
        } else {
            "board check FAILED\n"
        });
        s
    }

    fn push(&mut self, what: &'static str, value: String, verdict: Verdict) {
        self.checks.push(Check {
            what,
            value,
            verdict,
        });
    }
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { f64::NAN } else { s / n as f64 }
}

/// Judge `samples` (in arrival order, received over `listened_s` seconds, the leg at rest and the
/// drive disabled) with the link's counters `stats`.
pub fn assess(
    samples: &[ReceivedSample],
    stats: &LinkStats,
    listened_s: f64,
    rig: &RigConfig,
    cal: &Calibration,
) -> BoardReport {
    let mut r = BoardReport::default();
    let rate_hz = 1e6 / f64::from(rig.watchdogs.period_us);
    let frames = samples.len() as f64;

    // Sample rate on the board's clock: the median step per sequence number.
    let mut steps: Vec<f64> = samples
        .windows(2)
        .filter_map(|w| {
            let d = w[1].frame.seq.wrapping_sub(w[0].frame.seq);
            (d > 0 && d < 1000).then(|| {
                (w[1].frame.board_time_us as f64 - w[0].frame.board_time_us as f64) * 1e-6
                    / f64::from(d)
            })
        })
        .collect();
    let period = median(&mut steps);
    match period {
        Some(p) if p > 0.0 => {
            let board_rate = 1.0 / p;
            let off = (board_rate / rate_hz - 1.0).abs();
            r.push(
                "sample rate",
                format!("{board_rate:.1} Hz on the board clock (control rate {rate_hz:.0} Hz)"),
                if off > 0.01 {
                    Verdict::Fail(format!("{:.1} % from the control rate", off * 100.0))
                } else {
                    Verdict::Ok
                },
            );
        }
        _ => r.push(
            "sample rate",
            format!("{} samples", samples.len()),
            Verdict::Fail("too few samples to tell".into()),
        ),
    }
    let expected = rate_hz * listened_s;
    r.push(
        "samples received",
        format!(
            "{} in {listened_s:.1} s (expected about {expected:.0})",
            samples.len()
        ),
        if frames < 0.9 * expected {
            Verdict::Fail(format!(
                "{:.0} % of the expected",
                100.0 * frames / expected
            ))
        } else {
            Verdict::Ok
        },
    );

    // Line quality.
    let d = &stats.decoder;
    let total = (d.frames + d.rejected()).max(1) as f64;
    let rejected = d.rejected() as f64 / total;
    r.push(
        "rejected frames",
        format!(
            "{} CRC, {} COBS, {} length, {} version of {} frames",
            d.crc_errors, d.framing_errors, d.length_errors, d.version_errors, d.frames
        ),
        if rejected > 0.001 {
            Verdict::Fail(format!("{:.2} % rejected", rejected * 100.0))
        } else if d.rejected() > 0 {
            Verdict::Warn(format!("{} rejected", d.rejected()))
        } else {
            Verdict::Ok
        },
    );
    let missed = d.frames_missed as f64 / (d.frames + d.frames_missed).max(1) as f64;
    r.push(
        "frames missed",
        format!("{} ({} sequence gaps)", d.frames_missed, d.seq_gaps),
        if missed > 0.001 {
            Verdict::Fail(format!("{:.2} % missed", missed * 100.0))
        } else if d.frames_missed > 0 {
            Verdict::Warn(format!("{} missed", d.frames_missed))
        } else {
            Verdict::Ok
        },
    );

    // The board clock: no jumps; its rate error; the host's view of it.
    let jump = period.and_then(|p| {
        samples.windows(2).find_map(|w| {
            let dseq = f64::from(w[1].frame.seq.wrapping_sub(w[0].frame.seq));
            let dt = (w[1].frame.board_time_us as f64 - w[0].frame.board_time_us as f64) * 1e-6;
            let off = dt - dseq * p;
            (off.abs() > CLOCK_JUMP_S).then_some((w[1].frame.seq, off))
        })
    });
    let drift = stats.board_drift_ppm;
    // The mapping's offset: host (CLOCK_MONOTONIC) minus board time at the first sample.
    let offset = samples.first().map(|s0| {
        let clock = crate::devices::rt_links::MonoClock::new();
        clock.ns(s0.sample_time) as f64 * 1e-9 - s0.frame.board_time_us as f64 * 1e-6
    });
    let offset_text = offset.map_or(String::new(), |o| format!("offset {o:+.3} s; "));
    r.push(
        "board clock",
        match (jump, drift) {
            (Some((seq, off)), _) => format!("jumps by {:+.1} ms at frame {seq}", off * 1e3),
            (None, Some(ppm)) => format!("{offset_text}no jumps; rate error {ppm:+.0} ppm"),
            (None, None) => format!("{offset_text}no jumps; rate error not yet estimated"),
        },
        match (jump, drift) {
            (Some(_), _) => Verdict::Fail("the board clock jumped".into()),
            (None, Some(ppm)) if ppm.abs() > DRIFT_WARN_PPM => {
                Verdict::Warn(format!("rate error beyond {DRIFT_WARN_PPM} ppm"))
            }
            _ => Verdict::Ok,
        },
    );
    let delays: Vec<f64> = samples
        .iter()
        .map(|s| duration_s(s.sample_time, s.rx_time))
        .collect();
    let mut sorted = delays.clone();
    let p50 = median(&mut sorted).unwrap_or(f64::NAN);
    let max = sorted.last().copied().unwrap_or(f64::NAN);
    r.push(
        "arrival delay",
        format!(
            "median {:.2} ms, max {:.2} ms after the mapped sample time",
            p50 * 1e3,
            max * 1e3
        ),
        if max > LATE_WARN_S {
            Verdict::Warn(format!("a sample arrived {:.0} ms late", max * 1e3))
        } else {
            Verdict::Ok
        },
    );

    // Hall encoders at rest.
    let hall_fault = samples.iter().any(|s| {
        let st = s.frame.payload.status;
        st.contains(StatusFlags::HALL_PIVOT_FAULT) || st.contains(StatusFlags::HALL_KNEE_FAULT)
    });
    let raw = |i: usize| {
        mean(
            samples
                .iter()
                .map(|s| f64::from(s.frame.payload.hall_counts[i])),
        )
    };
    let (pivot_raw, knee_raw) = (raw(0), raw(1));
    let q1 = mean(
        samples
            .iter()
            .map(|s| cal.hall_pivot_rad(u32::from(s.frame.payload.hall_counts[0]))),
    );
    let q2 = mean(
        samples
            .iter()
            .map(|s| cal.hall_knee_rad(u32::from(s.frame.payload.hall_counts[1]))),
    );
    r.push(
        "Hall at rest",
        format!(
            "raw {pivot_raw:.0} / {knee_raw:.0} (zeros {} / {}), q1 {q1:+.4} rad, q2 {q2:+.4} rad",
            cal.hall_pivot_zero, cal.hall_knee_zero
        ),
        if hall_fault {
            Verdict::Fail("an encoder reported a fault".into())
        } else if q1.abs() > HALL_REST_WARN_RAD || q2.abs() > HALL_REST_WARN_RAD {
            Verdict::Warn(
                "a joint is not at zero: check the zero counts, or that the leg hangs still".into(),
            )
        } else {
            Verdict::Ok
        },
    );

    // IMU at rest.
    let fresh = samples
        .iter()
        .filter(|s| s.frame.payload.status.contains(StatusFlags::IMU_FRESH))
        .count();
    let stuck = samples.len() > 10
        && samples.windows(2).all(|w| {
            w[0].frame.payload.accel_counts == w[1].frame.payload.accel_counts
                && w[0].frame.payload.gyro_counts == w[1].frame.payload.gyro_counts
        });
    let g = rig.leg.gravity_m_s2;
    let magnitude = mean(samples.iter().map(|s| {
        let a = s.frame.payload.accel_m_s2();
        (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
    }));
    let off = (magnitude / g - 1.0).abs();
    r.push(
        "IMU at rest",
        format!("|a| {magnitude:.3} m/s² (g {g}), {fresh} fresh readings"),
        if fresh == 0 {
            Verdict::Fail("no fresh IMU reading".into())
        } else if stuck {
            Verdict::Fail("every IMU reading is identical: stuck".into())
        } else if !(off <= 0.05) {
            Verdict::Fail(format!("|a| is {:.1} % from g", off * 100.0))
        } else {
            Verdict::Ok
        },
    );

    // Current shunt with the drive disabled: its offset.
    let current = mean(
        samples
            .iter()
            .map(|s| cal.current_a(s.frame.payload.shunt_code)),
    );
    let full = rig.sensors.shunt.full_scale_a;
    r.push(
        "shunt offset",
        format!("{current:+.4} A with the drive disabled (full scale {full} A)"),
        if current.abs() > 0.02 * full {
            Verdict::Warn("more than 2 % of full scale: calibrate sensors.shunt.offset_a".into())
        } else {
            Verdict::Ok
        },
    );
    r
}

/// `later − earlier` [s], negative when `later` is earlier.
fn duration_s(earlier: Instant, later: Instant) -> f64 {
    match later.checked_duration_since(earlier) {
        Some(d) => d.as_secs_f64(),
        None => -earlier.duration_since(later).as_secs_f64(),
    }
}
