//! Node ids and the predefined connection set (COB-IDs) of CiA 301.

use std::fmt;

/// A CANopen node id, 1…127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(u8);

/// Error for an id outside 1…127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("CANopen node id must be 1…127, got {0}")]
pub struct BadNodeId(pub u32);

impl NodeId {
    /// A node id, if it is in 1…127.
    pub fn new(id: u8) -> Result<Self, BadNodeId> {
        if (1..=127).contains(&id) {
            Ok(Self(id))
        } else {
            Err(BadNodeId(u32::from(id)))
        }
    }
    /// The raw id.
    pub fn get(self) -> u8 {
        self.0
    }
    fn add(self, base: u16) -> u16 {
        base + u16::from(self.0)
    }
    /// EMCY COB-ID (0x080 + id).
    pub fn emcy(self) -> u16 {
        self.add(EMCY_BASE)
    }
    /// SDO server→client COB-ID (0x580 + id).
    pub fn sdo_tx(self) -> u16 {
        self.add(SDO_TX_BASE)
    }
    /// SDO client→server COB-ID (0x600 + id).
    pub fn sdo_rx(self) -> u16 {
        self.add(SDO_RX_BASE)
    }
    /// Heartbeat / NMT error control COB-ID (0x700 + id).
    pub fn heartbeat(self) -> u16 {
        self.add(HEARTBEAT_BASE)
    }
    /// Default COB-ID of TPDO `n` (1…4; drive → master): 0x180, 0x280, 0x380, 0x480 + id.
    pub fn tpdo(self, n: u8) -> u16 {
        self.add(0x180 + 0x100 * u16::from(n.clamp(1, 4) - 1))
    }
    /// Default COB-ID of RPDO `n` (1…4; master → drive): 0x200, 0x300, 0x400, 0x500 + id.
    pub fn rpdo(self, n: u8) -> u16 {
        self.add(0x200 + 0x100 * u16::from(n.clamp(1, 4) - 1))
    }
}

impl TryFrom<u8> for NodeId {
    type Error = BadNodeId;
    fn try_from(v: u8) -> Result<Self, Self::Error> {
        Self::new(v)
    }
}

impl fmt::Display for NodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// NMT command COB-ID.
pub const NMT: u16 = 0x000;
/// SYNC COB-ID.
pub const SYNC: u16 = 0x080;
/// EMCY base (plus node id).
pub const EMCY_BASE: u16 = 0x080;
/// SDO server→client base.
pub const SDO_TX_BASE: u16 = 0x580;
/// SDO client→server base.
pub const SDO_RX_BASE: u16 = 0x600;
/// Heartbeat base.
pub const HEARTBEAT_BASE: u16 = 0x700;

/// What a received COB-ID is in the predefined connection set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CobKind {
    /// NMT command.
    Nmt,
    /// SYNC.
    Sync,
    /// EMCY from a node.
    Emcy(NodeId),
    /// A TPDO (1…4) from a node.
    Tpdo(u8, NodeId),
    /// An RPDO (1…4) to a node.
    Rpdo(u8, NodeId),
    /// SDO response from a node's server.
    SdoTx(NodeId),
    /// SDO request to a node's server.
    SdoRx(NodeId),
    /// Heartbeat of a node.
    Heartbeat(NodeId),
    /// Anything else.
    Other,
}

/// Classify an 11-bit COB-ID.
pub fn classify(cob: u32) -> CobKind {
    let Ok(cob) = u16::try_from(cob) else {
        return CobKind::Other;
    };
    if cob == NMT {
        return CobKind::Nmt;
    }
    if cob == SYNC {
        return CobKind::Sync;
    }
    let func = cob & 0x780;
    let Ok(node) = NodeId::new((cob & 0x7F) as u8) else {
        return CobKind::Other;
    };
    match func {
        0x080 => CobKind::Emcy(node),
        0x180 => CobKind::Tpdo(1, node),
        0x280 => CobKind::Tpdo(2, node),
        0x380 => CobKind::Tpdo(3, node),
        0x480 => CobKind::Tpdo(4, node),
        0x200 => CobKind::Rpdo(1, node),
        0x300 => CobKind::Rpdo(2, node),
        0x400 => CobKind::Rpdo(3, node),
        0x500 => CobKind::Rpdo(4, node),
        0x580 => CobKind::SdoTx(node),
        0x600 => CobKind::SdoRx(node),
        0x700 => CobKind::Heartbeat(node),
        _ => CobKind::Other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_and_classification_agree() {
        let n = NodeId::new(5).unwrap();
        assert_eq!(classify(u32::from(n.sdo_tx())), CobKind::SdoTx(n));
        assert_eq!(classify(u32::from(n.sdo_rx())), CobKind::SdoRx(n));
        assert_eq!(classify(u32::from(n.emcy())), CobKind::Emcy(n));
        assert_eq!(classify(u32::from(n.heartbeat())), CobKind::Heartbeat(n));
        for k in 1..=4 {
            assert_eq!(classify(u32::from(n.tpdo(k))), CobKind::Tpdo(k, n));
            assert_eq!(classify(u32::from(n.rpdo(k))), CobKind::Rpdo(k, n));
        }
        assert_eq!(classify(0), CobKind::Nmt);
        assert_eq!(classify(0x80), CobKind::Sync);
        assert_eq!(n.tpdo(1), 0x185);
        assert_eq!(n.rpdo(2), 0x305);
    }

    #[test]
    fn node_id_range() {
        assert!(NodeId::new(0).is_err());
        assert!(NodeId::new(128).is_err());
        assert!(NodeId::new(127).is_ok());
    }
}
