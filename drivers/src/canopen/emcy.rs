//! EMCY (emergency) messages: decoding and the meaning of error codes (CiA 301 / CiA 402).

use std::fmt;

use crate::can::CanFrame;

/// A decoded emergency message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emergency {
    /// Emergency error code (0x0000: error reset / no error).
    pub code: u16,
    /// Error register (object 0x1001).
    pub register: u8,
    /// Manufacturer-specific bytes.
    pub vendor: [u8; 5],
}

impl Emergency {
    /// Decode an EMCY frame's 8 data bytes (shorter frames are padded with zeros; fewer than 3 bytes
    /// is not an EMCY).
    pub fn decode(f: &CanFrame) -> Option<Self> {
        let d = f.data();
        if d.len() < 3 {
            return None;
        }
        let mut vendor = [0u8; 5];
        for (i, b) in d.iter().skip(3).take(5).enumerate() {
            vendor[i] = *b;
        }
        Some(Self {
            code: u16::from_le_bytes([d[0], d[1]]),
            register: d[2],
            vendor,
        })
    }

    /// Encode to the 8 data bytes of an EMCY frame.
    pub fn encode(&self) -> [u8; 8] {
        let c = self.code.to_le_bytes();
        let v = self.vendor;
        [c[0], c[1], self.register, v[0], v[1], v[2], v[3], v[4]]
    }

    /// Whether this is the "error reset / no error" message.
    pub fn is_reset(&self) -> bool {
        self.code == 0
    }

    /// The meaning of the error code.
    pub fn description(&self) -> &'static str {
        describe_error_code(self.code)
    }

    /// Names of the error-register bits that are set.
    pub fn register_bits(&self) -> Vec<&'static str> {
        const NAMES: [&str; 8] = [
            "generic",
            "current",
            "voltage",
            "temperature",
            "communication",
            "device profile",
            "reserved",
            "manufacturer",
        ];
        (0..8)
            .filter(|i| self.register & (1 << i) != 0)
            .map(|i| NAMES[i])
            .collect()
    }
}

impl fmt::Display for Emergency {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "EMCY {:#06x} ({}), error register {:#04x}",
            self.code,
            self.description(),
            self.register
        )?;
        let bits = self.register_bits();
        if !bits.is_empty() {
            write!(f, " [{}]", bits.join(", "))?;
        }
        Ok(())
    }
}

/// The meaning of an emergency error code: exact codes of CiA 301/402 first, then the code's class.
pub fn describe_error_code(code: u16) -> &'static str {
    match code {
        0x0000 => "error reset or no error",
        0x1000 => "generic error",
        0x2310 => "continuous over-current",
        0x2320 => "short circuit at outputs",
        0x3210 => "DC link over-voltage",
        0x3220 => "DC link under-voltage",
        0x4210 => "excess device temperature",
        0x4310 => "excess drive temperature",
        0x5113 => "supply voltage low",
        0x6100 => "internal software error",
        0x6320 => "parameter error",
        0x7121 => "motor blocked",
        0x7305 => "incremental sensor 1 fault",
        0x8110 => "CAN overrun (objects lost)",
        0x8120 => "CAN in error passive mode",
        0x8130 => "life guard or heartbeat error",
        0x8140 => "recovered from bus off",
        0x8210 => "PDO not processed due to length error",
        0x8611 => "following error",
        0xFF00..=0xFFFF => "device-specific error",
        _ => match code >> 12 {
            0x1 => "generic error",
            0x2 => "current error",
            0x3 => "voltage error",
            0x4 => "temperature error",
            0x5 => "device hardware error",
            0x6 => "device software error",
            0x7 => "additional modules error",
            0x8 => "monitoring error",
            0x9 => "external error",
            0xF => "additional functions error",
            _ => "unknown error code",
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_and_describes() {
        let f = CanFrame::new(0x085, &[0x10, 0x23, 0x03, 1, 2, 3, 4, 5]).unwrap();
        let e = Emergency::decode(&f).unwrap();
        assert_eq!(e.code, 0x2310);
        assert_eq!(e.register_bits(), vec!["generic", "current"]);
        assert_eq!(e.encode(), [0x10, 0x23, 0x03, 1, 2, 3, 4, 5]);
        let s = e.to_string();
        assert!(s.contains("over-current") && s.contains("0x2310"), "{s}");
        assert!(Emergency::decode(&CanFrame::new(0x85, &[1, 2]).unwrap()).is_none());
        assert_eq!(
            describe_error_code(0x2399),
            "current error",
            "class fallback"
        );
        assert_eq!(describe_error_code(0xFF12), "device-specific error");
        assert!(
            Emergency {
                code: 0,
                register: 0,
                vendor: [0; 5]
            }
            .is_reset()
        );
    }
}
