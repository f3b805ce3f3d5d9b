//! The CiA 402 power state machine as the master sees it: statusword decoding and controlword
//! commands.

use std::fmt;

/// A CiA 402 drive state, decoded from the statusword.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum State {
    /// Not ready to switch on (initialising).
    NotReadyToSwitchOn,
    /// Switch on disabled.
    SwitchOnDisabled,
    /// Ready to switch on.
    ReadyToSwitchOn,
    /// Switched on (power stage on, no torque).
    SwitchedOn,
    /// Operation enabled (torque follows the set-point).
    OperationEnabled,
    /// Quick stop active.
    QuickStopActive,
    /// Fault reaction active.
    FaultReactionActive,
    /// Fault.
    Fault,
    /// A statusword that matches no state.
    Unknown,
}

impl State {
    /// Decode the state bits (0–3, 5, 6) of a statusword.
    pub fn from_statusword(sw: u16) -> Self {
        match (sw & 0x4F, sw & 0x6F) {
            (0x00, _) => Self::NotReadyToSwitchOn,
            (0x40, _) => Self::SwitchOnDisabled,
            (0x0F, _) => Self::FaultReactionActive,
            (0x08, _) => Self::Fault,
            (_, 0x21) => Self::ReadyToSwitchOn,
            (_, 0x23) => Self::SwitchedOn,
            (_, 0x27) => Self::OperationEnabled,
            (_, 0x07) => Self::QuickStopActive,
            _ => Self::Unknown,
        }
    }

    /// The state bits a drive reports in this state (quick-stop bit 5 set where it is "not active").
    pub fn statusword_bits(self) -> u16 {
        match self {
            Self::NotReadyToSwitchOn => 0x0000,
            Self::SwitchOnDisabled => 0x0040,
            Self::ReadyToSwitchOn => 0x0021,
            Self::SwitchedOn => 0x0023,
            Self::OperationEnabled => 0x0027,
            Self::QuickStopActive => 0x0007,
            Self::FaultReactionActive => 0x000F,
            Self::Fault => 0x0008,
            Self::Unknown => 0x0000,
        }
    }

    /// Whether the power stage may produce torque in this state.
    pub fn torque_possible(self) -> bool {
        matches!(
            self,
            Self::OperationEnabled | Self::QuickStopActive | Self::FaultReactionActive
        )
    }

    /// Human-readable name as in CiA 402.
    pub fn name(self) -> &'static str {
        match self {
            Self::NotReadyToSwitchOn => "Not ready to switch on",
            Self::SwitchOnDisabled => "Switch on disabled",
            Self::ReadyToSwitchOn => "Ready to switch on",
            Self::SwitchedOn => "Switched on",
            Self::OperationEnabled => "Operation enabled",
            Self::QuickStopActive => "Quick stop active",
            Self::FaultReactionActive => "Fault reaction active",
            Self::Fault => "Fault",
            Self::Unknown => "unknown state",
        }
    }
}

impl fmt::Display for State {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Statusword bit 4: voltage enabled.
pub const SW_VOLTAGE_ENABLED: u16 = 1 << 4;
/// Statusword bit 7: warning.
pub const SW_WARNING: u16 = 1 << 7;
/// Statusword bit 9: remote (controlled over the network).
pub const SW_REMOTE: u16 = 1 << 9;
/// Statusword bit 10: target reached.
pub const SW_TARGET_REACHED: u16 = 1 << 10;

/// A device control command, written to the controlword.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// Shutdown: → Ready to switch on.
    Shutdown,
    /// Switch on: → Switched on.
    SwitchOn,
    /// Enable operation: → Operation enabled.
    EnableOperation,
    /// Disable operation: Operation enabled → Switched on.
    DisableOperation,
    /// Disable voltage: → Switch on disabled.
    DisableVoltage,
    /// Quick stop: Operation enabled → Quick stop active; others → Switch on disabled.
    QuickStop,
    /// Fault reset (rising edge of bit 7): Fault → Switch on disabled.
    FaultReset,
}

impl Command {
    /// The controlword value (bits 0–3 and 7).
    pub fn controlword(self) -> u16 {
        match self {
            Self::Shutdown => 0x0006,
            Self::SwitchOn | Self::DisableOperation => 0x0007,
            Self::EnableOperation => 0x000F,
            Self::DisableVoltage => 0x0000,
            Self::QuickStop => 0x0002,
            Self::FaultReset => 0x0080,
        }
    }

    /// The state a drive in `from` reaches after this command, per the CiA 402 transition table;
    /// `None` if the command does not apply in `from`.
    pub fn target(self, from: State) -> Option<State> {
        use State::*;
        Some(match (self, from) {
            (Self::Shutdown, SwitchOnDisabled | SwitchedOn | OperationEnabled) => ReadyToSwitchOn, // 2, 6, 8
            (Self::SwitchOn, ReadyToSwitchOn) => SwitchedOn, // 3
            (Self::EnableOperation, SwitchedOn) => OperationEnabled, // 4
            (Self::EnableOperation, QuickStopActive) => OperationEnabled, // 16
            (Self::DisableOperation, OperationEnabled) => SwitchedOn, // 5
            (
                Self::DisableVoltage,
                ReadyToSwitchOn | SwitchedOn | OperationEnabled | QuickStopActive,
            ) => {
                SwitchOnDisabled // 7, 10, 9, 12
            }
            (Self::QuickStop, ReadyToSwitchOn | SwitchedOn) => SwitchOnDisabled, // 7, 10
            (Self::QuickStop, OperationEnabled) => QuickStopActive,              // 11
            (Self::FaultReset, Fault) => SwitchOnDisabled,                       // 15
            _ => return None,
        })
    }
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            Self::Shutdown => "shutdown",
            Self::SwitchOn => "switch on",
            Self::EnableOperation => "enable operation",
            Self::DisableOperation => "disable operation",
            Self::DisableVoltage => "disable voltage",
            Self::QuickStop => "quick stop",
            Self::FaultReset => "fault reset",
        };
        write!(f, "{name} (controlword {:#06x})", self.controlword())
    }
}

/// The next command on the way from `from` to Operation enabled, or `None` when there or when the
/// drive must be waited for (Not ready to switch on, Fault reaction active).
pub fn next_towards_enabled(from: State) -> Option<Command> {
    match from {
        State::Fault => Some(Command::FaultReset),
        State::SwitchOnDisabled => Some(Command::Shutdown),
        State::ReadyToSwitchOn => Some(Command::SwitchOn),
        State::SwitchedOn => Some(Command::EnableOperation),
        State::QuickStopActive => Some(Command::DisableVoltage),
        State::OperationEnabled
        | State::NotReadyToSwitchOn
        | State::FaultReactionActive
        | State::Unknown => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [State; 8] = [
        State::NotReadyToSwitchOn,
        State::SwitchOnDisabled,
        State::ReadyToSwitchOn,
        State::SwitchedOn,
        State::OperationEnabled,
        State::QuickStopActive,
        State::FaultReactionActive,
        State::Fault,
    ];

    #[test]
    fn statusword_bits_decode_back_with_other_bits_set() {
        for s in ALL {
            let sw = s.statusword_bits() | SW_REMOTE | SW_TARGET_REACHED | SW_WARNING;
            let sw = if s.statusword_bits() & 0x0F == 0x00 {
                sw
            } else {
                sw | SW_VOLTAGE_ENABLED
            };
            assert_eq!(State::from_statusword(sw), s, "{sw:#06x}");
        }
        assert_eq!(
            State::from_statusword(0x0637),
            State::OperationEnabled,
            "typical EPOS word"
        );
        assert_eq!(State::from_statusword(0x0001), State::Unknown);
    }

    #[test]
    fn path_to_enabled_reaches_it_from_every_state() {
        for start in ALL {
            let mut s = if start == State::FaultReactionActive {
                State::Fault
            } else {
                start
            };
            if s == State::NotReadyToSwitchOn {
                s = State::SwitchOnDisabled; // the drive moves on by itself (transition 1)
            }
            for _ in 0..5 {
                match next_towards_enabled(s) {
                    Some(c) => s = c.target(s).unwrap_or_else(|| panic!("{c} from {s}")),
                    None => break,
                }
            }
            assert_eq!(s, State::OperationEnabled, "from {start}");
        }
    }

    #[test]
    fn commands_that_do_not_apply_have_no_target() {
        assert_eq!(Command::SwitchOn.target(State::SwitchOnDisabled), None);
        assert_eq!(
            Command::EnableOperation.target(State::ReadyToSwitchOn),
            None
        );
        assert_eq!(Command::FaultReset.target(State::OperationEnabled), None);
        assert_eq!(
            Command::QuickStop.target(State::OperationEnabled),
            Some(State::QuickStopActive)
        );
    }
}
