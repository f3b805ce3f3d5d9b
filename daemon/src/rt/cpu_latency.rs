//! A CPU wake-up latency limit held while a session runs (the kernel's CPU-latency PM QoS,
//! `/dev/cpu_dma_latency`), as `cyclictest` does by default.
//!
//! While a process keeps the device open with a limit written to it, the kernel's idle governor only
//! picks idle states that can be left within that many microseconds. With a limit of 0 an idle CPU
//! polls instead of halting. On bare metal that keeps a 1 kHz loop out of deep C-states; on a
//! virtual machine with the `haltpoll` cpuidle driver (this project's CI machines) it also keeps the
//! vCPU from exiting to the hypervisor on every halt, which is where most of the daemon's CPU time
//! went there (docs/performance.md). The price: an idle CPU spins instead of sleeping, so the
//! machine (or the VM's host) spends a full CPU on each core while the request is held. The daemon
//! therefore holds it only for the length of a session, and the benchmark reports the polling time.
//!
//! The kernel drops the request when the file is closed, also when the process dies, so a crashed
//! daemon cannot leave the machine spinning.
//!
//! A session pinned to some of the CPUs holds the limit on those only
//! ([`crate::rt::resume_latency`], through [`SessionLatency::hold`]), so that the other CPUs idle
//! as usual; the device here is the fallback, and the way for an unpinned session.

use std::fs::File;
use std::io::Write;
use std::path::Path;

use crate::rt::resume_latency::ResumeLatencyRequest;

/// The kernel's CPU-latency QoS device.
pub const DEVICE: &str = "/dev/cpu_dma_latency";

/// A held CPU wake-up latency limit; dropping it releases the limit.
#[derive(Debug)]
pub struct CpuLatencyRequest {
    /// Open for as long as the limit is to hold.
    _file: File,
    limit_us: u32,
}

/// Why a limit could not be held.
#[derive(Debug, thiserror::Error)]
#[error("holding a CPU wake-up latency limit of {limit_us} µs on {path}: {source}")]
pub struct CpuLatencyError {
    /// The limit asked for [µs].
    pub limit_us: u32,
    /// The device used.
    pub path: String,
    /// What the kernel said.
    #[source]
    pub source: std::io::Error,
}

impl CpuLatencyRequest {
    /// Ask for a wake-up latency of at most `limit_us` µs on every CPU, through [`DEVICE`].
    pub fn hold(limit_us: u32) -> Result<Self, CpuLatencyError> {
        Self::hold_on(Path::new(DEVICE), limit_us)
    }

    /// As [`hold`](Self::hold), on the device at `path`.
    pub fn hold_on(path: &Path, limit_us: u32) -> Result<Self, CpuLatencyError> {
        let err = |source| CpuLatencyError {
            limit_us,
            path: path.display().to_string(),
            source,
        };
        let value = i32::try_from(limit_us).map_err(|_| {
            err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "the limit does not fit the kernel's 32-bit value",
            ))
        })?;
        let mut file = File::options().write(true).open(path).map_err(err)?;
        // The device takes the limit as a native-endian 32-bit integer.
        file.write_all(&value.to_ne_bytes()).map_err(err)?;
        Ok(Self {
            _file: file,
            limit_us,
        })
    }

    /// The limit held [µs].
    pub fn limit_us(&self) -> u32 {
        self.limit_us
    }
}

/// What became of a session's limit: not asked for, held (on the session's CPUs or on all), or
/// refused by the kernel.
#[derive(Debug)]
pub enum SessionLatency {
    /// No limit was asked for.
    NotAsked,
    /// The limit is held on the session's own CPUs until this value is dropped.
    HeldOnCpus(ResumeLatencyRequest),
    /// The limit is held on every CPU until this value is dropped.
    Held(CpuLatencyRequest),
    /// The limit could not be held (the error, for the session's warnings).
    Refused(String),
}

impl SessionLatency {
    /// Hold `limit_us` if given, for a session running on `cpus`: on those CPUs only when they are
    /// fewer than the machine's (per-CPU QoS, [`crate::rt::resume_latency`]), else — or when the
    /// per-CPU files cannot be written — on every CPU through [`DEVICE`]. A refusal is logged and
    /// kept, never an error.
    pub fn hold(limit_us: Option<u32>, cpus: &[usize]) -> Self {
        // CPUs a crashed daemon left polling are given back first (cheap: one directory read).
        crate::rt::resume_latency::restore_leftovers_logged();
        let Some(us) = limit_us else {
            return Self::NotAsked;
        };
        if !cpus.is_empty() && cpus.len() < crate::rt::sched::online_cpus() {
            match ResumeLatencyRequest::hold(cpus, us) {
                Ok(r) => return Self::HeldOnCpus(r),
                Err(e) => tracing::info!("{e}; holding the limit on every CPU instead"),
            }
        }
        match CpuLatencyRequest::hold(us) {
            Ok(r) => Self::Held(r),
            Err(e) => {
                tracing::warn!("{e} (idle CPUs may be slow to wake)");
                Self::Refused(e.to_string())
            }
        }
    }

    /// The limit held [µs], if any.
    pub fn limit_us(&self) -> Option<u32> {
        match self {
            Self::Held(r) => Some(r.limit_us()),
            Self::HeldOnCpus(r) => Some(r.limit_us()),
            _ => None,
        }
    }

    /// The CPUs the limit is held on; `None` when it is held on every CPU or not at all.
    pub fn cpus(&self) -> Option<Vec<usize>> {
        match self {
            Self::HeldOnCpus(r) => Some(r.cpus()),
            _ => None,
        }
    }

    /// Why the limit asked for is not held, if it is not.
    pub fn warning(&self) -> Option<&str> {
        match self {
            Self::Refused(w) => Some(w),
            _ => None,
        }
    }

    /// One line for the recording.
    pub fn note(&self) -> String {
        match self {
            Self::NotAsked => "no CPU wake-up latency limit asked for".to_string(),
            Self::Held(r) => format!(
                "CPU wake-up latency limit {} µs held on every CPU ({DEVICE})",
                r.limit_us()
            ),
            Self::HeldOnCpus(r) => format!(
                "CPU wake-up latency limit {} µs held on CPUs {:?} (pm_qos_resume_latency_us; the other CPUs idle as usual)",
                r.limit_us(),
                r.cpus()
            ),
            Self::Refused(w) => format!("not held: {w}"),
        }
    }
}

/// CPU time spent polling in the idle loop so far, per CPU [µs] (cpuidle state `POLL`; CPUs without
/// such a state are left out). The benchmark reports its growth as the cost of a held limit.
pub fn idle_poll_time_us() -> Vec<(usize, u64)> {
    let mut out = Vec::new();
    let Ok(cpus) = std::fs::read_dir("/sys/devices/system/cpu") else {
        return out;
    };
    let mut cpus: Vec<usize> = cpus
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.strip_prefix("cpu")?.parse().ok())
        .collect();
    cpus.sort_unstable();
    for cpu in cpus {
        let base = format!("/sys/devices/system/cpu/cpu{cpu}/cpuidle");
        let Ok(states) = std::fs::read_dir(&base) else {
            continue;
        };
        for s in states.flatten() {
            let p = s.path();
            let name = std::fs::read_to_string(p.join("name")).unwrap_or_default();
            if name.trim() == "POLL"
                && let Some(t) = std::fs::read_to_string(p.join("time"))
                    .ok()
                    .and_then(|t| t.trim().parse::<u64>().ok())
            {
                out.push((cpu, t));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    /// The limit in force on the machine now (the smallest of all held requests) [µs].
    fn current_limit_us() -> std::io::Result<i32> {
        let mut b = [0u8; 4];
        File::open(DEVICE)?.read_exact(&mut b)?;
        Ok(i32::from_ne_bytes(b))
    }

    /// This process's open files that are [`DEVICE`].
    fn open_requests_of_this_process() -> usize {
        let Ok(dir) = std::fs::read_dir("/proc/self/fd") else {
            return 0;
        };
        dir.flatten()
            .filter(|e| std::fs::read_link(e.path()).is_ok_and(|t| t == Path::new(DEVICE)))
            .count()
    }

    /// Whether this process may open the device for writing, probed without this module.
    fn device_writable() -> bool {
        File::options().write(true).open(DEVICE).is_ok()
    }

    #[test]
    fn a_held_limit_is_in_force_and_dropping_it_closes_the_device() {
        if !device_writable() {
            // Not permitted (only root may open it) or no such device: the request fails with a
            // reason naming the device, never silently.
            let e = CpuLatencyRequest::hold(0).unwrap_err();
            assert!(e.to_string().contains(DEVICE), "{e}");
            return;
        }
        let before = open_requests_of_this_process();
        let req = CpuLatencyRequest::hold(0).unwrap();
        assert_eq!(req.limit_us(), 0);
        // The aggregate is the smallest request: with ours held it is 0, whoever else holds one.
        assert_eq!(current_limit_us().unwrap(), 0);
        assert_eq!(open_requests_of_this_process(), before + 1);
        drop(req);
        assert_eq!(open_requests_of_this_process(), before);
    }

    #[test]
    fn a_missing_device_is_an_error_naming_it() {
        let e =
            CpuLatencyRequest::hold_on(Path::new("/nonexistent/cpu_dma_latency"), 0).unwrap_err();
        assert_eq!(e.source.kind(), std::io::ErrorKind::NotFound);
        let text = e.to_string();
        assert!(
            text.contains("/nonexistent/cpu_dma_latency") && text.contains("0 µs"),
            "{text}"
        );
    }

    #[test]
    fn a_limit_beyond_the_kernels_range_is_refused() {
        let e = CpuLatencyRequest::hold_on(Path::new("/dev/null"), u32::MAX).unwrap_err();
        assert_eq!(e.source.kind(), std::io::ErrorKind::InvalidInput);
    }

    #[test]
    fn the_value_written_is_the_native_32_bit_limit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("qos");
        std::fs::write(&path, b"").unwrap();
        let req = CpuLatencyRequest::hold_on(&path, 25).unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), 25i32.to_ne_bytes());
        drop(req);
    }
}
