//! The monotonic clock every timestamp of the live-state records uses.

/// CLOCK_MONOTONIC now, in ns. Uses the vDSO: no system call, no allocation, safe in the control cycle.
/// The same clock as `time.monotonic_ns()` in Python and `clock_gettime(CLOCK_MONOTONIC)` in C.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC is always supported on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_ns_does_not_go_backwards_and_tracks_sleep() {
        let a = monotonic_ns();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = monotonic_ns();
        assert!(a > 0);
        assert!(b >= a + 5_000_000, "a={a} b={b}");
    }
}
