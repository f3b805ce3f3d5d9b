//! Classic CAN 2.0 frames and received frames with their timestamps.

use std::time::Instant;

/// Largest standard (11-bit) identifier.
pub const MAX_STANDARD_ID: u32 = 0x7FF;
/// Largest extended (29-bit) identifier.
pub const MAX_EXTENDED_ID: u32 = 0x1FFF_FFFF;

/// Errors building a frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The identifier does not fit the chosen format.
    #[error("CAN identifier {id:#x} does not fit a {} identifier", if *.extended { "29-bit" } else { "11-bit" })]
    IdOutOfRange {
        /// The identifier.
        id: u32,
        /// Whether an extended identifier was requested.
        extended: bool,
    },
    /// More than 8 data bytes.
    #[error("a classic CAN frame carries at most 8 data bytes, got {0}")]
    TooLong(usize),
}

/// A classic CAN 2.0 frame (data or remote), standard or extended identifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CanFrame {
    id: u32,
    extended: bool,
    remote: bool,
    len: u8,
    data: [u8; 8],
}

impl CanFrame {
    /// A data frame with an 11-bit identifier.
    pub fn new(id: u16, data: &[u8]) -> Result<Self, FrameError> {
        Self::with_id(u32::from(id), false, data)
    }

    /// A data frame with an 11-bit (`extended == false`) or 29-bit identifier.
    pub fn with_id(id: u32, extended: bool, data: &[u8]) -> Result<Self, FrameError> {
        check_id(id, extended)?;
        if data.len() > 8 {
            return Err(FrameError::TooLong(data.len()));
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Ok(Self {
            id,
            extended,
            remote: false,
            len: data.len() as u8,
            data: d,
        })
    }

    /// A remote transmission request with data length code `dlc` (0…8).
    pub fn remote(id: u32, extended: bool, dlc: u8) -> Result<Self, FrameError> {
        check_id(id, extended)?;
        if dlc > 8 {
            return Err(FrameError::TooLong(usize::from(dlc)));
        }
        Ok(Self {
            id,
            extended,
            remote: true,
            len: dlc,
            data: [0; 8],
        })
    }

    /// A standard data frame from an identifier and payload that are valid by construction; the id is
    /// masked to 11 bits and the payload cut to 8 bytes (used by the protocol layers, whose COB-IDs
    /// and payload sizes are fixed, and by the mocked devices of `leg-mock-devices`). For ids and
    /// payloads from outside, use [`Self::new`], which refuses what does not fit.
    pub fn fixed(id: u16, data: &[u8]) -> Self {
        let n = data.len().min(8);
        let mut d = [0u8; 8];
        d[..n].copy_from_slice(&data[..n]);
        Self {
            id: u32::from(id) & MAX_STANDARD_ID,
            extended: false,
            remote: false,
            len: n as u8,
            data: d,
        }
    }

    /// The identifier (11 or 29 bits).
    pub fn id(&self) -> u32 {
        self.id
    }

    /// Whether the identifier is 29-bit.
    pub fn is_extended(&self) -> bool {
        self.extended
    }

    /// Whether this is a remote transmission request.
    pub fn is_remote(&self) -> bool {
        self.remote
    }

    /// The data length code (number of data bytes; requested length for remote frames).
    pub fn dlc(&self) -> u8 {
        self.len
    }

    /// The data bytes (empty for remote frames).
    pub fn data(&self) -> &[u8] {
        if self.remote {
            &[]
        } else {
            &self.data[..usize::from(self.len)]
        }
    }
}

fn check_id(id: u32, extended: bool) -> Result<(), FrameError> {
    let max = if extended {
        MAX_EXTENDED_ID
    } else {
        MAX_STANDARD_ID
    };
    if id > max {
        return Err(FrameError::IdOutOfRange { id, extended });
    }
    Ok(())
}

/// A frame as received, with the host's monotonic reception time and, when the interface provides
/// one, its own timestamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReceivedFrame {
    /// The frame.
    pub frame: CanFrame,
    /// Host monotonic time at which the transport decoded the frame.
    pub host_time: Instant,
    /// Interface timestamp in milliseconds (SLCAN adapters with timestamps on count 0…59 999), if any.
    pub device_time_ms: Option<u16>,
}

impl ReceivedFrame {
    /// A frame received now, without an interface timestamp.
    pub fn now(frame: CanFrame) -> Self {
        Self {
            frame,
            host_time: Instant::now(),
            device_time_ms: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_out_of_range_ids_and_long_payloads() {
        assert!(CanFrame::with_id(0x800, false, &[]).is_err());
        assert!(CanFrame::with_id(0x800, true, &[]).is_ok());
        assert!(CanFrame::with_id(0x2000_0000, true, &[]).is_err());
        assert_eq!(CanFrame::new(1, &[0; 9]), Err(FrameError::TooLong(9)));
        assert!(CanFrame::remote(0x10, false, 9).is_err());
    }

    #[test]
    fn data_is_the_given_prefix_and_remote_has_none() {
        let f = CanFrame::new(0x123, &[1, 2, 3]).unwrap();
        assert_eq!(f.data(), &[1, 2, 3]);
        assert_eq!(f.dlc(), 3);
        let r = CanFrame::remote(0x123, false, 4).unwrap();
        assert!(r.data().is_empty());
        assert_eq!(r.dlc(), 4);
    }
}
