//! The leg as a viewer sees it: a frame tree from the joint angles, and the links drawn in it.
//!
//! Frames (the project's conventions, docs/conventions.md, mapped into a z-up viewer):
//!
//! * `world` — the viewer's frame, z up.
//! * `pivot` — the plane of motion: x horizontal, y up, z the pivot axis; `world` → `pivot` is a
//!   fixed +90° turn about x, so the plane's y (up) is the viewer's z.
//! * `upper` — link 1: `pivot` turned by q1 about z. Link 1 runs from its origin along −y to the knee.
//! * `lower` — link 2: at (0, −l1, 0) in `upper`, turned by q2 about z; it runs along −y.
//! * `imu` — the IMU on link 1, at (0, −l_s, 0) in `upper` with `upper`'s axes (its x_s and y_s).
//! * `upper_estimate`, `lower_estimate` — the same from the online estimate of (q1, q2), when a
//!   session runs one.
//!
//! q1 = 0 hangs straight down; a positive q1 swings the knee towards +x.

use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, FrameTransforms, LinePrimitive, Point3, Pose, Quaternion,
    SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive,
};
use leg_estimator::RigConfig;

/// The viewer's frame.
pub const FRAME_WORLD: &str = "world";
/// The plane of motion, origin at the pivot.
pub const FRAME_PIVOT: &str = "pivot";
/// Link 1 (measured q1: the Hall encoder).
pub const FRAME_UPPER: &str = "upper";
/// Link 2 (measured q2: the motor's optical encoder).
pub const FRAME_LOWER: &str = "lower";
/// The IMU on link 1.
pub const FRAME_IMU: &str = "imu";
/// Link 1 at the online estimate of q1.
pub const FRAME_UPPER_ESTIMATE: &str = "upper_estimate";
/// Link 2 at the online estimate of (q1, q2).
pub const FRAME_LOWER_ESTIMATE: &str = "lower_estimate";

/// What the drawing needs of the rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegGeometry {
    /// Pivot to knee [m].
    pub l1_m: f64,
    /// Knee to foot [m].
    pub l2_m: f64,
    /// Pivot to IMU along link 1 [m].
    pub imu_distance_m: f64,
}

impl LegGeometry {
    /// The geometry of a rig.
    pub fn of(rig: &RigConfig) -> Self {
        Self {
            l1_m: rig.leg.l1_m,
            l2_m: rig.leg.l2_m,
            imu_distance_m: rig.sensors.imu.distance_m,
        }
    }

    /// The frames of the measured leg at (q1, q2), with `estimate` = (q1, q2) of the online
    /// estimate when there is one. `stamp_q1` and `stamp_q2` are the times [ns, log-time base] of
    /// the samples each angle came from; the fixed frames carry `stamp_q1`.
    pub fn transforms(
        &self,
        (q1, stamp_q1): (f64, u64),
        (q2, stamp_q2): (f64, u64),
        estimate: Option<((f64, f64), u64)>,
    ) -> FrameTransforms {
        let mut transforms = Vec::with_capacity(7);
        let half = std::f64::consts::FRAC_1_SQRT_2;
        transforms.push(frame(
            stamp_q1,
            FRAME_WORLD,
            FRAME_PIVOT,
            [0.0; 3],
            Quaternion {
                x: half,
                y: 0.0,
                z: 0.0,
                w: half,
            },
        ));
        transforms.push(frame(
            stamp_q1,
            FRAME_PIVOT,
            FRAME_UPPER,
            [0.0; 3],
            about_z(q1),
        ));
        transforms.push(frame(
            stamp_q2,
            FRAME_UPPER,
            FRAME_LOWER,
            [0.0, -self.l1_m, 0.0],
            about_z(q2),
        ));
        transforms.push(frame(
            stamp_q1,
            FRAME_UPPER,
            FRAME_IMU,
            [0.0, -self.imu_distance_m, 0.0],
            about_z(0.0),
        ));
        if let Some(((e1, e2), stamp)) = estimate {
            transforms.push(frame(
                stamp,
                FRAME_PIVOT,
                FRAME_UPPER_ESTIMATE,
                [0.0; 3],
                about_z(e1),
            ));
            transforms.push(frame(
                stamp,
                FRAME_UPPER_ESTIMATE,
                FRAME_LOWER_ESTIMATE,
                [0.0, -self.l1_m, 0.0],
                about_z(e2),
            ));
        }
        FrameTransforms { transforms }
    }

    /// The drawing: the platform, both links with their joints, the IMU, and (`with_estimate`) the
    /// estimated leg as a translucent ghost. Every entity is locked to its frame and lives until
    /// replaced.
    pub fn scene(&self, stamp: u64, with_estimate: bool) -> SceneUpdate {
        const MEASURED: Color = rgba(0.16, 0.47, 0.85, 1.0);
        const LOWER: Color = rgba(0.95, 0.55, 0.12, 1.0);
        const GHOST: Color = rgba(0.55, 0.55, 0.55, 0.45);
        let joint = (0.25 * self.l1_m.min(self.l2_m)).clamp(0.005, 0.05);
        let link = |frame_id: &str, id: &str, length: f64, color: Color| {
            let mut e = entity(stamp, frame_id, id);
            e.lines.push(LinePrimitive {
                r#type: line_primitive::Type::LineStrip as i32,
                pose: Some(pose([0.0; 3])),
                thickness: joint * 0.6,
                scale_invariant: false,
                points: vec![point(0.0, 0.0), point(0.0, -length)],
                color: Some(color),
                colors: Vec::new(),
                indices: Vec::new(),
            });
            e.spheres.push(SpherePrimitive {
                pose: Some(pose([0.0; 3])),
                size: Some(uniform(joint)),
                color: Some(color),
            });
            e
        };
        let mut platform = entity(stamp, FRAME_PIVOT, "platform");
        platform.cubes.push(CubePrimitive {
            pose: Some(pose([0.0, joint, 0.0])),
            size: Some(Vector3 {
                x: 2.0 * (self.l1_m + self.l2_m) * 0.4,
                y: joint,
                z: joint,
            }),
            color: Some(rgba(0.3, 0.3, 0.3, 1.0)),
        });
        let mut imu = entity(stamp, FRAME_IMU, "imu");
        imu.cubes.push(CubePrimitive {
            pose: Some(pose([0.0; 3])),
            size: Some(uniform(joint * 0.8)),
            color: Some(rgba(0.2, 0.7, 0.3, 1.0)),
        });
        let mut entities = vec![
            platform,
            link(FRAME_UPPER, "link1", self.l1_m, MEASURED),
            link(FRAME_LOWER, "link2", self.l2_m, LOWER),
            imu,
        ];
        if with_estimate {
            entities.push(link(
                FRAME_UPPER_ESTIMATE,
                "link1_estimate",
                self.l1_m,
                GHOST,
            ));
            entities.push(link(
                FRAME_LOWER_ESTIMATE,
                "link2_estimate",
                self.l2_m,
                GHOST,
            ));
        }
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }
}

/// The rotation angle about z of a quaternion that turns about z only (what [`about_z`] makes):
/// how a reader gets a joint angle back from a transform.
pub fn angle_about_z(q: &Quaternion) -> f64 {
    2.0 * q.z.atan2(q.w)
}

/// A log-time stamp [ns since the Unix epoch] as a protobuf timestamp.
pub fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

fn about_z(theta: f64) -> Quaternion {
    let (s, c) = (0.5 * theta).sin_cos();
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    }
}

fn frame(
    stamp: u64,
    parent: &str,
    child: &str,
    t: [f64; 3],
    rotation: Quaternion,
) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(stamp)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: Some(Vector3 {
            x: t[0],
            y: t[1],
            z: t[2],
        }),
        rotation: Some(rotation),
    }
}

fn entity(stamp: u64, frame_id: &str, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(stamp)),
        frame_id: frame_id.into(),
        id: id.into(),
        lifetime: None,
        frame_locked: true,
        ..SceneEntity::default()
    }
}

fn pose(p: [f64; 3]) -> Pose {
    Pose {
        position: Some(Vector3 {
            x: p[0],
            y: p[1],
            z: p[2],
        }),
        orientation: Some(about_z(0.0)),
    }
}

fn point(x: f64, y: f64) -> Point3 {
    Point3 { x, y, z: 0.0 }
}

fn uniform(s: f64) -> Vector3 {
    Vector3 { x: s, y: s, z: s }
}

const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Apply a transform to a point (child → parent).
    fn apply(t: &FrameTransform, p: [f64; 3]) -> [f64; 3] {
        let q = t.rotation.unwrap();
        let (x, y, z, w) = (q.x, q.y, q.z, q.w);
        // Rotation matrix of a unit quaternion.
        let r = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        let tr = t.translation.unwrap();
        let mut out = [tr.x, tr.y, tr.z];
        for (i, o) in out.iter_mut().enumerate() {
            *o += r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2];
        }
        out
    }

    fn find<'a>(ts: &'a FrameTransforms, child: &str) -> &'a FrameTransform {
        ts.transforms
            .iter()
            .find(|t| t.child_frame_id == child)
            .unwrap()
    }

    /// The foot and the IMU land where the project's kinematics put them, in the plane and in the
    /// z-up viewer.
    #[test]
    fn frames_put_the_foot_and_the_imu_where_the_kinematics_do() {
        let g = LegGeometry {
            l1_m: 0.3,
            l2_m: 0.25,
            imu_distance_m: 0.12,
        };
        for &(q1, q2) in &[(0.0, 0.0), (0.4, -0.9), (-1.2, 2.0), (3.0, 0.5)] {
            let ts = g.transforms((q1, 1), (q2, 2), Some(((q1, q2), 3)));
            // Foot in the plane: l1 (sin q1, −cos q1) + l2 (sin(q1+q2), −cos(q1+q2)).
            let lower = apply(find(&ts, FRAME_LOWER), [0.0, -g.l2_m, 0.0]);
            let foot = apply(find(&ts, FRAME_UPPER), lower);
            let want = [
                g.l1_m * q1.sin() + g.l2_m * (q1 + q2).sin(),
                -g.l1_m * q1.cos() - g.l2_m * (q1 + q2).cos(),
            ];
            assert!((foot[0] - want[0]).abs() < 1e-12 && (foot[1] - want[1]).abs() < 1e-12);
            assert!(foot[2].abs() < 1e-12);
            // The IMU at l_s (sin q1, −cos q1), its x axis the way it moves when q1 grows.
            let imu = apply(
                find(&ts, FRAME_UPPER),
                apply(find(&ts, FRAME_IMU), [0.0; 3]),
            );
            assert!((imu[0] - g.imu_distance_m * q1.sin()).abs() < 1e-12);
            assert!((imu[1] + g.imu_distance_m * q1.cos()).abs() < 1e-12);
            // In the viewer the plane's y is up (z), and hanging means below the pivot.
            let world = apply(find(&ts, FRAME_PIVOT), foot);
            assert!((world[2] - want[1]).abs() < 1e-12 && (world[0] - want[0]).abs() < 1e-12);
            // The angles come back from the quaternions.
            let back1 = angle_about_z(find(&ts, FRAME_UPPER).rotation.as_ref().unwrap());
            let back2 = angle_about_z(find(&ts, FRAME_LOWER).rotation.as_ref().unwrap());
            assert!((back1 - q1).abs() < 1e-12 && (back2 - q2).abs() < 1e-12);
            assert_eq!(ts.transforms.len(), 6);
        }
        assert_eq!(g.transforms((0.0, 0), (0.0, 0), None).transforms.len(), 4);
    }

    #[test]
    fn the_scene_draws_in_frames_the_transforms_define() {
        let g = LegGeometry::of(&RigConfig::default());
        let ts = g.transforms((0.1, 0), (0.2, 0), Some(((0.1, 0.2), 0)));
        let frames: Vec<&str> = ts
            .transforms
            .iter()
            .map(|t| t.child_frame_id.as_str())
            .chain([FRAME_WORLD])
            .collect();
        assert_eq!(g.scene(5, false).entities.len(), 4);
        let scene = g.scene(5, true);
        assert_eq!(scene.entities.len(), 6);
        for e in &scene.entities {
            assert!(frames.contains(&e.frame_id.as_str()), "{}", e.frame_id);
            assert!(e.frame_locked);
        }
    }

    #[test]
    fn timestamps_split_seconds_and_nanoseconds() {
        let t = timestamp(1_766_500_000_123_456_789);
        assert_eq!((t.sec(), t.nsec()), (1_766_500_000, 123_456_789));
    }
}
