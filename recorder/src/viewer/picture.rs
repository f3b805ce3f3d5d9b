//! [`LegPicture`]: the viewer channels derived from a session's own records, without I/O.
//!
//! Fed every record in the order it is written, it answers with the viewer message that record
//! brings about, if any:
//!
//! * a sensor-board sample (the Hall pivot angle q1) brings the leg's frame transforms, at most once
//!   per [`LegPicture::PERIOD_NS`] of host time (100 Hz), built from the latest q1, the latest knee
//!   angle (the motor's optical encoder; the Hall knee angle until the drive has reported) and the
//!   latest online estimate;
//! * an experiment event brings a log line (a warning for a drive EMCY, information otherwise);
//! * a fault brings an error (fatal when its severity says so);
//! * the first online estimate brings the scene again, now with the estimated leg.
//!
//! Every stamp is in the recording's log-time base (host time + the session's log-time offset), so a
//! viewer lines the transforms up with the messages' log times.

use foxglove::messages::{Log, log};

use super::geometry::{LegGeometry, timestamp};
use super::topic::{ViewerMessage, ViewerRecord};
use crate::record::Record;

/// An estimate older than this (host time) is no longer drawn.
const ESTIMATE_STALE_NS: u64 = 100_000_000;

/// The derivation's state: the latest angle of each source.
#[derive(Debug, Clone)]
pub struct LegPicture {
    geometry: LegGeometry,
    log_time_offset_ns: i64,
    period_ns: u64,
    q1: Option<(f64, u64)>,
    q2_optical: Option<(f64, u64)>,
    q2_hall: Option<(f64, u64)>,
    estimate: Option<((f64, f64), u64)>,
    last_transforms: Option<u64>,
}

impl LegPicture {
    /// The shortest host-time interval between two transform messages [ns]: 100 Hz, what a viewer's
    /// 3D panel can draw, a tenth of the bench's rate.
    pub const PERIOD_NS: u64 = 10_000_000;

    /// A derivation for a leg of `geometry` whose records' log times are host time +
    /// `log_time_offset_ns`.
    pub fn new(geometry: LegGeometry, log_time_offset_ns: i64) -> Self {
        Self {
            geometry,
            log_time_offset_ns,
            period_ns: Self::PERIOD_NS,
            q1: None,
            q2_optical: None,
            q2_hall: None,
            estimate: None,
            last_transforms: None,
        }
    }

    /// Transforms at most every `period_ns` of host time instead of [`Self::PERIOD_NS`] (a live view
    /// fed every tenth sample asks for less than that period, so that each sample brings one).
    pub fn with_period(mut self, period_ns: u64) -> Self {
        self.period_ns = period_ns;
        self
    }

    /// The leg's geometry.
    pub fn geometry(&self) -> LegGeometry {
        self.geometry
    }

    /// The scene (written once at the start of a recording, and again with the estimated leg once
    /// the first estimate arrives; repeated by a live endpoint so that a viewer connecting later
    /// draws it too).
    pub fn scene(&self, host_time_ns: u64) -> ViewerRecord {
        ViewerRecord {
            host_time_ns,
            message: ViewerMessage::Scene(
                self.geometry
                    .scene(self.log_time(host_time_ns), self.estimate.is_some()),
            ),
        }
    }

    /// The viewer message `r` brings about, if any.
    pub fn observe(&mut self, r: &Record) -> Option<ViewerRecord> {
        match r {
            Record::Sensor(s) => {
                let t = s.host_time_ns;
                self.q1 = Some((s.q1_hall_rad, t));
                self.q2_hall = Some((s.q2_hall_rad, t));
                let due = self
                    .last_transforms
                    .is_none_or(|last| t >= last.saturating_add(self.period_ns) || t < last);
                if !due {
                    return None;
                }
                self.last_transforms = Some(t);
                Some(self.transforms(t))
            }
            Record::Drive(d) => {
                if d.q2_opt_rad.is_finite() {
                    self.q2_optical = Some((d.q2_opt_rad, d.host_time_ns));
                }
                None
            }
            Record::Estimate(e) => {
                let first = self.estimate.is_none();
                self.estimate = Some(((e.q1_rad, e.q2_rad), e.host_time_ns));
                // The first estimate adds the estimated leg to the drawing.
                first.then(|| self.scene(e.host_time_ns))
            }
            Record::Event(e) => {
                let level = if e.kind == "drive_emcy" {
                    log::Level::Warning
                } else {
                    log::Level::Info
                };
                let text = if e.detail.is_empty() {
                    e.kind.clone()
                } else {
                    format!("{}: {}", e.kind, e.detail)
                };
                Some(self.log(e.host_time_ns, level, text, "experiment"))
            }
            Record::Fault(f) => {
                let level = if f.severity == "fatal" {
                    log::Level::Fatal
                } else {
                    log::Level::Error
                };
                let text = format!("fault {:#x} from {}: {}", f.code, f.source, f.message);
                Some(self.log(f.host_time_ns, level, text, "faults"))
            }
            Record::Torque(_) | Record::Timing(_) | Record::Stats(_) => None,
        }
    }

    fn log_time(&self, host_time_ns: u64) -> u64 {
        host_time_ns.saturating_add_signed(self.log_time_offset_ns)
    }

    fn transforms(&self, t: u64) -> ViewerRecord {
        let (q1, t1) = self.q1.unwrap_or((0.0, t));
        let (q2, t2) = self.q2_optical.or(self.q2_hall).unwrap_or((0.0, t));
        let estimate = self
            .estimate
            .filter(|&(_, te)| t.abs_diff(te) <= ESTIMATE_STALE_NS)
            .map(|(q, te)| (q, self.log_time(te)));
        ViewerRecord {
            host_time_ns: t,
            message: ViewerMessage::Transforms(self.geometry.transforms(
                (q1, self.log_time(t1)),
                (q2, self.log_time(t2)),
                estimate,
            )),
        }
    }

    fn log(
        &self,
        host_time_ns: u64,
        level: log::Level,
        message: String,
        name: &str,
    ) -> ViewerRecord {
        ViewerRecord {
            host_time_ns,
            message: ViewerMessage::Log(Log {
                timestamp: Some(timestamp(self.log_time(host_time_ns))),
                level: level as i32,
                message,
                name: name.into(),
                file: String::new(),
                line: 0,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::pb;
    use crate::viewer::geometry::{FRAME_LOWER, FRAME_UPPER, FRAME_UPPER_ESTIMATE, angle_about_z};
    use crate::viewer::topic::ViewerTopic;

    fn sensor(t: u64, q1: f64, q2: f64) -> Record {
        Record::Sensor(pb::SensorSample {
            host_time_ns: t,
            q1_hall_rad: q1,
            q2_hall_rad: q2,
            ..Default::default()
        })
    }

    fn angle(r: &ViewerRecord, child: &str) -> Option<(f64, u64)> {
        let ViewerMessage::Transforms(ts) = &r.message else {
            return None;
        };
        let t = ts.transforms.iter().find(|t| t.child_frame_id == child)?;
        let stamp = t.timestamp.unwrap();
        Some((
            angle_about_z(t.rotation.as_ref()?),
            u64::from(stamp.sec()) * 1_000_000_000 + u64::from(stamp.nsec()),
        ))
    }

    /// 1 kHz samples give 100 Hz transforms, each from the latest angles, stamped with the log time
    /// of the sample each angle came from.
    #[test]
    fn transforms_at_100_hz_from_the_latest_angles() {
        let g = LegGeometry {
            l1_m: 0.3,
            l2_m: 0.3,
            imu_distance_m: 0.1,
        };
        let offset = 1_700_000_000_000_000_000_i64;
        let mut p = LegPicture::new(g, offset);
        let mut out = Vec::new();
        for k in 0..1000u64 {
            let t = 5_000_000_000 + k * 1_000_000;
            let q1 = 0.001 * k as f64;
            if let Some(v) = p.observe(&Record::Drive(pb::DriveFeedback {
                host_time_ns: t + 300_000,
                q2_opt_rad: -q1,
                ..Default::default()
            })) {
                panic!("a drive record brought {v:?}");
            }
            if let Some(v) = p.observe(&sensor(t, q1, 9.0)) {
                out.push((k, v));
            }
        }
        assert_eq!(out.len(), 100);
        for (k, v) in &out {
            assert_eq!(v.topic(), ViewerTopic::Transforms);
            assert_eq!(k % 10, 0);
            let t = 5_000_000_000 + k * 1_000_000;
            let (q1, s1) = angle(v, FRAME_UPPER).unwrap();
            assert!((q1 - 0.001 * *k as f64).abs() < 1e-12);
            assert_eq!(s1, t + offset as u64);
            // The knee from the optical encoder (the drive record just before), not the Hall's 9.0.
            let (q2, s2) = angle(v, FRAME_LOWER).unwrap();
            assert!((q2 + 0.001 * *k as f64).abs() < 1e-12, "{q2}");
            assert_eq!(s2, t + 300_000 + offset as u64);
            assert!(angle(v, FRAME_UPPER_ESTIMATE).is_none());
        }
    }

    #[test]
    fn the_hall_knee_until_the_drive_reports_and_a_fresh_estimate_only() {
        let g = LegGeometry::of(&leg_estimator::RigConfig::default());
        let mut p = LegPicture::new(g, 0);
        let v = p.observe(&sensor(1_000, 0.2, 0.7)).unwrap();
        assert!((angle(&v, FRAME_LOWER).unwrap().0 - 0.7).abs() < 1e-12);
        let estimate = |t| {
            Record::Estimate(pb::LiveEstimate {
                host_time_ns: t,
                q1_rad: 0.25,
                q2_rad: 0.5,
                ..Default::default()
            })
        };
        // The first estimate redraws the scene with the ghost; later ones bring nothing.
        let scene = p.observe(&estimate(20_000_000)).unwrap();
        let ViewerMessage::Scene(s) = &scene.message else {
            panic!("{scene:?}")
        };
        assert_eq!(s.entities.len(), 6);
        assert!(p.observe(&estimate(20_000_000)).is_none());
        let v = p.observe(&sensor(20_000_000, 0.2, 0.7)).unwrap();
        assert!((angle(&v, FRAME_UPPER_ESTIMATE).unwrap().0 - 0.25).abs() < 1e-12);
        // 200 ms later without a new estimate: no ghost.
        let v = p.observe(&sensor(220_000_000, 0.2, 0.7)).unwrap();
        assert!(angle(&v, FRAME_UPPER_ESTIMATE).is_none());
    }

    #[test]
    fn events_and_faults_become_log_lines() {
        let mut p = LegPicture::new(LegGeometry::of(&leg_estimator::RigConfig::default()), 10);
        let ev = p
            .observe(&crate::convert::event(
                1_000,
                0.0,
                "start",
                "{\"name\":\"x\"}",
            ))
            .unwrap();
        let ViewerMessage::Log(l) = &ev.message else {
            panic!("{ev:?}")
        };
        assert_eq!(l.level, log::Level::Info as i32);
        assert!(l.message.starts_with("start: "), "{}", l.message);
        assert_eq!(l.timestamp.unwrap().nsec(), 1_010);
        let f = p
            .observe(&Record::Fault(pb::Fault {
                host_time_ns: 2_000,
                source: "safety".into(),
                code: 4,
                severity: "fatal".into(),
                message: "knee speed limit".into(),
            }))
            .unwrap();
        let ViewerMessage::Log(l) = &f.message else {
            panic!("{f:?}")
        };
        assert_eq!(l.level, log::Level::Fatal as i32);
        assert!(l.message.contains("knee speed limit"));
        assert!(
            p.observe(&Record::Timing(pb::LoopTiming::default()))
                .is_none()
        );
    }
}
