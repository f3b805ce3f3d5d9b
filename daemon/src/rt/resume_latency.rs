//! A wake-up latency limit on the daemon's own CPUs only: the per-CPU resume-latency PM QoS of the
//! kernel (`/sys/devices/system/cpu/cpuN/power/pm_qos_resume_latency_us`).
//!
//! [`crate::rt::cpu_latency`]'s device limits every CPU of the machine, so while a session runs every
//! idle CPU polls. When the daemon is pinned, only its own CPUs need to: the idle governor honours
//! each CPU's resume-latency limit as well as the global one, and the other CPUs halt as usual
//! (measured in docs/performance.md: the daemon's CPU time is the same either way).
//!
//! Unlike the device, a value written here outlives the process, so a crash would leave the CPU
//! polling. Each held CPU therefore has a marker file (default under `/run/leg/cpu-latency`, a
//! tmpfs that goes with a reboot, as the setting does) holding the value to restore and the holder's
//! pid. A later hold takes the value to restore from a marker it finds, and
//! [`restore_leftovers`] (called when `legd` starts) restores the CPUs of holders that are gone.
//! Without a marker directory no limit is written: the caller falls back to the device.

use std::path::{Path, PathBuf};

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

    /// The marker of CPU `cpu` while it is held.
    pub fn marker(&self, cpu: usize) -> PathBuf {
        self.marker_dir.join(format!("cpu{cpu}"))
    }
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
}

/// A limit held on some CPUs; dropping it restores what they had before.
#[derive(Debug)]
pub struct ResumeLatencyRequest {
    paths: QosPaths,
    held: Vec<HeldCpu>,
    limit_us: u32,
}

/// The marker of a held CPU: the value to restore and the pid of the holder.
pub fn read_marker(path: &Path) -> Option<(String, i32)> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut lines = text.lines();
    let original = lines.next()?.trim().to_string();
    let pid = lines.next()?.trim().parse().ok()?;
    Some((original, pid))
}

fn alive(pid: i32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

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
        let mut req = Self {
            paths: paths.clone(),
            held: Vec::new(),
            limit_us,
        };
        let value = qos_value(limit_us);
        for &cpu in cpus {
            let file = paths.qos_file(cpu);
            let err = |path: &Path| {
                let path = path.display().to_string();
                move |source| ResumeLatencyError { cpu, path, source }
            };
            let current = std::fs::read_to_string(&file).map_err(err(&file))?;
            let marker = paths.marker(cpu);
            // A marker left by another holder (alive or crashed) has the value from before it.
            let original = match read_marker(&marker) {
                Some((original, _)) => original,
                None => current.trim().to_string(),
            };
            std::fs::create_dir_all(&paths.marker_dir).map_err(err(&paths.marker_dir))?;
            if read_marker(&marker).is_none_or(|(_, pid)| !alive(pid)) {
                std::fs::write(&marker, format!("{original}\n{}\n", std::process::id()))
                    .map_err(err(&marker))?;
            }
            // From here the CPU is restored when `req` drops, also if a later CPU fails.
            req.held.push(HeldCpu { cpu, original });
            std::fs::write(&file, &value).map_err(err(&file))?;
        }
        Ok(req)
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
        let me = std::process::id() as i32;
        for h in &self.held {
            let marker = self.paths.marker(h.cpu);
            match read_marker(&marker) {
                // Another live process holds this CPU too: it restores it when it is done.
                Some((_, pid)) if pid != me && alive(pid) => continue,
                Some(_) => {
                    let _ = std::fs::remove_file(&marker);
                }
                None => {}
            }
            if let Err(e) = std::fs::write(self.paths.qos_file(h.cpu), &h.original) {
                tracing::warn!(
                    "restoring CPU {}'s resume-latency limit to {}: {e}",
                    h.cpu,
                    h.original
                );
            }
        }
    }
}

/// Restore the CPUs whose holder has gone without restoring them (a crashed or killed daemon),
/// at `paths`; returns the CPUs restored.
pub fn restore_leftovers(paths: &QosPaths) -> Vec<usize> {
    let mut restored = Vec::new();
    let Ok(dir) = std::fs::read_dir(&paths.marker_dir) else {
        return restored;
    };
    for e in dir.flatten() {
        let Some(cpu) = e
            .file_name()
            .to_str()
            .and_then(|n| n.strip_prefix("cpu")?.parse::<usize>().ok())
        else {
            continue;
        };
        let Some((original, pid)) = read_marker(&e.path()) else {
            continue;
        };
        if alive(pid) {
            continue;
        }
        if std::fs::write(paths.qos_file(cpu), &original).is_ok() {
            let _ = std::fs::remove_file(e.path());
            restored.push(cpu);
        }
    }
    restored.sort_unstable();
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
        // The marker says what to restore and who holds it.
        assert_eq!(
            read_marker(&paths.marker(1)),
            Some(("0".to_string(), std::process::id() as i32))
        );
        drop(req);
        assert_eq!(value(&paths, 1), "0");
        assert!(!paths.marker(1).exists());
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
    fn a_crashed_holders_cpu_is_restored_to_the_value_from_before_it() {
        let (_d, paths) = fake(2, "0");
        // A holder that died with CPU 1 at "n/a": its marker remains. Pid 0x7fff_fff0 is not alive.
        std::fs::create_dir_all(&paths.marker_dir).unwrap();
        std::fs::write(paths.marker(1), "0\n2147483632\n").unwrap();
        std::fs::write(paths.qos_file(1), "n/a").unwrap();
        // A new hold takes the value to restore from the marker, not the leftover "n/a".
        let req = ResumeLatencyRequest::hold_with(&paths, &[1], 0).unwrap();
        drop(req);
        assert_eq!(value(&paths, 1), "0");
        // Or, with no new hold, the leftovers are restored on their own.
        std::fs::write(paths.marker(1), "0\n2147483632\n").unwrap();
        std::fs::write(paths.qos_file(1), "n/a").unwrap();
        assert_eq!(restore_leftovers(&paths), vec![1]);
        assert_eq!(value(&paths, 1), "0");
        assert!(!paths.marker(1).exists());
        // A live holder's CPU is left alone.
        std::fs::write(paths.marker(0), format!("0\n{}\n", std::process::id())).unwrap();
        assert_eq!(restore_leftovers(&paths), Vec::<usize>::new());
    }

    #[test]
    fn a_failure_on_one_cpu_leaves_nothing_written() {
        let (_d, paths) = fake(1, "0");
        // CPU 5 does not exist in the fake tree.
        let e = ResumeLatencyRequest::hold_with(&paths, &[0, 5], 0).unwrap_err();
        assert_eq!(e.cpu, 5);
        assert!(e.to_string().contains("cpu5"), "{e}");
        assert_eq!(value(&paths, 0), "0");
        assert!(!paths.marker(0).exists());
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
        // Writable only by root: otherwise the hold fails naming the file, and nothing changes.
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
