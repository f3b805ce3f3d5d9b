//! Real-time process set-up: SCHED_FIFO for the calling thread and `mlockall`, when permitted.
//! Neither is required: without them the daemon still runs, and says so.

/// What the set-up achieved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtSetup {
    /// SCHED_FIFO priority in effect, if it could be set.
    pub fifo_priority: Option<i32>,
    /// Whether current and future memory is locked.
    pub memory_locked: bool,
    /// Human-readable reasons for what failed.
    pub warnings: Vec<String>,
}

/// Make the calling thread SCHED_FIFO at `priority` if permitted (no memory locking); returns whether
/// it worked. Used for the I/O runtime's worker threads, which deliver the control cycle's data and
/// must not wait behind ordinary processes.
pub fn try_fifo(priority: i32) -> bool {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pthread_self() is the calling thread.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) == 0 }
}

/// Try to make the *calling thread* SCHED_FIFO at `priority` and lock all memory. Failures are returned as
/// warnings (to be logged), never as errors.
pub fn try_realtime(priority: i32) -> RtSetup {
    let mut warnings = Vec::new();
    // SAFETY: mlockall takes flags only.
    let memory_locked = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    if !memory_locked {
        warnings.push(format!(
            "mlockall failed: {} (page faults may delay cycles)",
            std::io::Error::last_os_error()
        ));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pthread_self() is the calling thread.
    let rc = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    let fifo_priority = if rc == 0 {
        Some(priority)
    } else {
        warnings.push(format!(
            "SCHED_FIFO priority {priority} not permitted: {} (running with the default scheduler)",
            std::io::Error::from_raw_os_error(rc)
        ));
        None
    };
    RtSetup {
        fifo_priority,
        memory_locked,
        warnings,
    }
}
