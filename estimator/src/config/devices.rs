//! `[devices]` (the daemon's): which device is real and which is simulated, and how the simulated
//! plant follows time.
//!
//! Each setting is an enum with one parse ([`FromStr`]), used both by the rig file (serde reads and
//! writes the same strings through it, so the file stays text and round-trips) and by the daemon's
//! command line (`--drive`, `--board`, `--sim-mode`): one rule everywhere.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::error::InvalidValue;

/// A device setting that does not parse: the message lists what is valid.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct SettingError(String);

/// How the simulated bench follows time (`devices.sim_mode`, `--sim-mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum SimMode {
    /// `lockstep`: one plant step per SYNC, with the torque of the last set-point (deterministic).
    #[default]
    LockStep,
    /// `realtime`: the plant follows the wall clock, stalls included.
    RealTime,
}

impl SimMode {
    /// The spelling in the rig file and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::LockStep => "lockstep",
            Self::RealTime => "realtime",
        }
    }
}

impl FromStr for SimMode {
    type Err = SettingError;

    /// `lockstep` or `realtime`, nothing else.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "lockstep" => Ok(Self::LockStep),
            "realtime" => Ok(Self::RealTime),
            _ => Err(SettingError(format!(
                "must be \"lockstep\" or \"realtime\", got {s:?}"
            ))),
        }
    }
}

impl fmt::Display for SimMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The knee drive (`devices.drive`, `--drive`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum DriveSetting {
    /// `sim`: the simulated drive behind SLCAN on a pseudo-terminal.
    Sim,
    /// `sim-virtual`: the simulated drive on the in-process virtual CAN bus.
    SimVirtual,
    /// A real drive on this CAN link, as a CAN spec (`slcan:/dev/ttyACM0@115200`, `socketcan:can0`,
    /// `virtual:NAME`). The spec's own syntax is checked by `leg_drivers::can::CanSpec`'s `FromStr`
    /// (the physics crate does not depend on the drivers), when the daemon picks its devices.
    Can(String),
}

impl FromStr for DriveSetting {
    type Err = SettingError;

    /// `sim`, `sim-virtual`, or any other text as a CAN spec.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "sim" => Self::Sim,
            "sim-virtual" => Self::SimVirtual,
            spec => Self::Can(spec.to_string()),
        })
    }
}

impl fmt::Display for DriveSetting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sim => f.write_str("sim"),
            Self::SimVirtual => f.write_str("sim-virtual"),
            Self::Can(spec) => f.write_str(spec),
        }
    }
}

/// The sensor board (`devices.board`, `--board`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum BoardSetting {
    /// `sim`: the simulated board on a pseudo-terminal.
    Sim,
    /// A real board on this serial port.
    Serial(PathBuf),
}

impl FromStr for BoardSetting {
    type Err = SettingError;

    /// `sim`, or any other non-empty text as a serial port path.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sim" => Ok(Self::Sim),
            "" => Err(SettingError(
                "must be \"sim\" or a serial port path, got an empty string".into(),
            )),
            path => Ok(Self::Serial(PathBuf::from(path))),
        }
    }
}

impl fmt::Display for BoardSetting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Sim => f.write_str("sim"),
            Self::Serial(path) => write!(f, "{}", path.display()),
        }
    }
}

/// The serde side of each setting: read through its [`FromStr`], written as its [`fmt::Display`].
macro_rules! string_setting {
    ($($t:ty),*) => {$(
        impl TryFrom<String> for $t {
            type Error = SettingError;
            fn try_from(s: String) -> Result<Self, Self::Error> {
                s.parse()
            }
        }
        impl From<$t> for String {
            fn from(v: $t) -> String {
                v.to_string()
            }
        }
    )*};
}
string_setting!(SimMode, DriveSetting, BoardSetting);

/// Which device is real and which is simulated, chosen one at a time so a lab can commission the
/// drive and the sensor board separately.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DevicesConfig {
    /// The knee drive: `"sim"` (the simulated drive behind SLCAN on a pseudo-terminal), `"sim-virtual"`
    /// (the simulated drive on the in-process virtual bus), or a CAN spec (`slcan:/dev/ttyACM0@115200`,
    /// `socketcan:can0`, `virtual:NAME`).
    pub drive: DriveSetting,
    /// CANopen node id of the drive.
    pub drive_node: u8,
    /// The sensor board: `"sim"` (the simulated board on a pseudo-terminal) or a serial port path.
    pub board: BoardSetting,
    /// Baud rate of the sensor board's serial port.
    pub board_baud: u32,
    /// How the simulated bench follows time: `"lockstep"` (one plant step per SYNC, deterministic) or
    /// `"realtime"` (the plant follows the wall clock, stalls included).
    pub sim_mode: SimMode,
}

impl Default for DevicesConfig {
    fn default() -> Self {
        Self {
            drive: DriveSetting::Sim,
            drive_node: 1,
            board: BoardSetting::Sim,
            board_baud: 921_600,
            sim_mode: SimMode::LockStep,
        }
    }
}

impl DevicesConfig {
    /// Check `[devices]` beyond what parsing its settings checks: the drive's node id is a CANopen
    /// one.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        if !(1..=127).contains(&self.drive_node) {
            return Err(InvalidValue::new(
                "devices.drive_node",
                format!("must be a CANopen node id 1…127, got {}", self.drive_node),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_parse_and_print_the_same_strings() {
        for s in ["lockstep", "realtime"] {
            assert_eq!(s.parse::<SimMode>().unwrap().to_string(), s);
        }
        for s in [
            "sim",
            "sim-virtual",
            "slcan:/dev/ttyACM0@115200",
            "socketcan:can0",
        ] {
            assert_eq!(s.parse::<DriveSetting>().unwrap().to_string(), s);
        }
        for s in ["sim", "/dev/ttyACM1"] {
            assert_eq!(s.parse::<BoardSetting>().unwrap().to_string(), s);
        }
    }

    #[test]
    fn only_the_valid_spellings_are_accepted() {
        for s in ["lock-step", "real-time", "LockStep", ""] {
            let e = s.parse::<SimMode>().unwrap_err().to_string();
            assert!(e.contains("\"lockstep\" or \"realtime\""), "{e}");
        }
        assert!("".parse::<BoardSetting>().is_err());
    }
}
