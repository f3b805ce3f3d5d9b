//! A deterministic live-state generator for `leg live-demo`, the tests and the Python example's check:
//! every field is a pure function of the cycle counter, so a subscriber's values can be verified exactly.

use super::state::{ExperimentPhase, LiveState, fault};

/// Cycles per demo phase.
pub const CYCLES_PER_PHASE: u64 = 50;

/// The demo phase of `cycle`: the phases cycle through Idle … Aborted, [`CYCLES_PER_PHASE`] each.
pub fn demo_phase(cycle: u64) -> ExperimentPhase {
    let all = ExperimentPhase::ALL;
    all[((cycle / CYCLES_PER_PHASE) % all.len() as u64) as usize]
}

/// The demo state of `cycle` at `time_ns`. `publish_time_ns` is left 0 (the publisher stamps it).
pub fn demo_state(cycle: u64, time_ns: u64) -> LiveState {
    let c = cycle as f64;
    let phase = demo_phase(cycle);
    let estimate_valid = cycle.is_multiple_of(2);
    let nan_unless_valid = |v: f64| if estimate_valid { v } else { f64::NAN };
    LiveState {
        time_ns,
        cycle,
        q2_optical: 0.3 * (0.01 * c).sin(),
        q1_hall: -0.2 * (0.007 * c).cos(),
        q2_hall: 0.3 * (0.01 * c).sin() + 1.0e-4,
        accel: [0.5 * (0.02 * c).sin(), 9.81 - 0.01 * (c % 7.0), -0.003 * c],
        gyro: [1.0e-3 * c, -2.0e-3 * c, 0.1 * (0.03 * c).cos()],
        motor_current: 0.25 * (0.05 * c).sin(),
        knee_torque_measured: 0.9 * (0.05 * c).sin(),
        knee_torque_commanded: 1.0 * (0.05 * c).sin(),
        phase: phase as u32,
        fault_flags: if phase == ExperimentPhase::Aborted {
            fault::DRIVE_EMCY | fault::CYCLE_STALL
        } else {
            0
        },
        estimate_q1: nan_unless_valid(-0.2 * (0.007 * c).cos() + 0.001),
        estimate_q2: nan_unless_valid(0.3 * (0.01 * c).sin() - 0.001),
        estimate_dq1: nan_unless_valid(0.0014 * (0.007 * c).sin()),
        estimate_dq2: nan_unless_valid(0.003 * (0.01 * c).cos()),
        estimate_valid: u32::from(estimate_valid),
        ..LiveState::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_state_is_compatible_and_cycles_through_all_phases() {
        let s = demo_state(3, 42);
        assert!(s.is_compatible());
        assert_eq!((s.cycle, s.time_ns), (3, 42));
        let mut seen: Vec<u32> = (0..8 * CYCLES_PER_PHASE)
            .map(|c| demo_phase(c) as u32)
            .collect();
        seen.dedup();
        assert_eq!(seen, (0..8).collect::<Vec<u32>>());
        assert_eq!(
            demo_state(7 * CYCLES_PER_PHASE, 0).fault_flags,
            fault::DRIVE_EMCY | fault::CYCLE_STALL
        );
        assert_eq!(demo_state(1, 0).estimate_valid, 0);
        assert!(demo_state(1, 0).estimate_q1.is_nan());
    }
}
