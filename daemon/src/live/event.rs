//! Experiment and fault event records, published on the events service.

use iceoryx2::prelude::ZeroCopySend;

/// Layout version stored in [`LiveEvent::version`].
pub const LIVE_EVENT_VERSION: u32 = 1;

/// The iceoryx2 type name of [`LiveEvent`]; must equal the `type_name` attribute below.
pub const LIVE_EVENT_TYPE_NAME: &str = "leg::LiveEvent::v1";

/// Capacity of [`LiveEvent::text`] in bytes.
pub const EVENT_TEXT_LEN: usize = 88;

/// Kind of an event, carried in [`LiveEvent::kind`] and as the iceoryx2 event id of the notification.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum EventKind {
    /// An experiment started; `text` is its name.
    ExperimentStarted = 1,
    /// An experiment ended normally; `text` is its name (or the recording path).
    ExperimentFinished = 2,
    /// The experiment phase changed; `phase` is the new phase.
    PhaseChanged = 3,
    /// A fault occurred; `fault_flags` says which, `text` gives the cause.
    Fault = 4,
}

impl EventKind {
    /// The kind with wire value `v`, if any.
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::ExperimentStarted),
            2 => Some(Self::ExperimentFinished),
            3 => Some(Self::PhaseChanged),
            4 => Some(Self::Fault),
            _ => None,
        }
    }

    /// A short lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Self::ExperimentStarted => "experiment_started",
            Self::ExperimentFinished => "experiment_finished",
            Self::PhaseChanged => "phase_changed",
            Self::Fault => "fault",
        }
    }
}

/// One event, a fixed-size `#[repr(C)]` record (128 bytes, no padding, no pointers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("leg::LiveEvent::v1")]
#[repr(C)]
pub struct LiveEvent {
    /// Layout version, [`LIVE_EVENT_VERSION`].
    pub version: u32,
    /// An [`EventKind`] value.
    pub kind: u32,
    /// CLOCK_MONOTONIC time of the event, ns.
    pub time_ns: u64,
    /// Control cycle of the event ([`LiveState::cycle`](super::LiveState::cycle)).
    pub cycle: u64,
    /// Sequence number of the event since the publisher started (0, 1, 2, …), to detect gaps.
    pub seq: u64,
    /// Experiment phase after the event (an [`ExperimentPhase`](super::ExperimentPhase) value).
    pub phase: u32,
    /// Fault bits (see [`fault`](super::fault)); 0 unless `kind` is [`EventKind::Fault`].
    pub fault_flags: u32,
    /// UTF-8 text (experiment name or fault cause), NUL-padded; truncated on a character boundary.
    pub text: [u8; EVENT_TEXT_LEN],
}

impl LiveEvent {
    /// A new event of `kind` with `text` (truncated to [`EVENT_TEXT_LEN`] bytes on a char boundary).
    /// `seq` is filled in by the [`EventPublisher`](super::EventPublisher).
    pub fn new(
        kind: EventKind,
        time_ns: u64,
        cycle: u64,
        phase: u32,
        fault_flags: u32,
        text: &str,
    ) -> Self {
        let mut buf = [0u8; EVENT_TEXT_LEN];
        let mut n = text.len().min(EVENT_TEXT_LEN);
        while !text.is_char_boundary(n) {
            n -= 1;
        }
        buf[..n].copy_from_slice(&text.as_bytes()[..n]);
        Self {
            version: LIVE_EVENT_VERSION,
            kind: kind as u32,
            time_ns,
            cycle,
            seq: 0,
            phase,
            fault_flags,
            text: buf,
        }
    }

    /// The kind, or `None` for a value this build does not know.
    pub fn event_kind(&self) -> Option<EventKind> {
        EventKind::from_u32(self.kind)
    }

    /// The text up to the first NUL (lossy if it is not valid UTF-8).
    pub fn text(&self) -> String {
        let end = self
            .text
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(EVENT_TEXT_LEN);
        String::from_utf8_lossy(&self.text[..end]).into_owned()
    }
}

const _: () = assert!(core::mem::size_of::<LiveEvent>() == 128);
const _: () = assert!(core::mem::align_of::<LiveEvent>() == 8);

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::offset_of;

    #[test]
    fn event_layout_matches_the_documented_offsets() {
        assert_eq!(offset_of!(LiveEvent, kind), 4);
        assert_eq!(offset_of!(LiveEvent, time_ns), 8);
        assert_eq!(offset_of!(LiveEvent, cycle), 16);
        assert_eq!(offset_of!(LiveEvent, seq), 24);
        assert_eq!(offset_of!(LiveEvent, phase), 32);
        assert_eq!(offset_of!(LiveEvent, fault_flags), 36);
        assert_eq!(offset_of!(LiveEvent, text), 40);
        // SAFETY: reading the type name has no preconditions.
        assert_eq!(unsafe { LiveEvent::type_name() }, LIVE_EVENT_TYPE_NAME);
    }

    #[test]
    fn text_is_truncated_on_a_char_boundary() {
        let long = "é".repeat(60); // 120 bytes, 2 per char
        let e = LiveEvent::new(EventKind::Fault, 1, 2, 7, 0, &long);
        let t = e.text();
        assert_eq!(t.len(), EVENT_TEXT_LEN);
        assert!(t.chars().all(|c| c == 'é'));
        let odd = format!("x{long}"); // a 2-byte char straddles byte 88
        assert_eq!(
            LiveEvent::new(EventKind::Fault, 1, 2, 7, 0, &odd)
                .text()
                .len(),
            EVENT_TEXT_LEN - 1
        );
        assert_eq!(
            LiveEvent::new(EventKind::PhaseChanged, 0, 0, 3, 0, "ok").text(),
            "ok"
        );
    }
}
