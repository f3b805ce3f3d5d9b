//! Parsing of CAN spec strings: `socketcan:can0`, `slcan:/dev/ttyACM0[@baud]`, `virtual:NAME`.

use std::fmt;
use std::str::FromStr;

use super::error::CanError;

/// Serial baud rate used for SLCAN when the spec gives none.
pub const DEFAULT_SLCAN_BAUD: u32 = 115_200;

/// Which CAN transport to open, and where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CanSpec {
    /// A Linux SocketCAN interface (`socketcan:can0`).
    SocketCan {
        /// Interface name.
        interface: String,
    },
    /// An SLCAN adapter or peer on a serial port (`slcan:/dev/ttyACM0@115200`).
    Slcan {
        /// Serial device path.
        port: String,
        /// Serial baud rate.
        baud: u32,
    },
    /// An in-process virtual bus shared by everything that opens the same name (`virtual:bench`).
    Virtual {
        /// Bus name.
        name: String,
    },
}

impl FromStr for CanSpec {
    type Err = CanError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |reason: &str| CanError::Spec {
            spec: s.to_string(),
            reason: reason.to_string(),
        };
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| bad("expected socketcan:IFACE, slcan:PORT[@BAUD] or virtual:NAME"))?;
        if rest.is_empty() {
            return Err(bad("nothing after the colon"));
        }
        match kind {
            "socketcan" => Ok(Self::SocketCan {
                interface: rest.to_string(),
            }),
            "virtual" => Ok(Self::Virtual {
                name: rest.to_string(),
            }),
            "slcan" => {
                let (port, baud) = match rest.rsplit_once('@') {
                    Some((p, b)) => {
                        let baud = b.parse::<u32>().ok().filter(|&b| b > 0).ok_or_else(|| {
                            bad(&format!(
                                "baud rate {b:?} after '@' is not a positive integer"
                            ))
                        })?;
                        (p, baud)
                    }
                    None => (rest, DEFAULT_SLCAN_BAUD),
                };
                if port.is_empty() {
                    return Err(bad("empty serial port path"));
                }
                Ok(Self::Slcan {
                    port: port.to_string(),
                    baud,
                })
            }
            other => Err(bad(&format!(
                "unknown transport {other:?} (socketcan, slcan or virtual)"
            ))),
        }
    }
}

impl fmt::Display for CanSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SocketCan { interface } => write!(f, "socketcan:{interface}"),
            Self::Slcan { port, baud } => write!(f, "slcan:{port}@{baud}"),
            Self::Virtual { name } => write!(f, "virtual:{name}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_form() {
        assert_eq!(
            "socketcan:can0".parse::<CanSpec>().unwrap(),
            CanSpec::SocketCan {
                interface: "can0".into()
            }
        );
        assert_eq!(
            "slcan:/dev/ttyACM0".parse::<CanSpec>().unwrap(),
            CanSpec::Slcan {
                port: "/dev/ttyACM0".into(),
                baud: DEFAULT_SLCAN_BAUD
            }
        );
        assert_eq!(
            "slcan:/dev/ttyACM0@921600".parse::<CanSpec>().unwrap(),
            CanSpec::Slcan {
                port: "/dev/ttyACM0".into(),
                baud: 921_600
            }
        );
        assert_eq!(
            "virtual:bench".parse::<CanSpec>().unwrap(),
            CanSpec::Virtual {
                name: "bench".into()
            }
        );
    }

    #[test]
    fn display_round_trips() {
        for s in ["socketcan:can1", "slcan:/dev/pts/3@115200", "virtual:x"] {
            let spec: CanSpec = s.parse().unwrap();
            assert_eq!(spec.to_string().parse::<CanSpec>().unwrap(), spec);
        }
    }

    #[test]
    fn errors_name_the_problem() {
        for (s, needle) in [
            ("can0", "expected"),
            ("slcan:", "nothing after"),
            ("slcan:/dev/x@fast", "baud rate"),
            ("slcan:@115200", "empty serial port"),
            ("pcan:usb1", "unknown transport"),
        ] {
            let e = s.parse::<CanSpec>().unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains(s), "{s}: {e}");
        }
    }
}
