//! NMT (network management): commands from the master and node states reported by heartbeats.

use std::fmt;

use super::NodeId;
use super::cob::NMT;
use crate::can::CanFrame;

/// An NMT command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtCommand {
    /// Start remote node (→ operational).
    Start,
    /// Stop remote node (→ stopped).
    Stop,
    /// Enter pre-operational.
    EnterPreOperational,
    /// Reset node (application).
    ResetNode,
    /// Reset communication.
    ResetCommunication,
}

impl NmtCommand {
    /// The command specifier byte.
    pub fn specifier(self) -> u8 {
        match self {
            Self::Start => 0x01,
            Self::Stop => 0x02,
            Self::EnterPreOperational => 0x80,
            Self::ResetNode => 0x81,
            Self::ResetCommunication => 0x82,
        }
    }

    /// Decode a command specifier.
    pub fn from_specifier(b: u8) -> Option<Self> {
        Some(match b {
            0x01 => Self::Start,
            0x02 => Self::Stop,
            0x80 => Self::EnterPreOperational,
            0x81 => Self::ResetNode,
            0x82 => Self::ResetCommunication,
            _ => return None,
        })
    }

    /// The NMT frame addressing `node` (`None`: all nodes).
    pub fn frame(self, node: Option<NodeId>) -> CanFrame {
        let data = [self.specifier(), node.map_or(0, NodeId::get)];
        CanFrame::fixed(NMT, &data)
    }
}

/// A node's NMT state as its heartbeat reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtState {
    /// Boot-up message (sent once after initialisation).
    BootUp,
    /// Stopped.
    Stopped,
    /// Operational (PDOs active).
    Operational,
    /// Pre-operational (SDO only).
    PreOperational,
    /// A value no standard assigns.
    Unknown(u8),
}

impl NmtState {
    /// Decode the heartbeat byte (bit 7, the toggle of node guarding, is ignored).
    pub fn from_byte(b: u8) -> Self {
        match b & 0x7F {
            0x00 => Self::BootUp,
            0x04 => Self::Stopped,
            0x05 => Self::Operational,
            0x7F => Self::PreOperational,
            other => Self::Unknown(other),
        }
    }

    /// The heartbeat byte of this state.
    pub fn to_byte(self) -> u8 {
        match self {
            Self::BootUp => 0x00,
            Self::Stopped => 0x04,
            Self::Operational => 0x05,
            Self::PreOperational => 0x7F,
            Self::Unknown(b) => b,
        }
    }
}

impl fmt::Display for NmtState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BootUp => write!(f, "boot-up"),
            Self::Stopped => write!(f, "stopped"),
            Self::Operational => write!(f, "operational"),
            Self::PreOperational => write!(f, "pre-operational"),
            Self::Unknown(b) => write!(f, "unknown NMT state {b:#04x}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_round_trip_and_address_nodes() {
        for c in [
            NmtCommand::Start,
            NmtCommand::Stop,
            NmtCommand::EnterPreOperational,
            NmtCommand::ResetNode,
            NmtCommand::ResetCommunication,
        ] {
            assert_eq!(NmtCommand::from_specifier(c.specifier()), Some(c));
        }
        let f = NmtCommand::Start.frame(Some(NodeId::new(3).unwrap()));
        assert_eq!((f.id(), f.data()), (0, &[1u8, 3][..]));
        assert_eq!(NmtCommand::ResetNode.frame(None).data(), &[0x81, 0]);
    }

    #[test]
    fn heartbeat_states_decode() {
        for s in [
            NmtState::BootUp,
            NmtState::Stopped,
            NmtState::Operational,
            NmtState::PreOperational,
        ] {
            assert_eq!(NmtState::from_byte(s.to_byte()), s);
            assert_eq!(
                NmtState::from_byte(s.to_byte() | 0x80),
                s,
                "toggle bit ignored"
            );
        }
        assert_eq!(NmtState::from_byte(0x33), NmtState::Unknown(0x33));
    }
}
