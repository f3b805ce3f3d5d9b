//! The drive side of the CiA 402 power state machine (used by the mocked drive): controlword in,
//! state and statusword out.

use super::state::{SW_REMOTE, SW_VOLTAGE_ENABLED, SW_WARNING, State};

/// The device-side state machine. Starts in Not ready to switch on and moves to Switch on disabled
/// by itself (transition 1) on [`DeviceStateMachine::initialised`].
#[derive(Debug, Clone)]
pub struct DeviceStateMachine {
    state: State,
    last_controlword: u16,
    refuse_leaving: Option<State>,
    warning: bool,
    transitions: Vec<(State, State)>,
}

impl Default for DeviceStateMachine {
    fn default() -> Self {
        Self::new()
    }
}

impl DeviceStateMachine {
    /// A device in Not ready to switch on.
    pub fn new() -> Self {
        Self {
            state: State::NotReadyToSwitchOn,
            last_controlword: 0,
            refuse_leaving: None,
            warning: false,
            transitions: Vec::new(),
        }
    }

    /// Back to Not ready to switch on (a reset), keeping injected behaviour (refusal, warning).
    pub fn reset(&mut self) {
        self.state = State::NotReadyToSwitchOn;
        self.last_controlword = 0;
    }

    /// Current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// Every state change so far, in order.
    pub fn transitions(&self) -> &[(State, State)] {
        &self.transitions
    }

    /// The last controlword received.
    pub fn last_controlword(&self) -> u16 {
        self.last_controlword
    }

    /// Make the device ignore commands that would leave `state` (`None`: obey every command). A
    /// fault still moves it to Fault.
    pub fn refuse_leaving(&mut self, state: Option<State>) {
        self.refuse_leaving = state;
    }

    /// Set the statusword's warning bit.
    pub fn set_warning(&mut self, on: bool) {
        self.warning = on;
    }

    fn go(&mut self, to: State) {
        if to != self.state {
            self.transitions.push((self.state, to));
            self.state = to;
        }
    }

    /// Initialisation finished (transition 1).
    pub fn initialised(&mut self) {
        if self.state == State::NotReadyToSwitchOn {
            self.go(State::SwitchOnDisabled);
        }
    }

    /// A fault occurred (transition 13, then 14 when the reaction completes: immediate here).
    pub fn fault(&mut self) {
        if self.state != State::Fault {
            self.go(State::FaultReactionActive);
            self.go(State::Fault);
        }
    }

    /// Apply a received controlword; returns the new state.
    pub fn apply(&mut self, cw: u16) -> State {
        let reset_edge = cw & 0x80 != 0 && self.last_controlword & 0x80 == 0;
        self.last_controlword = cw;
        let from = self.state;
        let to = match from {
            State::Fault if reset_edge => State::SwitchOnDisabled, // 15
            State::Fault
            | State::FaultReactionActive
            | State::NotReadyToSwitchOn
            | State::Unknown => from,
            _ if cw & 0x80 != 0 => from, // fault reset bit outside Fault: no transition
            _ => {
                let disable_voltage = cw & 0x02 == 0;
                let quick_stop = !disable_voltage && cw & 0x04 == 0;
                let shutdown = !disable_voltage && !quick_stop && cw & 0x01 == 0;
                let enable = cw & 0x0F == 0x0F;
                match from {
                    State::SwitchOnDisabled if shutdown => State::ReadyToSwitchOn, // 2
                    State::ReadyToSwitchOn if disable_voltage || quick_stop => {
                        State::SwitchOnDisabled
                    } // 7
                    State::ReadyToSwitchOn if enable => State::OperationEnabled,   // 3 + 4
                    State::ReadyToSwitchOn if cw & 0x0F == 0x07 => State::SwitchedOn, // 3
                    State::SwitchedOn if disable_voltage || quick_stop => State::SwitchOnDisabled, // 10
                    State::SwitchedOn if shutdown => State::ReadyToSwitchOn, // 6
                    State::SwitchedOn if enable => State::OperationEnabled,  // 4
                    State::OperationEnabled if disable_voltage => State::SwitchOnDisabled, // 9
                    State::OperationEnabled if quick_stop => State::QuickStopActive, // 11
                    State::OperationEnabled if shutdown => State::ReadyToSwitchOn, // 8
                    State::OperationEnabled if cw & 0x0F == 0x07 => State::SwitchedOn, // 5
                    State::QuickStopActive if disable_voltage => State::SwitchOnDisabled, // 12
                    State::QuickStopActive if enable => State::OperationEnabled, // 16
                    s => s,
                }
            }
        };
        if self.refuse_leaving == Some(from) && to != State::Fault {
            return from;
        }
        self.go(to);
        self.state
    }

    /// The statusword in the current state.
    pub fn statusword(&self) -> u16 {
        let mut sw = self.state.statusword_bits() | SW_REMOTE;
        if matches!(
            self.state,
            State::ReadyToSwitchOn
                | State::SwitchedOn
                | State::OperationEnabled
                | State::QuickStopActive
                | State::FaultReactionActive
        ) {
            sw |= SW_VOLTAGE_ENABLED;
        }
        if self.warning {
            sw |= SW_WARNING;
        }
        sw
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cia402::state::Command;

    #[test]
    fn device_follows_the_master_side_transition_table() {
        let all = [
            State::SwitchOnDisabled,
            State::ReadyToSwitchOn,
            State::SwitchedOn,
            State::OperationEnabled,
            State::QuickStopActive,
            State::Fault,
        ];
        let cmds = [
            Command::Shutdown,
            Command::SwitchOn,
            Command::EnableOperation,
            Command::DisableOperation,
            Command::DisableVoltage,
            Command::QuickStop,
            Command::FaultReset,
        ];
        for from in all {
            for c in cmds {
                let Some(expected) = c.target(from) else {
                    continue;
                };
                let mut d = DeviceStateMachine::new();
                d.state = from;
                assert_eq!(d.apply(c.controlword()), expected, "{c} from {from}");
                assert_eq!(State::from_statusword(d.statusword()), expected);
            }
        }
    }

    #[test]
    fn fault_reset_needs_a_rising_edge_and_refusal_holds_the_state() {
        let mut d = DeviceStateMachine::new();
        d.initialised();
        d.fault();
        assert_eq!(d.state(), State::Fault);
        d.apply(0x80);
        assert_eq!(d.state(), State::SwitchOnDisabled);
        d.fault();
        assert_eq!(d.apply(0x80), State::Fault, "bit 7 still high: no edge");
        d.apply(0x00);
        assert_eq!(d.apply(0x80), State::SwitchOnDisabled);
        d.refuse_leaving(Some(State::SwitchOnDisabled));
        assert_eq!(d.apply(0x06), State::SwitchOnDisabled);
    }
}
