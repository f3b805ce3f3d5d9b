//! PDO mappings: their configuration by SDO the CiA 301 way, and packing/unpacking of PDO payloads.

use super::NodeId;
use crate::can::CanFrame;

/// Bit 31 of a PDO COB-ID entry: the PDO is invalid (disabled).
pub const COB_INVALID: u32 = 0x8000_0000;
/// Transmission type "synchronous, every SYNC".
pub const TRANSMISSION_EVERY_SYNC: u8 = 1;

/// Direction of a PDO, seen from the drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PdoKind {
    /// Receive PDO: master → drive (commands).
    Receive,
    /// Transmit PDO: drive → master (feedback).
    Transmit,
}

/// One mapped object: index, sub-index and length in bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MappedObject {
    /// Object index.
    pub index: u16,
    /// Sub-index.
    pub subindex: u8,
    /// Length in bits (8, 16 or 32 here).
    pub bits: u8,
}

impl MappedObject {
    /// A mapping entry.
    pub const fn new(index: u16, subindex: u8, bits: u8) -> Self {
        Self {
            index,
            subindex,
            bits,
        }
    }
    /// The 32-bit mapping entry value `index << 16 | subindex << 8 | bits`.
    pub fn entry(self) -> u32 {
        (u32::from(self.index) << 16) | (u32::from(self.subindex) << 8) | u32::from(self.bits)
    }
    /// Decode a mapping entry value.
    pub fn from_entry(v: u32) -> Self {
        Self {
            index: (v >> 16) as u16,
            subindex: (v >> 8) as u8,
            bits: v as u8,
        }
    }
}

/// One SDO write of a configuration sequence.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SdoWrite {
    /// Object index.
    pub index: u16,
    /// Sub-index.
    pub subindex: u8,
    /// Little-endian value.
    pub data: Vec<u8>,
    /// What the write does, for error messages.
    pub purpose: &'static str,
}

/// Errors of PDO mappings.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PdoError {
    /// The mapped objects do not fit 8 bytes or are not whole bytes.
    #[error("PDO mapping of {bits} bits is not 1…64 whole bytes")]
    BadLength {
        /// Total bits.
        bits: u32,
    },
    /// A payload does not match the mapping's length.
    #[error("PDO {cob_id:#05x} carries {got} bytes, the mapping needs {expected}")]
    PayloadLength {
        /// COB-ID.
        cob_id: u16,
        /// Received length.
        got: usize,
        /// Mapped length.
        expected: usize,
    },
    /// Wrong number of values to pack.
    #[error("{got} values given for a PDO mapping of {expected} objects")]
    ValueCount {
        /// Values given.
        got: usize,
        /// Objects mapped.
        expected: usize,
    },
}

/// A PDO's communication and mapping parameters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PdoMapping {
    /// Receive or transmit.
    pub kind: PdoKind,
    /// PDO number 1…4 (selects 0x1400/0x1600 or 0x1800/0x1A00 + number − 1).
    pub number: u8,
    /// COB-ID (11-bit).
    pub cob_id: u16,
    /// Transmission type (1: synchronous on every SYNC).
    pub transmission_type: u8,
    /// Mapped objects, in payload order.
    pub objects: Vec<MappedObject>,
}

impl PdoMapping {
    /// A synchronous PDO with the default COB-ID of `node`.
    pub fn synchronous(
        kind: PdoKind,
        number: u8,
        node: NodeId,
        objects: Vec<MappedObject>,
    ) -> Result<Self, PdoError> {
        let cob_id = match kind {
            PdoKind::Receive => node.rpdo(number),
            PdoKind::Transmit => node.tpdo(number),
        };
        let m = Self {
            kind,
            number: number.clamp(1, 4),
            cob_id,
            transmission_type: TRANSMISSION_EVERY_SYNC,
            objects,
        };
        m.payload_len()?;
        Ok(m)
    }

    /// Communication parameter object (0x1400 / 0x1800 + number − 1).
    pub fn comm_index(&self) -> u16 {
        let base = if self.kind == PdoKind::Receive {
            0x1400
        } else {
            0x1800
        };
        base + u16::from(self.number.clamp(1, 4) - 1)
    }

    /// Mapping parameter object (0x1600 / 0x1A00 + number − 1).
    pub fn map_index(&self) -> u16 {
        let base = if self.kind == PdoKind::Receive {
            0x1600
        } else {
            0x1A00
        };
        base + u16::from(self.number.clamp(1, 4) - 1)
    }

    /// Payload length in bytes.
    pub fn payload_len(&self) -> Result<usize, PdoError> {
        let bits: u32 = self.objects.iter().map(|o| u32::from(o.bits)).sum();
        if bits == 0 || bits > 64 || self.objects.iter().any(|o| o.bits % 8 != 0) {
            return Err(PdoError::BadLength { bits });
        }
        Ok((bits / 8) as usize)
    }

    /// The SDO writes that configure this PDO the CiA 301 way: invalidate the COB-ID (bit 31), set
    /// the transmission type, zero the mapping count, write each entry, set the count, re-enable the
    /// COB-ID.
    pub fn configuration_writes(&self) -> Vec<SdoWrite> {
        let comm = self.comm_index();
        let map = self.map_index();
        let mut w = vec![
            SdoWrite {
                index: comm,
                subindex: 1,
                data: (u32::from(self.cob_id) | COB_INVALID)
                    .to_le_bytes()
                    .to_vec(),
                purpose: "invalidate the PDO COB-ID",
            },
            SdoWrite {
                index: comm,
                subindex: 2,
                data: vec![self.transmission_type],
                purpose: "set the transmission type",
            },
            SdoWrite {
                index: map,
                subindex: 0,
                data: vec![0],
                purpose: "zero the mapping count",
            },
        ];
        for (i, o) in self.objects.iter().enumerate() {
            w.push(SdoWrite {
                index: map,
                subindex: (i + 1) as u8,
                data: o.entry().to_le_bytes().to_vec(),
                purpose: "write a mapping entry",
            });
        }
        w.push(SdoWrite {
            index: map,
            subindex: 0,
            data: vec![self.objects.len() as u8],
            purpose: "set the mapping count",
        });
        w.push(SdoWrite {
            index: comm,
            subindex: 1,
            data: u32::from(self.cob_id).to_le_bytes().to_vec(),
            purpose: "re-enable the PDO COB-ID",
        });
        w
    }

    /// Pack raw values (one per mapped object, little-endian, truncated to each object's width).
    pub fn pack(&self, values: &[u64]) -> Result<CanFrame, PdoError> {
        if values.len() != self.objects.len() {
            return Err(PdoError::ValueCount {
                got: values.len(),
                expected: self.objects.len(),
            });
        }
        let len = self.payload_len()?;
        let mut data = [0u8; 8];
        let mut at = 0;
        for (o, v) in self.objects.iter().zip(values) {
            let n = usize::from(o.bits / 8);
            data[at..at + n].copy_from_slice(&v.to_le_bytes()[..n]);
            at += n;
        }
        Ok(CanFrame::fixed(self.cob_id, &data[..len]))
    }

    /// Unpack a payload into raw values (zero-extended; see [`sign_extend`]).
    pub fn unpack(&self, data: &[u8]) -> Result<Vec<u64>, PdoError> {
        let len = self.payload_len()?;
        if data.len() != len {
            return Err(PdoError::PayloadLength {
                cob_id: self.cob_id,
                got: data.len(),
                expected: len,
            });
        }
        let mut at = 0;
        Ok(self
            .objects
            .iter()
            .map(|o| {
                let n = usize::from(o.bits / 8);
                let mut b = [0u8; 8];
                b[..n].copy_from_slice(&data[at..at + n]);
                at += n;
                u64::from_le_bytes(b)
            })
            .collect())
    }
}

/// Interpret the low `bits` of `v` as a two's-complement signed number.
pub fn sign_extend(v: u64, bits: u8) -> i64 {
    let shift = 64 - u32::from(bits.clamp(1, 64));
    ((v << shift) as i64) >> shift
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tpdo1() -> PdoMapping {
        let n = NodeId::new(2).unwrap();
        PdoMapping::synchronous(
            PdoKind::Transmit,
            1,
            n,
            vec![
                MappedObject::new(0x6041, 0, 16),
                MappedObject::new(0x6064, 0, 32),
            ],
        )
        .unwrap()
    }

    #[test]
    fn configuration_follows_cia_301_order() {
        let w = tpdo1().configuration_writes();
        let seq: Vec<(u16, u8, Vec<u8>)> = w
            .iter()
            .map(|x| (x.index, x.subindex, x.data.clone()))
            .collect();
        assert_eq!(
            seq,
            vec![
                (0x1800, 1, vec![0x82, 0x01, 0, 0x80]),
                (0x1800, 2, vec![1]),
                (0x1A00, 0, vec![0]),
                (0x1A00, 1, vec![0x10, 0x00, 0x41, 0x60]),
                (0x1A00, 2, vec![0x20, 0x00, 0x64, 0x60]),
                (0x1A00, 0, vec![2]),
                (0x1800, 1, vec![0x82, 0x01, 0, 0]),
            ]
        );
    }

    #[test]
    fn pack_unpack_round_trip_with_signs() {
        let m = tpdo1();
        let f = m.pack(&[0x0637, (-123_456i64) as u64]).unwrap();
        assert_eq!(f.id(), 0x182);
        assert_eq!(f.dlc(), 6);
        let v = m.unpack(f.data()).unwrap();
        assert_eq!(v[0], 0x0637);
        assert_eq!(sign_extend(v[1], 32), -123_456);
        assert!(matches!(
            m.unpack(&[0; 5]),
            Err(PdoError::PayloadLength { .. })
        ));
        assert!(matches!(m.pack(&[1]), Err(PdoError::ValueCount { .. })));
    }

    #[test]
    fn rejects_oversized_mappings() {
        let n = NodeId::new(2).unwrap();
        let objs = vec![MappedObject::new(0x6064, 0, 32); 3];
        assert!(PdoMapping::synchronous(PdoKind::Receive, 1, n, objs).is_err());
        assert_eq!(
            MappedObject::from_entry(0x6071_0010),
            MappedObject::new(0x6071, 0, 16)
        );
    }
}
