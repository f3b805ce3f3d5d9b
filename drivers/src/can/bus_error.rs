//! What a SocketCAN error frame means for a session: the controller's report decoded (by the
//! `socketcan` crate) and judged.
//!
//! A CAN controller reports its own trouble as error frames, but only to a socket that asks for them
//! with an error filter ([`ERROR_FILTER`]). Two conditions end the link: **bus-off** (the
//! controller has stopped taking part in the bus) and **error-passive** (its error counters passed
//! 127: it can no longer signal errors, and frames may be lost without a trace). Everything else
//! (warning level, protocol violations, missing acknowledgements, overflows, transceiver faults,
//! a restart) is counted and logged: the heartbeat and set-point watchdogs still catch a drive that
//! stops being heard.

use socketcan::errors::CanError as ControllerError;
use socketcan::errors::{ControllerProblems, ErrorCause};

/// The error classes a transport asks the kernel for: all but lost arbitration, which is normal
/// bus traffic when several nodes send at once.
pub const ERROR_FILTER: u32 = libc::CAN_ERR_MASK & !libc::CAN_ERR_LOSTARB;

/// What an error frame means.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusCondition {
    /// The link can no longer be trusted: the experiment must end (bus-off, error-passive).
    Fatal(String),
    /// Worth knowing, not a reason to stop.
    Degraded(String),
}

/// Judge one decoded error frame.
pub fn judge(error: &ControllerError) -> BusCondition {
    let text = error.to_string();
    if error.is_bus_off() {
        return BusCondition::Fatal(format!("bus-off ({text})"));
    }
    let passive = ControllerProblems::RX_PASSIVE | ControllerProblems::TX_PASSIVE;
    let controller = error.causes().find_map(|c| match c {
        ErrorCause::Controller(p) => Some(*p),
        _ => None,
    });
    if controller.is_some_and(|p| p.intersects(passive)) {
        return BusCondition::Fatal(format!("error-passive ({text})"));
    }
    BusCondition::Degraded(text)
}

#[cfg(test)]
mod tests {
    use socketcan::CanErrorFrame;

    use super::*;

    fn frame(class: u32, data: [u8; 8]) -> ControllerError {
        CanErrorFrame::new_error(class, &data)
            .expect("an error frame")
            .into_error()
    }

    #[test]
    fn bus_off_and_error_passive_end_the_link_the_rest_does_not() {
        assert!(matches!(
            judge(&frame(libc::CAN_ERR_BUSOFF, [0; 8])),
            BusCondition::Fatal(t) if t.starts_with("bus-off")
        ));
        for passive in [libc::CAN_ERR_CRTL_RX_PASSIVE, libc::CAN_ERR_CRTL_TX_PASSIVE] {
            let mut data = [0u8; 8];
            data[1] = passive as u8;
            assert!(matches!(
                judge(&frame(libc::CAN_ERR_CRTL, data)),
                BusCondition::Fatal(t) if t.starts_with("error-passive")
            ));
        }
        let mut warning = [0u8; 8];
        warning[1] = (libc::CAN_ERR_CRTL_RX_WARNING | libc::CAN_ERR_CRTL_TX_WARNING) as u8;
        for (class, data) in [
            (libc::CAN_ERR_CRTL, warning),
            (libc::CAN_ERR_ACK, [0; 8]),
            (libc::CAN_ERR_RESTARTED, [0; 8]),
            (libc::CAN_ERR_TX_TIMEOUT, [0; 8]),
            (libc::CAN_ERR_PROT, [0, 0, 0x08, 0x02, 0, 0, 0, 0]),
        ] {
            assert!(
                matches!(judge(&frame(class, data)), BusCondition::Degraded(_)),
                "class {class:#x}"
            );
        }
    }

    #[test]
    fn the_filter_asks_for_bus_off_and_controller_reports_but_not_lost_arbitration() {
        for class in [
            libc::CAN_ERR_BUSOFF,
            libc::CAN_ERR_CRTL,
            libc::CAN_ERR_RESTARTED,
        ] {
            assert_eq!(ERROR_FILTER & class, class);
        }
        assert_eq!(ERROR_FILTER & libc::CAN_ERR_LOSTARB, 0);
    }
}
