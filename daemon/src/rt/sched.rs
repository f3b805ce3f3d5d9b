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
    set_policy(libc::SCHED_FIFO, priority)
}

/// The calling thread's scheduling policy and priority, put back when the guard is dropped.
///
/// Threads inherit their creator's policy. A thread that raises itself to SCHED_FIFO for a while
/// (the session thread) keeps the guard so that it returns to what it was; the ordinary threads it
/// spawns call [`set_normal_policy`] first, or are spawned inside [`with_normal_policy`] when a
/// library spawns them.
#[derive(Debug)]
pub struct SchedGuard {
    policy: libc::c_int,
    priority: libc::c_int,
}

impl SchedGuard {
    /// Save the calling thread's policy and priority.
    pub fn save() -> Self {
        let mut policy = libc::SCHED_OTHER;
        let mut param = libc::sched_param { sched_priority: 0 };
        // SAFETY: both out-pointers are valid for writes; pthread_self() is the calling thread.
        let rc =
            unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
        if rc != 0 {
            policy = libc::SCHED_OTHER;
            param.sched_priority = 0;
        }
        Self {
            policy,
            priority: param.sched_priority,
        }
    }

    /// Whether the saved policy is SCHED_FIFO.
    pub fn was_fifo(&self) -> bool {
        self.policy == libc::SCHED_FIFO
    }
}

impl Drop for SchedGuard {
    fn drop(&mut self) {
        set_policy(self.policy, self.priority);
    }
}

fn set_policy(policy: libc::c_int, priority: libc::c_int) -> bool {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pthread_self() is the calling thread.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), policy, &param) == 0 }
}

/// Put the calling thread on the default scheduler (SCHED_OTHER). A thread spawned by a real-time
/// thread calls this first if it is meant to be ordinary (threads inherit their creator's policy).
pub fn set_normal_policy() -> bool {
    set_policy(libc::SCHED_OTHER, 0)
}

/// Run `f` with the calling thread at the default scheduler, then restore its policy: threads that
/// `f` spawns (e.g. inside a library) start as ordinary threads whatever the caller's priority. The
/// caller itself runs ordinary meanwhile, so this is for set-up steps that are not time-critical.
pub fn with_normal_policy<T>(f: impl FnOnce() -> T) -> T {
    let _restore = SchedGuard::save();
    set_normal_policy();
    f()
}

/// Restrict the calling thread, and every thread it spawns from now on, to the given CPUs
/// (`sched_setaffinity`). The daemon calls this on its main thread before it starts any other
/// thread, so that the control thread, the I/O runtime, logger, recorder and an in-process simulated
/// bench all share the CPUs named: on a virtual machine a wake-up across CPUs costs an
/// inter-processor interrupt, which is the largest part of the daemon's CPU time there (see
/// docs/performance.md). An empty list allows every CPU again.
pub fn pin_to_cpus(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: cpu_set_t is plain data; all-zero is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let limit = 8 * std::mem::size_of::<libc::cpu_set_t>();
    // Bits of CPUs that are not online are ignored by the kernel, as long as one named CPU is.
    let all: Vec<usize> = if cpus.is_empty() {
        (0..limit).collect()
    } else {
        cpus.to_vec()
    };
    for &c in &all {
        if c >= limit {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("CPU {c} is beyond the {limit} a CPU set can name"),
            ));
        }
        // SAFETY: `c` is below the set's capacity, checked above.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: `set` is a valid cpu_set_t of the size passed; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The CPU the calling thread is running on now (`sched_getcpu`).
pub fn current_cpu() -> std::io::Result<usize> {
    // SAFETY: sched_getcpu has no preconditions.
    let c = unsafe { libc::sched_getcpu() };
    usize::try_from(c).map_err(|_| std::io::Error::last_os_error())
}

/// How many CPUs the kernel has online (0 if it cannot say).
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    usize::try_from(unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }).unwrap_or(0)
}

/// The CPUs the calling thread may run on.
pub fn current_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data; all-zero is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is valid for writes of the size passed; pid 0 is the calling thread.
    let rc =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        return Vec::new();
    }
    let limit = 8 * std::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: every index is below the set's capacity.
    (0..limit)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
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

/// Let a write beyond the file-size limit (`RLIMIT_FSIZE`) fail with `EFBIG` instead of killing
/// the process: call it at the start of `main`, before any thread is started.
///
/// By default the kernel sends `SIGXFSZ`, whose default action terminates the process at once —
/// with the motor enabled, that would skip the whole fault path: no torque zero from the cycle, no
/// quick stop, no safe stop by SDO (only the drive's own set-point deadline would remove the
/// torque), no report. Ignored, the recording's writer gets an ordinary error and the session ends
/// through the fault path like any other write failure. A bench PC can hit such a limit (a limit
/// set by a service manager, a shell's `ulimit -f`), so `leg` and `legd` always ignore it.
/// The disposition is inherited by child processes, which then see `EFBIG` as well.
pub fn ignore_file_size_signal() {
    // SAFETY: `signal` with `SIG_IGN` installs no handler (no code runs on delivery) and only
    // changes this process's disposition of SIGXFSZ; it is called before threads are started.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy_of_new_thread() -> libc::c_int {
        std::thread::spawn(|| SchedGuard::save().policy)
            .join()
            .unwrap_or(-1)
    }

    #[test]
    fn pinning_applies_to_the_thread_and_is_inherited_and_an_empty_list_unpins() {
        std::thread::spawn(|| {
            let before = current_cpus();
            assert!(!before.is_empty());
            let target = *before.last().unwrap_or(&0);
            pin_to_cpus(&[target]).unwrap();
            assert_eq!(current_cpus(), vec![target]);
            assert_eq!(
                current_cpu().unwrap(),
                target,
                "runs on the CPU it is pinned to"
            );
            let inherited = std::thread::spawn(current_cpus).join().unwrap();
            assert_eq!(
                inherited,
                vec![target],
                "a spawned thread inherits the pinning"
            );
            pin_to_cpus(&[]).unwrap();
            // Every CPU the thread had before is allowed again (a cgroup may allow fewer than are
            // online).
            let after = current_cpus();
            assert!(
                before.iter().all(|c| after.contains(c)),
                "{before:?} ⊄ {after:?}"
            );
        })
        .join()
        .unwrap();
    }

    #[test]
    fn pinning_to_a_cpu_that_does_not_exist_is_an_error() {
        std::thread::spawn(|| {
            assert!(pin_to_cpus(&[100_000]).is_err());
            // A CPU number inside the set's range but not online is refused by the kernel.
            assert!(pin_to_cpus(&[1000]).is_err());
        })
        .join()
        .unwrap();
    }

    #[test]
    fn threads_spawned_under_with_normal_policy_do_not_inherit_fifo_and_the_guard_restores() {
        std::thread::spawn(|| {
            let before = SchedGuard::save();
            assert!(!before.was_fifo());
            {
                let _restore = SchedGuard::save();
                if !try_fifo(5) {
                    // Not permitted here: nothing to inherit, and nothing to restore.
                    assert_eq!(policy_of_new_thread(), libc::SCHED_OTHER);
                    return;
                }
                assert_eq!(policy_of_new_thread(), libc::SCHED_FIFO, "inherited");
                assert_eq!(with_normal_policy(policy_of_new_thread), libc::SCHED_OTHER);
                assert!(SchedGuard::save().was_fifo(), "the caller is FIFO again");
            }
            assert!(!SchedGuard::save().was_fifo(), "restored on drop");
        })
        .join()
        .expect("test thread");
    }
}
