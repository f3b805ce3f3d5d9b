//! A wake-up latency limit on the daemon's own CPUs only: the per-CPU resume-latency PM QoS of the
//! kernel (`/sys/devices/system/cpu/cpuN/power/pm_qos_resume_latency_us`).
//!
//! [`crate::rt::cpu_latency`]'s device limits every CPU of the machine, so while a session runs every
//! idle CPU polls. When the daemon is pinned, only its own CPUs need to: the idle governor honours
//! each CPU's resume-latency limit as well as the global one, and the other CPUs halt as usual
//! (measured in docs/performance.md: the daemon's CPU time is the same either way).
//!
//! Unlike the device, a value written here outlives the process, so a crash would leave the CPU
//! polling. Each holder therefore leaves a marker per CPU (default under `/run/leg/cpu-latency`, a
//! tmpfs that goes with a reboot, as the setting does): a file `cpuN.PID.START.SEQ` holding the value
//! to restore, named by the holder's pid and start time (so a reused pid is not taken for the
//! holder) and a per-process sequence number (so two holders in one process are told apart). The
//! last live holder of a CPU to let go restores it; a hold that finds markers takes the value to
//! restore from them; and [`restore_leftovers`] (called when a session or `legd` starts) restores
//! the CPUs whose holders are all gone. Every change of markers and values happens under an
//! exclusive `flock` of the directory's `.lock` file. Without a marker directory no limit is written:
//! the caller falls back to the device.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use nix::fcntl::{Flock, FlockArg};

/// Where the per-CPU files and the markers are (the defaults, or a temporary tree in tests).
#[derive(Debug, Clone)]
pub struct QosPaths {
    /// The directory holding `cpuN/power/pm_qos_resume_latency_us`.
    pub cpu_root: PathBuf,
    /// The directory for the markers of held CPUs.
    pub marker_dir: PathBuf,
}

impl Default for QosPaths {
    fn default() -> Self {
        Self {
            cpu_root: PathBuf::from("/sys/devices/system/cpu"),
            marker_dir: PathBuf::from("/run/leg/cpu-latency"),
        }
    }
}

impl QosPaths {
    /// CPU `cpu`'s resume-latency file.
    pub fn qos_file(&self, cpu: usize) -> PathBuf {
        self.cpu_root
            .join(format!("cpu{cpu}"))
            .join("power/pm_qos_resume_latency_us")
    }

    /// The markers of CPU `cpu`, read from the marker directory.
    pub fn markers(&self, cpu: usize) -> Vec<Marker> {
        self.all_markers()
            .into_iter()
            .filter(|m| m.cpu == cpu)
            .collect()
    }

    /// Every marker in the marker directory.
    pub fn all_markers(&self) -> Vec<Marker> {
        let Ok(dir) = std::fs::read_dir(&self.marker_dir) else {
            return Vec::new();
        };
        dir.flatten()
            .filter_map(|e| Marker::read(&e.path()))
            .collect()
    }

    /// Take the directory's lock (creating the directory), held until the value is dropped.
    fn lock(&self) -> std::io::Result<Flock<File>> {
        std::fs::create_dir_all(&self.marker_dir)?;
        let f = File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(self.marker_dir.join(".lock"))?;
        Flock::lock(f, FlockArg::LockExclusive).map_err(|(_, e)| std::io::Error::from(e))
    }
}

/// One holder's marker of one CPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Marker {
    /// The file.
    pub path: PathBuf,
    /// The CPU held.
    pub cpu: usize,
    /// The holder's pid.
    pub pid: i32,
    /// The holder's start time (`/proc/PID/stat` field 22, clock ticks since boot).
    pub start: u64,
    /// The value to restore.
    pub original: String,
}

impl Marker {
    fn read(path: &Path) -> Option<Self> {
        let name = path.file_name()?.to_str()?;
        let mut parts = name.strip_prefix("cpu")?.split('.');
        let cpu = parts.next()?.parse().ok()?;
        let pid = parts.next()?.parse().ok()?;
        let start = parts.next()?.parse().ok()?;
        parts.next()?.parse::<u64>().ok()?;
        if parts.next().is_some() {
            return None; // a marker being written (`.tmp`)
        }
        let original = std::fs::read_to_string(path).ok()?.trim().to_string();
        Some(Self {
            path: path.to_owned(),
            cpu,
            pid,
            start,
            original,
        })
    }

    /// Whether the process that wrote it still runs (same pid and the same start time).
    pub fn holder_alive(&self) -> bool {
        start_time(self.pid) == Some(self.start)
    }
}

/// A process's start time (`/proc/PID/stat` field 22), if it runs.
fn start_time(pid: i32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name, which may hold spaces and parentheses: state is field 3.
    let rest = &stat[stat.rfind(')')? + 2..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

/// Why the limit could not be held on a CPU.
#[derive(Debug, thiserror::Error)]
#[error("holding a resume-latency limit on CPU {cpu} ({path}): {source}")]
pub struct ResumeLatencyError {
    /// The CPU.
    pub cpu: usize,
    /// The file that failed.
    pub path: String,
    /// What the system said.
    #[source]
    pub source: std::io::Error,
}

/// The value the kernel takes for a limit of `limit_us`: `n/a` is "no latency at all" (the CPU
/// polls), `0` would mean "no limit".
pub fn qos_value(limit_us: u32) -> String {
    if limit_us == 0 {
        "n/a".to_string()
    } else {
        limit_us.to_string()
    }
}

#[derive(Debug)]
struct HeldCpu {
    cpu: usize,
    original: String,
    marker: PathBuf,
}

/// A limit held on some CPUs; dropping it restores what they had before, unless another live
/// holder still holds them.
#[derive(Debug)]
pub struct ResumeLatencyRequest {
    paths: QosPaths,
    held: Vec<HeldCpu>,
    limit_us: u32,
}

/// Tells this process's holders apart in marker names.
static NEXT_SEQ: AtomicU64 = AtomicU64::new(0);

impl ResumeLatencyRequest {
    /// Hold `limit_us` on each of `cpus`, at the default paths.
    pub fn hold(cpus: &[usize], limit_us: u32) -> Result<Self, ResumeLatencyError> {
        Self::hold_with(&QosPaths::default(), cpus, limit_us)
    }

    /// As [`hold`](Self::hold), at `paths`. On an error nothing stays written.
    pub fn hold_with(
        paths: &QosPaths,
        cpus: &[usize],
        limit_us: u32,
    ) -> Result<Self, ResumeLatencyError> {
        let first = cpus.first().copied().unwrap_or(0);
        let dir_err = |source| ResumeLatencyError {
            cpu: first,
            path: paths.marker_dir.display().to_string(),
            source,
        };
        let _lock = paths.lock().map_err(dir_err)?;
        let me = std::process::id() as i32;
        let my_start = start_time(me)
            .ok_or_else(|| dir_err(std::io::Error::other("no start time in /proc/self/stat")))?;
        let mut req = Self {
            paths: paths.clone(),
            held: Vec::new(),
            limit_us,
        };
        let value = qos_value(limit_us);
        for &cpu in cpus {
            if let Err(e) = req.hold_one(cpu, me, my_start, &value) {
                req.release_locked();
                req.held.clear();
                return Err(e);
            }
        }
        Ok(req)
    }

    /// Hold one CPU (the directory locked by the caller).
    fn hold_one(
        &mut self,
        cpu: usize,
        me: i32,
        my_start: u64,
        value: &str,
    ) -> Result<(), ResumeLatencyError> {
        let err = |path: &Path| {
            let path = path.display().to_string();
            move |source| ResumeLatencyError { cpu, path, source }
        };
        let file = self.paths.qos_file(cpu);
        let current = std::fs::read_to_string(&file).map_err(err(&file))?;
        // Markers of earlier holders (live, or gone without restoring) have the value from before.
        let original = self
            .paths
            .markers(cpu)
            .first()
            .map_or_else(|| current.trim().to_string(), |m| m.original.clone());
        let seq = NEXT_SEQ.fetch_add(1, Ordering::Relaxed);
        let marker = self
            .paths
            .marker_dir
            .join(format!("cpu{cpu}.{me}.{my_start}.{seq}"));
        let tmp = marker.with_extension("tmp");
        std::fs::write(&tmp, format!("{original}\n")).map_err(err(&tmp))?;
        std::fs::rename(&tmp, &marker).map_err(err(&marker))?;
        // From here the CPU is restored on release, also if writing the value fails.
        self.held.push(HeldCpu {
            cpu,
            original,
            marker,
        });
        std::fs::write(&file, value).map_err(err(&file))
    }

    /// Let go of every CPU held (the directory locked by the caller): remove this holder's marker,
    /// and restore the CPU when no other live holder is left. The marker stays when the restore
    /// fails, so that the CPU is restored once this process is gone.
    fn release_locked(&self) {
        for h in &self.held {
            let markers = self.paths.markers(h.cpu);
            let others_live = markers
                .iter()
                .any(|m| m.path != h.marker && m.holder_alive());
            if others_live {
                let _ = std::fs::remove_file(&h.marker);
                continue;
            }
            match std::fs::write(self.paths.qos_file(h.cpu), &h.original) {
                Ok(()) => {
                    for m in &markers {
                        let _ = std::fs::remove_file(&m.path);
                    }
                }
                Err(e) => tracing::warn!(
                    "restoring CPU {}'s resume-latency limit to {}: {e}",
                    h.cpu,
                    h.original
                ),
            }
        }
    }

    /// The limit held [µs].
    pub fn limit_us(&self) -> u32 {
        self.limit_us
    }

    /// The CPUs it is held on.
    pub fn cpus(&self) -> Vec<usize> {
        self.held.iter().map(|h| h.cpu).collect()
    }
}

impl Drop for ResumeLatencyRequest {
    fn drop(&mut self) {
        if self.held.is_empty() {
            return;
        }
        // Unlocked if the lock cannot be had: restoring matters more than the race.
        let _lock = self.paths.lock();
        self.release_locked();
    }
}

/// Restore the CPUs whose holders have all gone without restoring them (a crashed or killed
/// daemon), at `paths`, and drop the markers of gone holders; returns the CPUs restored.
pub fn restore_leftovers(paths: &QosPaths) -> Vec<usize> {
    let mut restored = Vec::new();
    if paths.all_markers().is_empty() {
        return restored;
    }
    let Ok(_lock) = paths.lock() else {
        return restored;
    };
    let markers = paths.all_markers();
    let mut cpus: Vec<usize> = markers.iter().map(|m| m.cpu).collect();
    cpus.sort_unstable();
    cpus.dedup();
    for cpu in cpus {
        let (live, gone): (Vec<&Marker>, Vec<&Marker>) = markers
            .iter()
            .filter(|m| m.cpu == cpu)
            .partition(|m| m.holder_alive());
        if live.is_empty() {
            if std::fs::write(paths.qos_file(cpu), &gone[0].original).is_err() {
                continue;
            }
            restored.push(cpu);
        }
        for m in gone {
            let _ = std::fs::remove_file(&m.path);
        }
    }
    restored
}

/// [`restore_leftovers`] at the default paths, with a warning naming the CPUs restored (called when
/// a session starts and when `legd` starts).
pub fn restore_leftovers_logged() {
    let restored = restore_leftovers(&QosPaths::default());
    if !restored.is_empty() {
        tracing::warn!(
            "restored the resume-latency limit of CPUs {restored:?}, left by a daemon that did not end cleanly"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fake sysfs with CPUs 0..n, each at `initial`.
    fn fake(n: usize, initial: &str) -> (tempfile::TempDir, QosPaths) {
        let dir = tempfile::tempdir().unwrap();
        for cpu in 0..n {
            let p = dir.path().join(format!("sys/cpu{cpu}/power"));
            std::fs::create_dir_all(&p).unwrap();
            std::fs::write(p.join("pm_qos_resume_latency_us"), format!("{initial}\n")).unwrap();
        }
        let paths = QosPaths {
            cpu_root: dir.path().join("sys"),
            marker_dir: dir.path().join("run/leg/cpu-latency"),
        };
        (dir, paths)
    }

    fn value(paths: &QosPaths, cpu: usize) -> String {
        std::fs::read_to_string(paths.qos_file(cpu))
            .unwrap()
            .trim()
            .to_string()
    }

    /// Leave a marker of a holder that is gone (pid 2147483632 does not run; pid_max is at most 2²²).
    fn gone_holder(paths: &QosPaths, cpu: usize, original: &str) {
        std::fs::create_dir_all(&paths.marker_dir).unwrap();
        std::fs::write(
            paths.marker_dir.join(format!("cpu{cpu}.2147483632.1.0")),
            original,
        )
        .unwrap();
    }

    #[test]
    fn a_zero_limit_is_written_as_no_latency_and_a_positive_one_as_its_value() {
        assert_eq!(qos_value(0), "n/a");
        assert_eq!(qos_value(25), "25");
    }

    #[test]
    fn a_held_limit_covers_only_its_cpus_and_dropping_it_restores_them() {
        let (_d, paths) = fake(3, "0");
        let req = ResumeLatencyRequest::hold_with(&paths, &[1], 0).unwrap();
        assert_eq!(req.cpus(), vec![1]);
        assert_eq!(value(&paths, 1), "n/a");
        assert_eq!(value(&paths, 0), "0");
        assert_eq!(value(&paths, 2), "0");
        // The marker says what to restore, and who holds it.
        let m = paths.markers(1);
        assert_eq!(m.len(), 1, "{m:?}");
        assert_eq!(m[0].original, "0");
        assert_eq!(m[0].pid, std::process::id() as i32);
        assert!(m[0].holder_alive());
        drop(req);
        assert_eq!(value(&paths, 1), "0");
        assert!(paths.all_markers().is_empty());
    }

    #[test]
    fn a_value_set_by_the_administrator_is_restored_as_it_was() {
        let (_d, paths) = fake(2, "100");
        let req = ResumeLatencyRequest::hold_with(&paths, &[0, 1], 20).unwrap();
        assert_eq!(
            (value(&paths, 0), value(&paths, 1)),
            ("20".into(), "20".into())
        );
        drop(req);
        assert_eq!(
            (value(&paths, 0), value(&paths, 1)),
            ("100".into(), "100".into())
        );
    }

    #[test]
    fn the_last_of_two_holders_to_let_go_restores_the_cpu() {
        let (_d, paths) = fake(1, "0");
        let a = ResumeLatencyRequest::hold_with(&paths, &[0], 0).unwrap();
        let b = ResumeLatencyRequest::hold_with(&paths, &[0], 0).unwrap();
        assert_eq!(paths.markers(0).len(), 2);
        // The first to finish leaves the limit to the other.
        drop(a);
        assert_eq!(value(&paths, 0), "n/a");
        assert_eq!(paths.markers(0).len(), 1);
        drop(b);
        assert_eq!(value(&paths, 0), "0");
        assert!(paths.all_markers().is_empty());
    }

    #[test]
    fn a_crashed_holders_cpu_is_restored_to_the_value_from_before_it() {
        let (_d, paths) = fake(2, "0");
        // A holder that died with CPU 1 at "n/a": its marker remains.
        gone_holder(&paths, 1, "0");
        std::fs::write(paths.qos_file(1), "n/a").unwrap();
        // A new hold takes the value to restore from the marker, not the leftover "n/a"; its end
        // restores it and clears both markers.
        let req = ResumeLatencyRequest::hold_with(&paths, &[1], 0).unwrap();
        drop(req);
        assert_eq!(value(&paths, 1), "0");
        assert!(paths.all_markers().is_empty());
        // Or, with no new hold, the leftovers are restored on their own.
        gone_holder(&paths, 1, "0");
        std::fs::write(paths.qos_file(1), "n/a").unwrap();
        assert_eq!(restore_leftovers(&paths), vec![1]);
        assert_eq!(value(&paths, 1), "0");
        assert!(paths.all_markers().is_empty());
    }

    #[test]
    fn a_live_holders_cpu_is_left_alone_by_the_leftover_restore() {
        let (_d, paths) = fake(1, "0");
        let req = ResumeLatencyRequest::hold_with(&paths, &[0], 0).unwrap();
        // A gone holder's marker beside the live one is dropped, the CPU left held.
        gone_holder(&paths, 0, "0");
        assert_eq!(restore_leftovers(&paths), Vec::<usize>::new());
        assert_eq!(value(&paths, 0), "n/a");
        assert_eq!(paths.markers(0).len(), 1);
        drop(req);
        assert_eq!(value(&paths, 0), "0");
    }

    #[test]
    fn a_reused_pid_is_not_taken_for_the_holder() {
        let (_d, paths) = fake(1, "0");
        // Our own pid, with a start time that is not ours: a holder that died and whose pid was
        // given to this process.
        std::fs::create_dir_all(&paths.marker_dir).unwrap();
        let me = std::process::id();
        std::fs::write(paths.marker_dir.join(format!("cpu0.{me}.1.0")), "0").unwrap();
        std::fs::write(paths.qos_file(0), "n/a").unwrap();
        assert!(!paths.markers(0)[0].holder_alive());
        assert_eq!(restore_leftovers(&paths), vec![0]);
        assert_eq!(value(&paths, 0), "0");
    }

    #[test]
    fn a_failure_on_one_cpu_leaves_nothing_written() {
        let (_d, paths) = fake(1, "0");
        // CPU 5 does not exist in the fake tree.
        let e = ResumeLatencyRequest::hold_with(&paths, &[0, 5], 0).unwrap_err();
        assert_eq!(e.cpu, 5);
        assert!(e.to_string().contains("cpu5"), "{e}");
        assert_eq!(value(&paths, 0), "0");
        assert!(paths.all_markers().is_empty());
    }

    #[test]
    fn without_a_marker_directory_nothing_is_written() {
        let (d, mut paths) = fake(1, "0");
        // A marker directory that cannot be created (its parent is a file).
        std::fs::write(d.path().join("file"), "").unwrap();
        paths.marker_dir = d.path().join("file/sub");
        assert!(ResumeLatencyRequest::hold_with(&paths, &[0], 0).is_err());
        assert_eq!(value(&paths, 0), "0");
    }

    #[test]
    fn on_this_machine_a_held_limit_reads_back_and_is_released() {
        // The default paths, so that a session holding the same CPU meanwhile is respected.
        let paths = QosPaths::default();
        let cpu = crate::rt::sched::current_cpus()[0];
        let file = paths.qos_file(cpu);
        let Ok(before) = std::fs::read_to_string(&file) else {
            return; // no per-CPU QoS file on this kernel
        };
        // Writable only by root: otherwise the hold fails naming the CPU, and nothing changes.
        match ResumeLatencyRequest::hold_with(&paths, &[cpu], 0) {
            Ok(req) => {
                assert_eq!(std::fs::read_to_string(&file).unwrap().trim(), "n/a");
                drop(req);
                assert_eq!(std::fs::read_to_string(&file).unwrap(), before);
            }
            Err(e) => {
                assert!(e.to_string().contains(&format!("CPU {cpu}")), "{e}");
                assert_eq!(std::fs::read_to_string(&file).unwrap(), before);
            }
        }
    }
}
