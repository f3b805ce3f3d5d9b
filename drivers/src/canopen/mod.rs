//! CANopen (CiA 301) master: sans-IO state machines for NMT, SDO, SYNC, PDO configuration, heartbeat
//! and EMCY, and a thin async [`master::Master`] that runs them on a [`crate::can::CanTransport`].

pub mod abort;
pub mod cob;
pub mod emcy;
pub mod heartbeat;
pub mod master;
pub mod nmt;
pub mod pdo;
pub mod sdo;
pub mod sync;

pub use cob::NodeId;
