//! SDO abort codes (CiA 301, table 22) and their meanings.

use std::fmt;

/// An SDO abort code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct AbortCode(pub u32);

impl AbortCode {
    /// Toggle bit not alternated.
    pub const TOGGLE_BIT: Self = Self(0x0503_0000);
    /// SDO protocol timed out.
    pub const TIMEOUT: Self = Self(0x0504_0000);
    /// Client/server command specifier not valid or unknown.
    pub const BAD_COMMAND: Self = Self(0x0504_0001);
    /// Out of memory.
    pub const OUT_OF_MEMORY: Self = Self(0x0504_0005);
    /// Unsupported access to an object.
    pub const UNSUPPORTED_ACCESS: Self = Self(0x0601_0000);
    /// Attempt to read a write-only object.
    pub const WRITE_ONLY: Self = Self(0x0601_0001);
    /// Attempt to write a read-only object.
    pub const READ_ONLY: Self = Self(0x0601_0002);
    /// Object does not exist in the object dictionary.
    pub const NO_OBJECT: Self = Self(0x0602_0000);
    /// Object cannot be mapped to the PDO.
    pub const NOT_MAPPABLE: Self = Self(0x0604_0041);
    /// Number and length of mapped objects would exceed the PDO length.
    pub const PDO_TOO_LONG: Self = Self(0x0604_0042);
    /// General parameter incompatibility.
    pub const PARAM_INCOMPATIBLE: Self = Self(0x0604_0043);
    /// Data type does not match, length of service parameter does not match.
    pub const LENGTH_MISMATCH: Self = Self(0x0607_0010);
    /// Data type does not match, length of service parameter too high.
    pub const LENGTH_TOO_HIGH: Self = Self(0x0607_0012);
    /// Data type does not match, length of service parameter too low.
    pub const LENGTH_TOO_LOW: Self = Self(0x0607_0013);
    /// Sub-index does not exist.
    pub const NO_SUBINDEX: Self = Self(0x0609_0011);
    /// Invalid value for parameter (download only).
    pub const INVALID_VALUE: Self = Self(0x0609_0030);
    /// Value of parameter written too high.
    pub const VALUE_TOO_HIGH: Self = Self(0x0609_0031);
    /// Value of parameter written too low.
    pub const VALUE_TOO_LOW: Self = Self(0x0609_0032);
    /// General error.
    pub const GENERAL: Self = Self(0x0800_0000);
    /// Data cannot be transferred or stored to the application.
    pub const CANNOT_TRANSFER: Self = Self(0x0800_0020);
    /// Data cannot be transferred because of local control.
    pub const LOCAL_CONTROL: Self = Self(0x0800_0021);
    /// Data cannot be transferred because of the present device state.
    pub const DEVICE_STATE: Self = Self(0x0800_0022);

    /// Every code this module names, for tests and documentation.
    pub const KNOWN: [Self; 28] = [
        Self(0x0503_0000),
        Self(0x0504_0000),
        Self(0x0504_0001),
        Self(0x0504_0002),
        Self(0x0504_0003),
        Self(0x0504_0004),
        Self(0x0504_0005),
        Self(0x0601_0000),
        Self(0x0601_0001),
        Self(0x0601_0002),
        Self(0x0602_0000),
        Self(0x0604_0041),
        Self(0x0604_0042),
        Self(0x0604_0043),
        Self(0x0604_0047),
        Self(0x0606_0000),
        Self(0x0607_0010),
        Self(0x0607_0012),
        Self(0x0607_0013),
        Self(0x0609_0011),
        Self(0x0609_0030),
        Self(0x0609_0031),
        Self(0x0609_0032),
        Self(0x0609_0036),
        Self(0x0800_0000),
        Self(0x0800_0020),
        Self(0x0800_0021),
        Self(0x0800_0022),
    ];

    /// The standard meaning of the code, or `None` for a manufacturer-specific / unknown code.
    pub fn description(self) -> Option<&'static str> {
        Some(match self.0 {
            0x0503_0000 => "toggle bit not alternated",
            0x0504_0000 => "SDO protocol timed out",
            0x0504_0001 => "client/server command specifier not valid or unknown",
            0x0504_0002 => "invalid block size",
            0x0504_0003 => "invalid sequence number",
            0x0504_0004 => "CRC error",
            0x0504_0005 => "out of memory",
            0x0601_0000 => "unsupported access to an object",
            0x0601_0001 => "attempt to read a write-only object",
            0x0601_0002 => "attempt to write a read-only object",
            0x0602_0000 => "object does not exist in the object dictionary",
            0x0604_0041 => "object cannot be mapped to the PDO",
            0x0604_0042 => {
                "the number and length of the objects to be mapped would exceed the PDO length"
            }
            0x0604_0043 => "general parameter incompatibility",
            0x0604_0047 => "general internal incompatibility in the device",
            0x0606_0000 => "access failed due to a hardware error",
            0x0607_0010 => "data type does not match, length of service parameter does not match",
            0x0607_0012 => "data type does not match, length of service parameter too high",
            0x0607_0013 => "data type does not match, length of service parameter too low",
            0x0609_0011 => "sub-index does not exist",
            0x0609_0030 => "invalid value for parameter",
            0x0609_0031 => "value of parameter written too high",
            0x0609_0032 => "value of parameter written too low",
            0x0609_0036 => "maximum value is less than minimum value",
            0x060A_0023 => "resource not available: SDO connection",
            0x0800_0000 => "general error",
            0x0800_0020 => "data cannot be transferred or stored to the application",
            0x0800_0021 => {
                "data cannot be transferred or stored to the application because of local control"
            }
            0x0800_0022 => {
                "data cannot be transferred or stored to the application because of the present device state"
            }
            0x0800_0023 => {
                "object dictionary dynamic generation failed or no object dictionary is present"
            }
            0x0800_0024 => "no data available",
            _ => return None,
        })
    }
}

impl fmt::Display for AbortCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.description() {
            Some(d) => write!(f, "{:#010x} ({d})", self.0),
            None => write!(
                f,
                "{:#010x} (manufacturer-specific or unknown abort code)",
                self.0
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_known_code_has_a_distinct_message() {
        let mut seen = std::collections::HashSet::new();
        for c in AbortCode::KNOWN {
            let d = c
                .description()
                .unwrap_or_else(|| panic!("{:#x} undescribed", c.0));
            assert!(seen.insert(d), "duplicate message {d}");
            assert!(c.to_string().contains(d));
        }
        assert!(AbortCode(0x1234_5678).to_string().contains("unknown"));
    }
}
