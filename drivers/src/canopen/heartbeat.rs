//! Heartbeat consumer: tracks a node's NMT state and declares it lost after a timeout.

use std::time::{Duration, Instant};

use super::NodeId;
use super::nmt::NmtState;
use crate::can::CanFrame;

/// What a heartbeat frame changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatEvent {
    /// The node sent its boot-up message (it was reset).
    BootUp,
    /// The reported NMT state changed.
    StateChanged(NmtState),
    /// Heartbeats resumed after a loss.
    Recovered(NmtState),
}

/// The node was silent for longer than the timeout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeartbeatLost {
    /// The node.
    pub node: NodeId,
    /// Time since the last heartbeat (or since monitoring started, if none ever came).
    pub silent_for: Duration,
    /// Whether any heartbeat was ever received.
    pub ever_seen: bool,
}

/// Heartbeat consumer for one node.
#[derive(Debug, Clone)]
pub struct HeartbeatConsumer {
    node: NodeId,
    timeout: Duration,
    reference: Instant,
    ever_seen: bool,
    state: Option<NmtState>,
    lost: bool,
}

impl HeartbeatConsumer {
    /// Start monitoring `node` at `now` with `timeout` (the node must beat within it).
    pub fn new(node: NodeId, timeout: Duration, now: Instant) -> Self {
        Self {
            node,
            timeout,
            reference: now,
            ever_seen: false,
            state: None,
            lost: false,
        }
    }

    /// The last reported NMT state.
    pub fn state(&self) -> Option<NmtState> {
        self.state
    }

    /// Whether the node is currently considered lost.
    pub fn is_lost(&self) -> bool {
        self.lost
    }

    /// The configured timeout.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// Time of the last heartbeat (or of the start of monitoring).
    pub fn last_seen(&self) -> Instant {
        self.reference
    }

    /// When the node will be declared lost if nothing arrives.
    pub fn deadline(&self) -> Instant {
        self.reference + self.timeout
    }

    /// Handle a frame; frames other than this node's heartbeat are ignored.
    pub fn on_frame(&mut self, f: &CanFrame, at: Instant) -> Option<HeartbeatEvent> {
        if f.id() != u32::from(self.node.heartbeat()) || f.data().len() != 1 {
            return None;
        }
        let st = NmtState::from_byte(f.data()[0]);
        self.reference = at;
        self.ever_seen = true;
        let was_lost = std::mem::replace(&mut self.lost, false);
        let changed = self.state != Some(st);
        self.state = Some(st);
        if st == NmtState::BootUp {
            Some(HeartbeatEvent::BootUp)
        } else if was_lost {
            Some(HeartbeatEvent::Recovered(st))
        } else if changed {
            Some(HeartbeatEvent::StateChanged(st))
        } else {
            None
        }
    }

    /// Report the loss once when the deadline has passed.
    pub fn check(&mut self, now: Instant) -> Option<HeartbeatLost> {
        if self.lost || now < self.deadline() {
            return None;
        }
        self.lost = true;
        Some(HeartbeatLost {
            node: self.node,
            silent_for: now.duration_since(self.reference),
            ever_seen: self.ever_seen,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hb(state: u8) -> CanFrame {
        CanFrame::new(0x705, &[state]).unwrap()
    }

    #[test]
    fn detects_loss_once_and_recovery() {
        let n = NodeId::new(5).unwrap();
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut c = HeartbeatConsumer::new(n, ms(100), t0);
        assert_eq!(c.on_frame(&hb(0x00), t0), Some(HeartbeatEvent::BootUp));
        assert_eq!(
            c.on_frame(&hb(0x7F), t0 + ms(50)),
            Some(HeartbeatEvent::StateChanged(NmtState::PreOperational))
        );
        assert_eq!(c.on_frame(&hb(0x7F), t0 + ms(100)), None);
        assert_eq!(c.check(t0 + ms(199)), None, "not before the timeout");
        let lost = c.check(t0 + ms(200)).unwrap();
        assert_eq!(lost.silent_for, ms(100));
        assert!(lost.ever_seen);
        assert_eq!(c.check(t0 + ms(300)), None, "reported once");
        assert_eq!(
            c.on_frame(&hb(0x05), t0 + ms(310)),
            Some(HeartbeatEvent::Recovered(NmtState::Operational))
        );
        assert!(!c.is_lost());
    }

    #[test]
    fn a_node_that_never_beats_is_lost_after_the_timeout() {
        let n = NodeId::new(5).unwrap();
        let t0 = Instant::now();
        let mut c = HeartbeatConsumer::new(n, Duration::from_millis(50), t0);
        assert!(
            c.on_frame(&CanFrame::new(0x706, &[5]).unwrap(), t0)
                .is_none(),
            "other node ignored"
        );
        let lost = c.check(t0 + Duration::from_millis(60)).unwrap();
        assert!(!lost.ever_seen);
    }
}
