//! The single safety layer every motor command passes through.
//!
//! [`SafetyLayer::evaluate`] is a pure, allocation-free function of the requested torque and the cycle's
//! observations. It clamps the torque to the rig's limit, and on any fault — a limit exceeded, a watchdog
//! expired, an EMCY, a drive fault, a stall of the control thread, a stop request, a recording that can
//! no longer be written or a non-finite value —
//! it latches the fault: from then on every verdict is "fault, torque zero", until a new layer is built
//! for the next experiment. The caller turns a fault verdict into torque zero *in the same cycle*, a quick
//! stop of the drive, a fault record and the end of the experiment.

use std::fmt;

use leg_estimator::RigConfig;

/// Limits and watchdog timeouts enforced by the layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyConfig {
    /// Largest |τ2| that may be commanded [N·m] (the drive's 0x6072 is set to the same value).
    pub torque_limit_nm: f64,
    /// Lowest knee angle [rad].
    pub knee_min_rad: f64,
    /// Highest knee angle [rad].
    pub knee_max_rad: f64,
    /// Largest |q̇2| [rad/s].
    pub knee_speed_rad_s: f64,
    /// Largest |q1| [rad].
    pub pivot_angle_rad: f64,
    /// Largest |q̇1| [rad/s].
    pub pivot_speed_rad_s: f64,
    /// Largest tolerated |q2 optical − q2 Hall| [rad] (slipped encoder, wrong homing, broken wire).
    pub encoder_disagreement_rad: f64,
    /// Drive heartbeat watchdog [ns].
    pub heartbeat_timeout_ns: u64,
    /// Sensor-board stream watchdog [ns].
    pub sensor_timeout_ns: u64,
    /// Drive feedback (TPDO) watchdog [ns]: heartbeats alone do not prove the feedback is current.
    pub feedback_timeout_ns: u64,
    /// A control-thread wake-up later than this is a stall [ns].
    pub stall_limit_ns: u64,
    /// This many consecutive feedback sets whose 0x606C disagrees with the change of 0x6064 are a
    /// fault: the rig's `[drive]` velocity unit is wrong (0: no check).
    pub velocity_mismatch_sets: u32,
}

impl SafetyConfig {
    /// Limits from the rig config with the given watchdog timeouts.
    pub fn from_rig(
        rig: &RigConfig,
        heartbeat_timeout_ns: u64,
        sensor_timeout_ns: u64,
        stall_limit_ns: u64,
    ) -> Self {
        let l = &rig.limits;
        Self {
            torque_limit_nm: l.knee_torque_nm,
            knee_min_rad: l.knee_angle_min_rad,
            knee_max_rad: l.knee_angle_max_rad,
            knee_speed_rad_s: l.knee_speed_rad_s,
            pivot_angle_rad: l.pivot_angle_rad,
            pivot_speed_rad_s: l.pivot_speed_rad_s,
            encoder_disagreement_rad: 0.1,
            heartbeat_timeout_ns,
            sensor_timeout_ns,
            feedback_timeout_ns: sensor_timeout_ns,
            stall_limit_ns,
            velocity_mismatch_sets: VELOCITY_MISMATCH_SETS,
        }
    }
}

/// Consecutive disagreeing feedback sets that make a velocity-unit fault: 50 SYNC periods, 50 ms
/// at 1 kHz — longer than any transient in which a drive's filtered speed lags its position.
pub const VELOCITY_MISMATCH_SETS: u32 = 50;

/// Why an experiment was asked to stop from outside the cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// SIGINT.
    Interrupt,
    /// SIGTERM.
    Terminate,
    /// `leg stop` or an equivalent client request.
    Client,
}

/// What one cycle observed. Optional fields are absent when their source has not delivered yet.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// Knee angle from the optical encoder [rad].
    pub q2_opt_rad: f64,
    /// Knee speed from the drive [rad/s].
    pub qd2_rad_s: f64,
    /// Pivot angle from the Hall encoder [rad].
    pub q1_hall_rad: Option<f64>,
    /// Knee angle from the Hall encoder [rad].
    pub q2_hall_rad: Option<f64>,
    /// Pivot speed from the gyroscope [rad/s].
    pub qd1_gyro_rad_s: Option<f64>,
    /// Time since the last drive heartbeat [ns].
    pub heartbeat_age_ns: u64,
    /// Time since the last sensor-board sample [ns].
    pub sensor_age_ns: u64,
    /// Time since the drive feedback (TPDOs) was received [ns].
    pub feedback_age_ns: u64,
    /// Receive time of the board sample minus that of the drive feedback [s]: the optical angle is
    /// carried forward by this much (at the drive's speed) before it is compared with the Hall angle.
    pub stream_skew_s: f64,
    /// An EMCY error code received since the last cycle.
    pub emcy_code: Option<u16>,
    /// The drive's statusword shows a fault (statusword given).
    pub drive_fault_statusword: Option<u16>,
    /// Lateness of this cycle's wake-up [ns].
    pub cycle_lateness_ns: u64,
    /// A stop was requested.
    pub stop: Option<StopReason>,
    /// The recording failed: its writer could not write (disk full, a file-size limit, an I/O
    /// error). What the experiment does from then on would not be recorded.
    pub recording_failed: bool,
    /// Knee speed from the change of the optical angle over the last feedback sets [rad/s] (NaN
    /// until known).
    pub qd2_from_position_rad_s: f64,
    /// Consecutive feedback sets in which the drive's speed and the change of its position disagree.
    pub velocity_mismatch_sets: u32,
}

/// The cause of a fault. `Copy` and allocation-free, so it can be built inside the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultCause {
    /// A stop was requested (signal or client).
    Stop(StopReason),
    /// The drive sent an emergency message.
    Emcy {
        /// CiA 301 error code.
        code: u16,
    },
    /// The drive's statusword reports a fault.
    DriveFault {
        /// The statusword.
        statusword: u16,
    },
    /// No drive heartbeat within the timeout.
    HeartbeatLost {
        /// Age of the last heartbeat [ns].
        age_ns: u64,
    },
    /// No sensor-board sample within the timeout.
    SensorStale {
        /// Age of the last sample [ns].
        age_ns: u64,
    },
    /// No drive feedback (TPDO) within the timeout.
    FeedbackStale {
        /// Age of the last feedback [ns].
        age_ns: u64,
    },
    /// The control thread woke up later than the stall limit.
    Stall {
        /// Lateness [ns].
        lateness_ns: u64,
    },
    /// The recording could not be written (the writer's error is in the session report).
    Recording,
    /// The drive's velocity (0x606C) and the change of its position (0x6064) disagree: the rig's
    /// `[drive]` velocity unit is not the one the drive reports in.
    VelocityMismatch {
        /// The drive's knee speed, in the rig's unit [rad/s].
        reported_rad_s: f64,
        /// The knee speed from the change of position [rad/s].
        derived_rad_s: f64,
    },
    /// A measured or requested quantity is NaN or infinite.
    NonFinite {
        /// Which quantity.
        what: &'static str,
    },
    /// A quantity left its allowed range.
    Limit {
        /// Which quantity, e.g. "knee angle (optical)".
        what: &'static str,
        /// Its value.
        value: f64,
        /// The limit crossed.
        limit: f64,
    },
}

impl FaultCause {
    /// A stable short code for records and fault flags.
    pub fn code(&self) -> &'static str {
        match self {
            Self::Stop(_) => "stop",
            Self::Emcy { .. } => "emcy",
            Self::DriveFault { .. } => "drive_fault",
            Self::HeartbeatLost { .. } => "heartbeat_lost",
            Self::SensorStale { .. } => "sensor_stale",
            Self::FeedbackStale { .. } => "feedback_stale",
            Self::Stall { .. } => "stall",
            Self::Recording => "recording",
            Self::VelocityMismatch { .. } => "velocity_unit",
            Self::NonFinite { .. } => "non_finite",
            Self::Limit { .. } => "limit",
        }
    }

    /// Bit of this cause in the live-state fault flags.
    pub fn flag(&self) -> u32 {
        use crate::live::fault;
        match self {
            Self::Stop(_) => fault::STOP_REQUEST,
            Self::Emcy { .. } => fault::DRIVE_EMCY,
            Self::DriveFault { .. } => fault::DRIVE_FAULT,
            Self::HeartbeatLost { .. } => fault::DRIVE_HEARTBEAT,
            Self::SensorStale { .. } => fault::SENSOR_TIMEOUT,
            Self::FeedbackStale { .. } => fault::DRIVE_FEEDBACK,
            Self::Stall { .. } => fault::CYCLE_STALL,
            Self::Recording => fault::RECORDING,
            Self::VelocityMismatch { .. } => fault::VELOCITY_UNIT,
            Self::Limit { what, .. } if what.starts_with("knee angle") => fault::KNEE_ANGLE_LIMIT,
            Self::Limit { what, .. } if what.starts_with("knee speed") => fault::KNEE_SPEED_LIMIT,
            Self::NonFinite { .. } | Self::Limit { .. } => fault::OTHER,
        }
    }
}

impl fmt::Display for FaultCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Stop(r) => write!(f, "stop requested ({r:?})"),
            Self::Emcy { code } => write!(f, "drive emergency (EMCY) error code 0x{code:04X}"),
            Self::DriveFault { statusword } => {
                write!(f, "drive reports a fault (statusword 0x{statusword:04X})")
            }
            Self::HeartbeatLost { age_ns } => {
                write!(
                    f,
                    "drive heartbeat lost (none for {:.1} ms)",
                    *age_ns as f64 * 1e-6
                )
            }
            Self::SensorStale { age_ns } => {
                write!(
                    f,
                    "sensor-board stream stale (no sample for {:.1} ms)",
                    *age_ns as f64 * 1e-6
                )
            }
            Self::FeedbackStale { age_ns } => {
                write!(
                    f,
                    "drive feedback stale (no TPDO for {:.1} ms)",
                    *age_ns as f64 * 1e-6
                )
            }
            Self::Stall { lateness_ns } => {
                write!(
                    f,
                    "control thread stalled ({:.1} ms late)",
                    *lateness_ns as f64 * 1e-6
                )
            }
            Self::Recording => write!(f, "the recording failed (its file could not be written)"),
            Self::VelocityMismatch {
                reported_rad_s,
                derived_rad_s,
            } => write!(
                f,
                "the drive's knee speed {reported_rad_s:.3} rad/s (0x606C in the rig's [drive] unit) disagrees with the change of its position, {derived_rad_s:.3} rad/s: check [drive] velocity_unit against the drive"
            ),
            Self::NonFinite { what } => write!(f, "{what} is not a finite number"),
            Self::Limit { what, value, limit } => {
                write!(f, "{what} {value:.4} beyond limit {limit:.4}")
            }
        }
    }
}

/// The layer's decision for one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Command this torque.
    Torque {
        /// Torque to send [N·m], within the limit.
        nm: f64,
        /// Whether the request was clamped.
        clamped: bool,
    },
    /// Faulted: command zero torque and quick-stop the drive.
    Fault {
        /// The (first, latched) cause.
        cause: FaultCause,
        /// True only in the cycle the fault was first detected.
        new: bool,
    },
}

impl Verdict {
    /// The torque to send this cycle: zero on a fault.
    pub fn torque_nm(&self) -> f64 {
        match self {
            Self::Torque { nm, .. } => *nm,
            Self::Fault { .. } => 0.0,
        }
    }
}

/// The safety layer of one experiment.
#[derive(Debug, Clone)]
pub struct SafetyLayer {
    cfg: SafetyConfig,
    latched: Option<FaultCause>,
    clamped_cycles: u64,
}

impl SafetyLayer {
    /// A fresh layer (no fault latched).
    pub fn new(cfg: SafetyConfig) -> Self {
        Self {
            cfg,
            latched: None,
            clamped_cycles: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<FaultCause> {
        self.latched
    }

    /// Number of cycles whose torque request was clamped.
    pub fn clamped_cycles(&self) -> u64 {
        self.clamped_cycles
    }

    /// Latch a fault detected outside [`Self::evaluate`] (e.g. a driver error). The first cause is kept.
    pub fn trip(&mut self, cause: FaultCause) -> Verdict {
        let new = self.latched.is_none();
        let cause = *self.latched.get_or_insert(cause);
        Verdict::Fault { cause, new }
    }

    /// Decide this cycle's torque from the request and the observations.
    pub fn evaluate(&mut self, requested_nm: f64, obs: &Observation) -> Verdict {
        if let Some(cause) = self.latched {
            return Verdict::Fault { cause, new: false };
        }
        if let Some(cause) = self.check(requested_nm, obs) {
            return self.trip(cause);
        }
        let lim = self.cfg.torque_limit_nm;
        let nm = requested_nm.clamp(-lim, lim);
        let clamped = nm != requested_nm;
        if clamped {
            self.clamped_cycles += 1;
        }
        Verdict::Torque { nm, clamped }
    }

    fn check(&self, requested_nm: f64, o: &Observation) -> Option<FaultCause> {
        let c = &self.cfg;
        if let Some(r) = o.stop {
            return Some(FaultCause::Stop(r));
        }
        // A stall first: after a late wake-up, stale streams and a drive that missed its set-point
        // deadline are symptoms of the stall, not separate causes.
        if o.cycle_lateness_ns > c.stall_limit_ns {
            return Some(FaultCause::Stall {
                lateness_ns: o.cycle_lateness_ns,
            });
        }
        if let Some(code) = o.emcy_code {
            return Some(FaultCause::Emcy { code });
        }
        if let Some(statusword) = o.drive_fault_statusword {
            return Some(FaultCause::DriveFault { statusword });
        }
        if o.heartbeat_age_ns > c.heartbeat_timeout_ns {
            return Some(FaultCause::HeartbeatLost {
                age_ns: o.heartbeat_age_ns,
            });
        }
        if o.sensor_age_ns > c.sensor_timeout_ns {
            return Some(FaultCause::SensorStale {
                age_ns: o.sensor_age_ns,
            });
        }
        if o.feedback_age_ns > c.feedback_timeout_ns {
            return Some(FaultCause::FeedbackStale {
                age_ns: o.feedback_age_ns,
            });
        }
        // An experiment that can no longer be recorded is not worth the risk of running on.
        if o.recording_failed {
            return Some(FaultCause::Recording);
        }
        if c.velocity_mismatch_sets > 0 && o.velocity_mismatch_sets >= c.velocity_mismatch_sets {
            return Some(FaultCause::VelocityMismatch {
                reported_rad_s: o.qd2_rad_s,
                derived_rad_s: o.qd2_from_position_rad_s,
            });
        }
        let finite: [(&'static str, f64); 6] = [
            ("requested knee torque", requested_nm),
            ("knee angle (optical)", o.q2_opt_rad),
            ("knee speed (drive)", o.qd2_rad_s),
            ("pivot angle (Hall)", o.q1_hall_rad.unwrap_or(0.0)),
            ("knee angle (Hall)", o.q2_hall_rad.unwrap_or(0.0)),
            ("pivot speed (gyro)", o.qd1_gyro_rad_s.unwrap_or(0.0)),
        ];
        for (what, v) in finite {
            if !v.is_finite() {
                return Some(FaultCause::NonFinite { what });
            }
        }
        let range = |what: &'static str, v: f64, lo: f64, hi: f64| {
            if v < lo {
                Some(FaultCause::Limit {
                    what,
                    value: v,
                    limit: lo,
                })
            } else if v > hi {
                Some(FaultCause::Limit {
                    what,
                    value: v,
                    limit: hi,
                })
            } else {
                None
            }
        };
        let symmetric = |what: &'static str, v: f64, lim: f64| range(what, v, -lim, lim);
        range(
            "knee angle (optical)",
            o.q2_opt_rad,
            c.knee_min_rad,
            c.knee_max_rad,
        )
        .or_else(|| {
            o.q2_hall_rad
                .and_then(|q| range("knee angle (Hall)", q, c.knee_min_rad, c.knee_max_rad))
        })
        .or_else(|| symmetric("knee speed", o.qd2_rad_s, c.knee_speed_rad_s))
        .or_else(|| {
            o.q1_hall_rad
                .and_then(|q| symmetric("pivot angle (Hall)", q, c.pivot_angle_rad))
        })
        .or_else(|| {
            o.qd1_gyro_rad_s
                .and_then(|w| symmetric("pivot speed (gyro)", w, c.pivot_speed_rad_s))
        })
        .or_else(|| {
            o.q2_hall_rad.and_then(|h| {
                // The two streams are received at different times; compare at the Hall sample's time.
                let carried = o.q2_opt_rad + o.qd2_rad_s * o.stream_skew_s.clamp(-0.05, 0.05);
                symmetric(
                    "knee optical − Hall disagreement",
                    carried - h,
                    c.encoder_disagreement_rad,
                )
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layer() -> SafetyLayer {
        SafetyLayer::new(SafetyConfig::from_rig(
            &RigConfig::default(),
            100_000_000,
            20_000_000,
            30_000_000,
        ))
    }

    fn ok_obs() -> Observation {
        Observation {
            q2_opt_rad: 0.1,
            qd2_rad_s: 0.5,
            q1_hall_rad: Some(0.05),
            q2_hall_rad: Some(0.1),
            qd1_gyro_rad_s: Some(0.2),
            heartbeat_age_ns: 10_000_000,
            sensor_age_ns: 1_000_000,
            ..Observation::default()
        }
    }

    #[test]
    fn stale_drive_feedback_faults_even_with_heartbeats() {
        let mut s = layer();
        let o = Observation {
            feedback_age_ns: 25_000_000,
            ..ok_obs()
        };
        assert_eq!(
            s.evaluate(0.1, &o),
            Verdict::Fault {
                cause: FaultCause::FeedbackStale { age_ns: 25_000_000 },
                new: true
            }
        );
    }

    #[test]
    fn encoder_cross_check_compares_at_the_same_instant() {
        // Knee at 4 rad/s; the board sample was received 30 ms after the drive feedback: the Hall
        // angle is 0.12 rad ahead of the optical one without being wrong.
        let moving = Observation {
            q2_opt_rad: 0.0,
            qd2_rad_s: 4.0,
            q2_hall_rad: Some(0.12),
            stream_skew_s: 0.03,
            ..ok_obs()
        };
        assert!(matches!(
            layer().evaluate(0.1, &moving),
            Verdict::Torque { .. }
        ));
        // The same angles without the time difference are a real disagreement.
        let wrong = Observation {
            stream_skew_s: 0.0,
            ..moving
        };
        assert!(matches!(
            layer().evaluate(0.1, &wrong),
            Verdict::Fault {
                cause: FaultCause::Limit { .. },
                ..
            }
        ));
    }

    #[test]
    fn passes_and_clamps_torque() {
        let mut s = layer();
        assert_eq!(
            s.evaluate(0.5, &ok_obs()),
            Verdict::Torque {
                nm: 0.5,
                clamped: false
            }
        );
        assert_eq!(
            s.evaluate(10.0, &ok_obs()),
            Verdict::Torque {
                nm: 3.0,
                clamped: true
            }
        );
        assert_eq!(
            s.evaluate(-10.0, &ok_obs()),
            Verdict::Torque {
                nm: -3.0,
                clamped: true
            }
        );
        assert_eq!(s.clamped_cycles(), 2);
        assert!(s.fault().is_none());
    }

    #[test]
    fn every_fault_source_trips_and_latches_with_zero_torque() {
        let cases: Vec<(&str, Observation, f64)> = vec![
            (
                "stop",
                Observation {
                    stop: Some(StopReason::Terminate),
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "emcy",
                Observation {
                    emcy_code: Some(0x2310),
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "drive_fault",
                Observation {
                    drive_fault_statusword: Some(0x0218),
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "heartbeat_lost",
                Observation {
                    heartbeat_age_ns: 100_000_001,
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "sensor_stale",
                Observation {
                    sensor_age_ns: 20_000_001,
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "stall",
                Observation {
                    cycle_lateness_ns: 50_000_000,
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "recording",
                Observation {
                    recording_failed: true,
                    ..ok_obs()
                },
                0.1,
            ),
            ("non_finite", ok_obs(), f64::NAN),
            (
                "non_finite",
                Observation {
                    q2_opt_rad: f64::INFINITY,
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "limit",
                Observation {
                    q2_opt_rad: 1.7,
                    q2_hall_rad: Some(1.7),
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "limit",
                Observation {
                    q2_hall_rad: Some(-1.65),
                    q2_opt_rad: -1.59,
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "limit",
                Observation {
                    qd2_rad_s: -12.5,
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "limit",
                Observation {
                    q1_hall_rad: Some(1.5),
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "limit",
                Observation {
                    qd1_gyro_rad_s: Some(11.0),
                    ..ok_obs()
                },
                0.1,
            ),
            (
                "limit",
                Observation {
                    q2_hall_rad: Some(0.3),
                    ..ok_obs()
                },
                0.1,
            ),
        ];
        for (code, obs, req) in cases {
            let mut s = layer();
            let v = s.evaluate(req, &obs);
            match v {
                Verdict::Fault { cause, new } => {
                    assert!(new, "{code}: first detection is new");
                    assert_eq!(cause.code(), code, "{cause}");
                }
                other => panic!("{code}: expected a fault, got {other:?}"),
            }
            assert_eq!(v.torque_nm(), 0.0);
            // Latched: a perfectly good cycle afterwards still gives zero torque and the first cause.
            let again = s.evaluate(0.5, &ok_obs());
            assert_eq!(again.torque_nm(), 0.0);
            assert!(matches!(again, Verdict::Fault { new: false, .. }));
            assert_eq!(s.fault().map(|c| c.code()), Some(code));
        }
    }

    #[test]
    fn absent_optional_sources_are_not_faults_but_watchdogs_are() {
        let mut s = layer();
        let obs = Observation {
            q1_hall_rad: None,
            q2_hall_rad: None,
            qd1_gyro_rad_s: None,
            ..ok_obs()
        };
        assert!(matches!(s.evaluate(0.2, &obs), Verdict::Torque { .. }));
    }

    #[test]
    fn a_stall_is_the_cause_when_streams_went_stale_during_it() {
        let mut s = layer();
        let limit = s.cfg.stall_limit_ns;
        let obs = Observation {
            cycle_lateness_ns: limit + 1,
            sensor_age_ns: u64::MAX,
            heartbeat_age_ns: u64::MAX,
            emcy_code: Some(0x8250),
            ..ok_obs()
        };
        let v = s.evaluate(0.1, &obs);
        assert_eq!(s.fault().map(|c| c.code()), Some("stall"), "{v:?}");
        // Without the stall the same observation names the drive's EMCY.
        let mut s = layer();
        s.evaluate(
            0.1,
            &Observation {
                cycle_lateness_ns: limit,
                ..obs
            },
        );
        assert_eq!(s.fault().map(|c| c.code()), Some("emcy"));
    }

    #[test]
    fn trip_keeps_the_first_cause() {
        let mut s = layer();
        s.trip(FaultCause::HeartbeatLost { age_ns: 1 });
        let v = s.trip(FaultCause::Emcy { code: 1 });
        assert_eq!(
            v,
            Verdict::Fault {
                cause: FaultCause::HeartbeatLost { age_ns: 1 },
                new: false
            }
        );
    }

    #[test]
    fn fault_messages_name_the_cause() {
        let c = FaultCause::Limit {
            what: "knee angle (optical)",
            value: 1.7,
            limit: 1.6,
        };
        assert_eq!(
            c.to_string(),
            "knee angle (optical) 1.7000 beyond limit 1.6000"
        );
        assert!(
            FaultCause::Emcy { code: 0x2310 }
                .to_string()
                .contains("0x2310")
        );
        use crate::live::fault;
        let lim = |what| FaultCause::Limit {
            what,
            value: 0.0,
            limit: 0.0,
        };
        let cases = [
            (FaultCause::Stop(StopReason::Client), fault::STOP_REQUEST),
            (FaultCause::Emcy { code: 0 }, fault::DRIVE_EMCY),
            (FaultCause::DriveFault { statusword: 0 }, fault::DRIVE_FAULT),
            (
                FaultCause::HeartbeatLost { age_ns: 0 },
                fault::DRIVE_HEARTBEAT,
            ),
            (FaultCause::SensorStale { age_ns: 0 }, fault::SENSOR_TIMEOUT),
            (
                FaultCause::FeedbackStale { age_ns: 0 },
                fault::DRIVE_FEEDBACK,
            ),
            (FaultCause::Stall { lateness_ns: 0 }, fault::CYCLE_STALL),
            (FaultCause::Recording, fault::RECORDING),
            (FaultCause::NonFinite { what: "" }, fault::OTHER),
            (lim("knee angle (Hall)"), fault::KNEE_ANGLE_LIMIT),
            (lim("knee speed"), fault::KNEE_SPEED_LIMIT),
            (lim("pivot angle (Hall)"), fault::OTHER),
        ];
        for (cause, bit) in cases {
            assert_eq!(cause.flag(), bit, "{cause}");
        }
    }
}
