//! `[devices]` (the daemon's): which device is real and which is simulated.

use serde::{Deserialize, Serialize};

use super::InvalidValue;

/// Which device is real and which is simulated, chosen one at a time so a lab can commission the
/// drive and the sensor board separately.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DevicesConfig {
    /// The knee drive: `"sim"` (the simulated drive behind SLCAN on a pseudo-terminal), `"sim-virtual"`
    /// (the simulated drive on the in-process virtual bus), or a CAN spec (`slcan:/dev/ttyACM0@115200`,
    /// `socketcan:can0`, `virtual:NAME`).
    pub drive: String,
    /// CANopen node id of the drive.
    pub drive_node: u8,
    /// The sensor board: `"sim"` (the simulated board on a pseudo-terminal) or a serial port path.
    pub board: String,
    /// Baud rate of the sensor board's serial port.
    pub board_baud: u32,
    /// How the simulated bench follows time: `"lockstep"` (one plant step per SYNC, deterministic) or
    /// `"realtime"` (the plant follows the wall clock, stalls included).
    pub sim_mode: String,
}

impl Default for DevicesConfig {
    fn default() -> Self {
        Self {
            drive: "sim".into(),
            drive_node: 1,
            board: "sim".into(),
            board_baud: 921_600,
            sim_mode: "lockstep".into(),
        }
    }
}

impl DevicesConfig {
    /// Check `[devices]`: the simulated plant's timing is `lockstep` or `realtime`, the drive's
    /// node id a CANopen one.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        if !matches!(self.sim_mode.as_str(), "lockstep" | "realtime") {
            return Err(InvalidValue::new(
                "devices.sim_mode",
                format!(
                    "must be \"lockstep\" or \"realtime\", got {:?}",
                    self.sim_mode
                ),
            ));
        }
        if !(1..=127).contains(&self.drive_node) {
            return Err(InvalidValue::new(
                "devices.drive_node",
                format!("must be a CANopen node id 1…127, got {}", self.drive_node),
            ));
        }
        Ok(())
    }
}
