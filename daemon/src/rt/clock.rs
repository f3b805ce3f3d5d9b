//! CLOCK_MONOTONIC in nanoseconds and absolute-deadline sleeps (`clock_nanosleep` with TIMER_ABSTIME).
//! tokio's timers have millisecond granularity and are not used for the control cycle.

/// Nanoseconds on CLOCK_MONOTONIC.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// CLOCK_REALTIME − CLOCK_MONOTONIC [ns], now: added to a monotonic time it gives the Unix time
/// that time had when this was taken. The real-time clock is read between two monotonic readings
/// and paired with their midpoint.
pub fn unix_minus_monotonic_ns() -> i64 {
    let before = now_ns();
    let unix = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let after = now_ns();
    let mono = u128::from(before) + u128::from(after.saturating_sub(before)) / 2;
    i64::try_from(unix as i128 - mono as i128).unwrap_or(0)
}

/// Sleep until CLOCK_MONOTONIC reaches `deadline_ns` (returns at once if it has passed). Interrupted sleeps
/// are resumed, so the call returns only at or after the deadline.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; with TIMER_ABSTIME the remainder pointer may be null.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleeps_until_at_least_the_deadline() {
        let start = now_ns();
        let deadline = start + 3_000_000;
        sleep_until_ns(deadline);
        assert!(now_ns() >= deadline);
        // A deadline in the past returns immediately (no assertion on how fast: VMs stall).
        sleep_until_ns(start);
    }
}
