//! What the control cycle needs from its devices. Every method must return without blocking: the
//! implementations hand frames to I/O tasks through lock-free queues and read the latest values from
//! shared cells.

/// Latest drive feedback (TPDOs, heartbeat, EMCY).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveFeedback {
    /// Knee angle from the optical encoder (0x6064 scaled) [rad].
    pub q2_rad: f64,
    /// Knee speed (0x606C scaled) [rad/s].
    pub qd2_rad_s: f64,
    /// Torque actual (0x6077 scaled to the knee) [N·m].
    pub torque_actual_nm: f64,
    /// Statusword (0x6041).
    pub statusword: u16,
    /// Whether the statusword shows the fault state.
    pub fault: bool,
    /// Age of the last heartbeat [ns].
    pub heartbeat_age_ns: u64,
    /// An EMCY error code received since the previous cycle.
    pub emcy_code: Option<u16>,
    /// Host time the feedback was received [ns, CLOCK_MONOTONIC].
    pub rx_ns: u64,
    /// Position actual 0x6064 as received [counts].
    pub position_counts: i32,
    /// Velocity actual 0x606C as received [drive units].
    pub velocity_raw: i32,
    /// Torque actual 0x6077 as received [‰ of rated torque].
    pub torque_permille: i16,
    /// Knee speed from the change of 0x6064 over the last [`VELOCITY_WINDOW`](crate::devices::rt_links::VELOCITY_WINDOW)
    /// SYNC periods [rad/s]; NaN until that many sets have arrived.
    pub qd2_from_position_rad_s: f64,
    /// Consecutive feedback sets in which 0x606C and the change of 0x6064 disagree beyond the
    /// rig's `[drive]` tolerance (a velocity unit the rig gets wrong).
    pub velocity_mismatch_sets: u32,
}

/// Latest sensor-board sample in SI units (project conventions).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorReading {
    /// Pivot angle, Hall [rad].
    pub q1_hall_rad: f64,
    /// Knee angle, Hall [rad].
    pub q2_hall_rad: f64,
    /// Accelerometer [m/s²].
    pub accel_m_s2: [f64; 3],
    /// Gyroscope [rad/s].
    pub gyro_rad_s: [f64; 3],
    /// Motor current [A].
    pub current_a: f64,
    /// Knee torque from the shunt [N·m].
    pub tau2_nm: f64,
    /// Board sequence number.
    pub seq: u32,
    /// Host receive time [ns, CLOCK_MONOTONIC].
    pub rx_ns: u64,
}

/// Errors of a device link, reported to the cycle (which turns them into a fault).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// The outgoing queue is full or the transport is gone.
    #[error("{0}: transport unavailable")]
    Unavailable(&'static str),
}

/// The knee drive as the cycle sees it.
pub trait DriveLink {
    /// Start a cycle: emit SYNC and return the latest feedback.
    fn sync(&mut self, now_ns: u64) -> DriveFeedback;
    /// This cycle's torque command (RPDO). A link may hold it and send it just before the next SYNC,
    /// at which a synchronous RPDO takes effect anyway (see [`crate::devices::rt_links::RtDrive`]).
    fn send_torque(&mut self, nm: f64) -> Result<(), LinkError>;
    /// Command quick stop (and torque zero), sending any held command first. Called once when a
    /// fault latches.
    fn quick_stop(&mut self) -> Result<(), LinkError>;
    /// Send a held command now (the loop calls this when it ends without a fault).
    fn flush(&mut self) -> Result<(), LinkError> {
        Ok(())
    }
}

/// The sensor board as the cycle sees it.
pub trait SensorLink {
    /// The latest sample, if any has arrived.
    fn latest(&mut self) -> Option<SensorReading>;
}
