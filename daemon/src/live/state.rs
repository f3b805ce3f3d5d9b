//! The live-state record published every control cycle, and its shared-memory layout.
//!
//! [`LiveState`] is `#[repr(C)]`, `Copy`, contains no pointers and has no implicit padding, so C, C++ and
//! Python (ctypes) read it directly from iceoryx2's shared memory. Its iceoryx2 type name is
//! [`LIVE_STATE_TYPE_NAME`]; a subscriber whose type name, size or alignment differ is refused by iceoryx2
//! when it opens the service. The layout is documented field by field in `docs/live-state.md` and
//! asserted by the tests at the bottom of this file.

use iceoryx2::prelude::ZeroCopySend;

/// Layout version stored in [`LiveState::version`]. Bump it (and the type name) on any layout change.
pub const LIVE_STATE_VERSION: u32 = 1;

/// The iceoryx2 type name of [`LiveState`]; must equal the `type_name` attribute below.
pub const LIVE_STATE_TYPE_NAME: &str = "leg::LiveState::v1";

/// One control cycle's state, as published on the live-state service.
///
/// Units are SI (rad, rad/s, m/s², A, N·m, ns). Angles follow the project's conventions: q1 from the
/// downward vertical, q2 of link 2 relative to link 1, both positive counter-clockwise about +z.
/// Values a cycle does not have (e.g. a sensor that has not reported yet) are NaN.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("leg::LiveState::v1")]
#[repr(C)]
pub struct LiveState {
    /// Layout version, [`LIVE_STATE_VERSION`].
    pub version: u32,
    /// `size_of::<LiveState>()` in bytes, so a reader can check it mirrors the right layout.
    pub size: u32,
    /// CLOCK_MONOTONIC time of the cycle (its SYNC), ns.
    pub time_ns: u64,
    /// Control-cycle counter since the daemon started (0-based; skipped cycles are not counted twice).
    pub cycle: u64,
    /// Knee angle from the motor's optical encoder, rad.
    pub q2_optical: f64,
    /// Pivot angle from the Hall encoder (benchmark only), rad.
    pub q1_hall: f64,
    /// Knee angle from the Hall encoder (benchmark only), rad.
    pub q2_hall: f64,
    /// IMU proper acceleration in the sensor frame (x_s, y_s, z_s), m/s².
    pub accel: [f64; 3],
    /// IMU angular rate in the sensor frame (x_s, y_s, z_s), rad/s.
    pub gyro: [f64; 3],
    /// Motor current from the shunt monitor, A.
    pub motor_current: f64,
    /// Knee torque measured (current × torque constant × gear ratio), N·m.
    pub knee_torque_measured: f64,
    /// Knee torque commanded this cycle (after the software clamp), N·m.
    pub knee_torque_commanded: f64,
    /// Experiment phase, an [`ExperimentPhase`] value.
    pub phase: u32,
    /// Active faults, a bitwise OR of the [`fault`] constants (0 = no fault).
    pub fault_flags: u32,
    /// Online estimate of q1, rad (valid only when `estimate_valid` is 1).
    pub estimate_q1: f64,
    /// Online estimate of q2, rad.
    pub estimate_q2: f64,
    /// Online estimate of q̇1, rad/s.
    pub estimate_dq1: f64,
    /// Online estimate of q̇2, rad/s.
    pub estimate_dq2: f64,
    /// 1 when the `estimate_*` fields hold an estimate, 0 otherwise.
    pub estimate_valid: u32,
    /// Reserved, 0.
    pub reserved0: u32,
    /// CLOCK_MONOTONIC time just before the sample was handed to iceoryx2, ns (set by
    /// [`LivePublisher::publish`](super::LivePublisher::publish)); `now − publish_time_ns` is the
    /// transport latency a subscriber sees.
    pub publish_time_ns: u64,
    /// Reserved for later versions, 0.
    pub reserved: [u64; 4],
}

impl Default for LiveState {
    fn default() -> Self {
        Self {
            version: LIVE_STATE_VERSION,
            size: core::mem::size_of::<LiveState>() as u32,
            time_ns: 0,
            cycle: 0,
            q2_optical: f64::NAN,
            q1_hall: f64::NAN,
            q2_hall: f64::NAN,
            accel: [f64::NAN; 3],
            gyro: [f64::NAN; 3],
            motor_current: f64::NAN,
            knee_torque_measured: f64::NAN,
            knee_torque_commanded: 0.0,
            phase: ExperimentPhase::Idle as u32,
            fault_flags: 0,
            estimate_q1: f64::NAN,
            estimate_q2: f64::NAN,
            estimate_dq1: f64::NAN,
            estimate_dq2: f64::NAN,
            estimate_valid: 0,
            reserved0: 0,
            publish_time_ns: 0,
            reserved: [0; 4],
        }
    }
}

impl LiveState {
    /// The experiment phase, or `None` for a value this build does not know.
    pub fn experiment_phase(&self) -> Option<ExperimentPhase> {
        ExperimentPhase::from_u32(self.phase)
    }

    /// The record as JSON (NaN becomes `null`; phase and faults are given as numbers and names).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "version": self.version,
            "size": self.size,
            "time_ns": self.time_ns,
            "cycle": self.cycle,
            "q2_optical": self.q2_optical,
            "q1_hall": self.q1_hall,
            "q2_hall": self.q2_hall,
            "accel": self.accel,
            "gyro": self.gyro,
            "motor_current": self.motor_current,
            "knee_torque_measured": self.knee_torque_measured,
            "knee_torque_commanded": self.knee_torque_commanded,
            "phase": self.phase,
            "phase_name": self.experiment_phase().map(ExperimentPhase::name),
            "fault_flags": self.fault_flags,
            "faults": fault::names(self.fault_flags),
            "estimate_q1": self.estimate_q1,
            "estimate_q2": self.estimate_q2,
            "estimate_dq1": self.estimate_dq1,
            "estimate_dq2": self.estimate_dq2,
            "estimate_valid": self.estimate_valid,
            "publish_time_ns": self.publish_time_ns,
        })
    }

    /// `true` when the record's version and size match this build's layout.
    pub fn is_compatible(&self) -> bool {
        self.version == LIVE_STATE_VERSION
            && self.size as usize == core::mem::size_of::<LiveState>()
    }
}

/// Experiment phase carried in [`LiveState::phase`] (a `u32` on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ExperimentPhase {
    /// No experiment; torque zero.
    Idle = 0,
    /// Pre-motion checks (simulation against the rig limits, drive enable).
    Preparing = 1,
    /// Excitation ramping in.
    RampIn = 2,
    /// Identification segment.
    Identification = 3,
    /// Validation segment.
    Validation = 4,
    /// Excitation ramping out.
    RampOut = 5,
    /// Experiment finished normally; torque zero.
    Finished = 6,
    /// Experiment ended by a fault or a stop request; torque zero, quick stop.
    Aborted = 7,
}

impl ExperimentPhase {
    /// All phases, in wire order.
    pub const ALL: [ExperimentPhase; 8] = [
        Self::Idle,
        Self::Preparing,
        Self::RampIn,
        Self::Identification,
        Self::Validation,
        Self::RampOut,
        Self::Finished,
        Self::Aborted,
    ];

    /// The phase with wire value `v`, if any.
    pub fn from_u32(v: u32) -> Option<Self> {
        Self::ALL.get(v as usize).copied()
    }

    /// A short lower-case name (used by `leg watch` and the JSON output).
    pub fn name(self) -> &'static str {
        match self {
            Self::Idle => "idle",
            Self::Preparing => "preparing",
            Self::RampIn => "ramp_in",
            Self::Identification => "identification",
            Self::Validation => "validation",
            Self::RampOut => "ramp_out",
            Self::Finished => "finished",
            Self::Aborted => "aborted",
        }
    }
}

/// Bits of [`LiveState::fault_flags`] and [`LiveEvent::fault_flags`](super::LiveEvent::fault_flags).
pub mod fault {
    /// Commanded knee torque hit the software clamp.
    pub const TORQUE_LIMIT: u32 = 1 << 0;
    /// Knee angle outside its limits (optical or Hall).
    pub const KNEE_ANGLE_LIMIT: u32 = 1 << 1;
    /// Knee speed outside its limit.
    pub const KNEE_SPEED_LIMIT: u32 = 1 << 2;
    /// Drive heartbeat timed out.
    pub const DRIVE_HEARTBEAT: u32 = 1 << 3;
    /// Sensor-board stream timed out or its port closed.
    pub const SENSOR_TIMEOUT: u32 = 1 << 4;
    /// The drive sent an EMCY.
    pub const DRIVE_EMCY: u32 = 1 << 5;
    /// Malformed data on the sensor-board line.
    pub const SENSOR_PROTOCOL: u32 = 1 << 6;
    /// The control thread stalled longer than the configured limit.
    pub const CYCLE_STALL: u32 = 1 << 7;
    /// Stopped by SIGINT/SIGTERM or `leg stop`.
    pub const STOP_REQUEST: u32 = 1 << 8;
    /// The drive reported a fault state (CiA 402 statusword).
    pub const DRIVE_FAULT: u32 = 1 << 9;
    /// The drive's feedback (TPDOs) stopped arriving.
    pub const DRIVE_FEEDBACK: u32 = 1 << 10;
    /// The recording could not be written (disk full, a file-size limit, an I/O error).
    pub const RECORDING: u32 = 1 << 11;
    /// The drive's velocity disagrees with the change of its position (a wrong `[drive]` unit).
    pub const VELOCITY_UNIT: u32 = 1 << 12;
    /// Any other fault; the event record's text says which.
    pub const OTHER: u32 = 1 << 31;

    /// Names of the known bits, for display.
    pub const NAMES: [(u32, &str); 14] = [
        (TORQUE_LIMIT, "torque_limit"),
        (KNEE_ANGLE_LIMIT, "knee_angle_limit"),
        (KNEE_SPEED_LIMIT, "knee_speed_limit"),
        (DRIVE_HEARTBEAT, "drive_heartbeat"),
        (SENSOR_TIMEOUT, "sensor_timeout"),
        (DRIVE_EMCY, "drive_emcy"),
        (SENSOR_PROTOCOL, "sensor_protocol"),
        (CYCLE_STALL, "cycle_stall"),
        (STOP_REQUEST, "stop_request"),
        (DRIVE_FAULT, "drive_fault"),
        (DRIVE_FEEDBACK, "drive_feedback"),
        (RECORDING, "recording"),
        (VELOCITY_UNIT, "velocity_unit"),
        (OTHER, "other"),
    ];

    /// Names of the bits set in `flags`; unknown bits appear as `bitN`.
    pub fn names(flags: u32) -> Vec<String> {
        (0..32)
            .map(|b| 1u32 << b)
            .filter(|bit| flags & bit != 0)
            .map(|bit| {
                NAMES
                    .iter()
                    .find(|(b, _)| *b == bit)
                    .map(|(_, n)| (*n).to_string())
                    .unwrap_or_else(|| format!("bit{}", bit.trailing_zeros()))
            })
            .collect()
    }
}

/// The byte offset, size and unit of every [`LiveState`] field, in declaration order. This is the table
/// `docs/live-state.md` documents; `leg live-demo --print-layout` prints it so readers in other languages
/// can check their mirror of the struct.
pub fn live_state_layout() -> Vec<FieldLayout> {
    use core::mem::{offset_of, size_of};
    macro_rules! f {
        ($name:ident, $ty:expr, $unit:expr) => {
            FieldLayout {
                name: stringify!($name),
                offset: offset_of!(LiveState, $name),
                size: {
                    let s = LiveState::default();
                    size_of_val(&s.$name)
                },
                c_type: $ty,
                unit: $unit,
            }
        };
    }
    let _ = size_of::<LiveState>();
    vec![
        f!(version, "uint32_t", "-"),
        f!(size, "uint32_t", "bytes"),
        f!(time_ns, "uint64_t", "ns"),
        f!(cycle, "uint64_t", "-"),
        f!(q2_optical, "double", "rad"),
        f!(q1_hall, "double", "rad"),
        f!(q2_hall, "double", "rad"),
        f!(accel, "double[3]", "m/s^2"),
        f!(gyro, "double[3]", "rad/s"),
        f!(motor_current, "double", "A"),
        f!(knee_torque_measured, "double", "N*m"),
        f!(knee_torque_commanded, "double", "N*m"),
        f!(phase, "uint32_t", "enum"),
        f!(fault_flags, "uint32_t", "bitfield"),
        f!(estimate_q1, "double", "rad"),
        f!(estimate_q2, "double", "rad"),
        f!(estimate_dq1, "double", "rad/s"),
        f!(estimate_dq2, "double", "rad/s"),
        f!(estimate_valid, "uint32_t", "bool"),
        f!(reserved0, "uint32_t", "-"),
        f!(publish_time_ns, "uint64_t", "ns"),
        f!(reserved, "uint64_t[4]", "-"),
    ]
}

/// Offset, size and unit of one field of a shared-memory record.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct FieldLayout {
    /// Field name (same in Rust, C and the Python example).
    pub name: &'static str,
    /// Byte offset from the start of the record.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// The C type to declare it with.
    pub c_type: &'static str,
    /// Unit.
    pub unit: &'static str,
}

/// `size_of::<LiveState>()`, fixed by the documented layout.
pub const LIVE_STATE_SIZE: usize = 208;
const _: () = assert!(core::mem::size_of::<LiveState>() == LIVE_STATE_SIZE);
const _: () = assert!(core::mem::align_of::<LiveState>() == 8);

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::ZeroCopySend;

    #[test]
    fn layout_is_dense_and_matches_the_documented_offsets() {
        let layout = live_state_layout();
        // No implicit padding: each field starts where the previous ended, and they fill the struct.
        let mut end = 0;
        for f in &layout {
            assert_eq!(f.offset, end, "padding before field {}", f.name);
            end = f.offset + f.size;
        }
        assert_eq!(end, core::mem::size_of::<LiveState>());
        let at = |n: &str| layout.iter().find(|f| f.name == n).map(|f| f.offset);
        // The offsets the docs and the Python example promise.
        assert_eq!(at("time_ns"), Some(8));
        assert_eq!(at("accel"), Some(48));
        assert_eq!(at("gyro"), Some(72));
        assert_eq!(at("phase"), Some(120));
        assert_eq!(at("fault_flags"), Some(124));
        assert_eq!(at("estimate_valid"), Some(160));
        assert_eq!(at("publish_time_ns"), Some(168));
    }

    #[test]
    fn type_name_is_the_stable_versioned_name() {
        // SAFETY: `type_name` is unsafe only because implementors must keep it unique; we just read it.
        let name = unsafe { LiveState::type_name() };
        assert_eq!(name, LIVE_STATE_TYPE_NAME);
        assert!(name.ends_with(&format!("v{LIVE_STATE_VERSION}")));
    }

    #[test]
    fn default_is_compatible_and_phase_round_trips() {
        let s = LiveState::default();
        assert!(s.is_compatible());
        for p in ExperimentPhase::ALL {
            assert_eq!(ExperimentPhase::from_u32(p as u32), Some(p));
        }
        assert_eq!(ExperimentPhase::from_u32(99), None);
    }

    #[test]
    fn fault_names_list_set_bits_and_unknown_bits() {
        let names = fault::names(fault::DRIVE_EMCY | fault::CYCLE_STALL | (1 << 20));
        assert_eq!(names, vec!["drive_emcy", "cycle_stall", "bit20"]);
        assert!(fault::names(0).is_empty());
    }
}
