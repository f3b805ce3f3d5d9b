//! `[watchdogs]` (the daemon's): the control period and the watchdogs' timing.

use serde::{Deserialize, Serialize};

use super::error::InvalidValue;

/// The daemon's cycle period and watchdogs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// Control period [µs] (1000 = 1 kHz).
    pub period_us: u32,
    /// Heartbeat period the drive is told to produce (0x1017) [ms].
    pub heartbeat_period_ms: u16,
    /// No drive heartbeat for this long is a fault [ms].
    pub heartbeat_timeout_ms: u32,
    /// No sensor-board sample for this long is a fault [ms].
    pub sensor_timeout_ms: u32,
    /// A control-thread wake-up later than this is a stall, which ends the experiment [ms].
    pub stall_limit_ms: u32,
    /// Stall limit with the simulated bench in lock-step mode, whose plant waits for the SYNC and so
    /// cannot move during a stall [ms].
    pub lockstep_stall_limit_ms: u32,
    /// The drive's own deadline on set-points (RPDO1 event timer 0x1400:05) [ms]: with no command for
    /// this long the drive faults and removes torque by itself. 0 disables it.
    pub drive_rpdo_timeout_ms: u16,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            period_us: 1000,
            heartbeat_period_ms: 20,
            heartbeat_timeout_ms: 150,
            sensor_timeout_ms: 100,
            stall_limit_ms: 40,
            lockstep_stall_limit_ms: 1000,
            drive_rpdo_timeout_ms: 100,
        }
    }
}

impl WatchdogConfig {
    /// Check `[watchdogs]`: a period of 100…100000 µs, every timeout longer than one period, a
    /// heartbeat at most half its timeout.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        if !(100..=100_000).contains(&self.period_us) {
            return Err(InvalidValue::new(
                "watchdogs.period_us",
                format!("must be 100…100000 µs, got {}", self.period_us),
            ));
        }
        for (key, v) in [
            ("watchdogs.heartbeat_timeout_ms", self.heartbeat_timeout_ms),
            ("watchdogs.sensor_timeout_ms", self.sensor_timeout_ms),
            ("watchdogs.stall_limit_ms", self.stall_limit_ms),
            (
                "watchdogs.lockstep_stall_limit_ms",
                self.lockstep_stall_limit_ms,
            ),
        ] {
            if u64::from(v) * 1000 <= u64::from(self.period_us) {
                return Err(InvalidValue::new(
                    key,
                    format!(
                        "must exceed one control period ({} µs), got {v} ms",
                        self.period_us
                    ),
                ));
            }
        }
        if self.heartbeat_period_ms == 0
            || u32::from(self.heartbeat_period_ms) * 2 > self.heartbeat_timeout_ms
        {
            return Err(InvalidValue::new(
                "watchdogs.heartbeat_period_ms",
                format!(
                    "must be ≥ 1 and at most half of heartbeat_timeout_ms ({}), got {}",
                    self.heartbeat_timeout_ms, self.heartbeat_period_ms
                ),
            ));
        }
        Ok(())
    }

    /// The watchdogs for the simulated bench in lock-step mode. Its plant moves only on SYNC, so a
    /// stall of the host cannot hurt anything: the limits a stall of the whole machine would trip —
    /// the stall limit, the heartbeat timeout and the drive's set-point deadline — are raised to
    /// [`Self::lockstep_stall_limit_ms`] (never lowered). The sensor timeout stays: in lock-step a
    /// sample's age is counted from its SYNC, which a stall does not make older.
    pub fn for_lockstep(&self) -> Self {
        let l = self.lockstep_stall_limit_ms;
        Self {
            stall_limit_ms: l,
            heartbeat_timeout_ms: self.heartbeat_timeout_ms.max(l),
            drive_rpdo_timeout_ms: if self.drive_rpdo_timeout_ms == 0 {
                0
            } else {
                self.drive_rpdo_timeout_ms
                    .max(u16::try_from(l).unwrap_or(u16::MAX))
            },
            ..self.clone()
        }
    }
}
