//! `leg perf-daemon`: the daemon's cycle against a bare absolute-deadline loop run alongside, on the
//! simulated bench in real-time mode, with 0, 1 and 8 live-state subscribers. Prints what it measured:
//! lateness percentiles and missed deadlines of both loops, the daemon's work per cycle, the live
//! latency, CPU per thread group and per wake-up (against the bare loop's, the machine's floor), RSS,
//! CAN frames per cycle and the bus load they make at 1 Mbit/s. With `--viewers`, each configuration
//! also runs with the Foxglove endpoint off or on with reading and hung viewers
//! ([`super::perf_viewer`]), and prints the endpoint's own CPU and what the viewers received.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use clap::Args;
use serde_json::json;

use crate::cli::perf_viewer::{ViewerReport, ViewerSetting, Viewers};
use crate::cli::run::{CpuLatency, DeviceArgs, io_runtime};
use crate::experiment::ExperimentSpec;
use crate::live::{LiveConfig, LiveSubscriber, monotonic_ns};
use crate::rt::grid::DeadlineGrid;
use crate::rt::timing::DurationHistogram;
use crate::session::{SessionControl, SessionReport, run_session};

/// Arguments of `leg perf-daemon`.
#[derive(Debug, Args)]
pub struct PerfDaemonArgs {
    /// Seconds per configuration.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Subscriber counts to run, one session each.
    #[arg(long, value_delimiter = ',', default_value = "0,1,8")]
    pub subscribers: Vec<usize>,
    /// Foxglove live-view settings to run, one session each per subscriber count: `off` (no
    /// endpoint), `R` (the endpoint with R viewers reading everything) or `R+H` (and H viewers that
    /// subscribe and then stop reading), e.g. `off,0,1,1+1`.
    #[arg(long, value_delimiter = ',', default_value = "off", value_parser = super::perf_viewer::parse_viewer_setting)]
    pub viewers: Vec<super::perf_viewer::ViewerSetting>,
    /// Stall limit for the benchmark sessions [ms] (large, so host stalls are counted, not fatal).
    #[arg(long, default_value_t = 1000)]
    pub stall_limit_ms: u32,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Directory for the benchmark's recordings (default: a temporary directory).
    #[arg(long)]
    pub output_dir: Option<std::path::PathBuf>,
    /// Replace existing recordings of the same names (`perf-N.mcap`) in `--output-dir`.
    #[arg(long)]
    pub overwrite: bool,
    /// The simulated drive's bus: `sim` (SLCAN on a pseudo-terminal) or `sim-virtual` (the in-process
    /// virtual CAN bus).
    #[arg(long, default_value = "sim")]
    pub drive: String,
    /// Pin the daemon, the simulated bench and the bare loop to these CPUs, `auto` (the default: the
    /// CPU the benchmark starts on) or `all` (no pinning), as `leg run --cpu`; the live-state
    /// clients, which stand for other processes, keep the CPUs the benchmark started with.
    #[arg(long, value_parser = crate::cli::run::parse_cpu_pin)]
    pub cpu: Option<crate::cli::run::CpuPin>,
    /// CPU wake-up latency limit held during each session, in µs, or `off` (as `leg run
    /// --cpu-latency-us`; default 0). The benchmark holds it too, on the same CPUs, while the bare
    /// loop runs.
    #[arg(long, value_parser = crate::cli::run::parse_cpu_latency)]
    pub cpu_latency_us: Option<CpuLatency>,
    /// Where the live-state clients run: `all` (the CPUs the benchmark started with, the daemon's
    /// included) or `others` (the default: those minus the daemon's, as on a lab PC whose daemon
    /// core is isolated, the layout docs/daemon.md recommends; `all` if that leaves none).
    #[arg(long, value_enum, default_value_t = ClientCpus::Others)]
    pub client_cpus: ClientCpus,
}

/// Where `leg perf-daemon` runs its live-state clients.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClientCpus {
    /// The CPUs the benchmark started with, the daemon's included.
    All,
    /// The CPUs the benchmark started with, minus the daemon's.
    Others,
}

/// The clients' CPUs: `initial`, without `daemon`'s when `which` is `Others` and some are left.
pub fn client_cpu_set(which: ClientCpus, initial: &[usize], daemon: &[usize]) -> Vec<usize> {
    let others: Vec<usize> = initial
        .iter()
        .copied()
        .filter(|c| !daemon.contains(c))
        .collect();
    match which {
        ClientCpus::Others if !others.is_empty() => others,
        _ => initial.to_vec(),
    }
}

/// Bits of a CAN 2.0A data frame with `n` data bytes, without and with worst-case bit stuffing
/// (including the 3-bit interframe space).
pub fn can_frame_bits(n: u32) -> (u32, u32) {
    let nominal = 47 + 8 * n;
    let stuffable = 34 + 8 * n;
    (nominal, nominal + (stuffable - 1) / 4)
}

/// Per thread of this process: tid → (group, CPU time in ns, voluntary context switches — each is
/// one sleep and wake-up). The CPU time is
/// the scheduler's own run-time sum (`/proc/self/task/*/schedstat`, first field, in ns), not the
/// clock ticks of `stat` (10 ms units); `stat`'s utime + stime is the fallback on kernels without it.
fn thread_cpu_ns() -> BTreeMap<u64, (String, u64, u64)> {
    let mut out = BTreeMap::new();
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return out;
    };
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    for e in dir.flatten() {
        let Some(tid) = e.file_name().to_str().and_then(|t| t.parse::<u64>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ... utime stime are fields 14 and 15.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let comm = stat[open + 1..close].to_string();
        let schedstat_ns = std::fs::read_to_string(e.path().join("schedstat"))
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok());
        let ns = schedstat_ns.unwrap_or_else(|| {
            let rest: Vec<&str> = stat[close + 2..].split_whitespace().collect();
            let field = |i: usize| rest.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
            (field(11) + field(12)) * 1_000_000_000 / hz
        });
        let group = match comm.as_str() {
            "leg-control" | "leg-logger" | "leg-recorder" => comm.as_str(),
            c if c.starts_with("leg-io") => "io",
            c if c.starts_with("leg-sim") => "sim",
            "bare-loop" => "bare-loop",
            "live-sub" => "subscribers",
            "leg-viewer" => "endpoint",
            c if c.starts_with("leg-foxglove") => "endpoint",
            "fg-viewer" => "viewers",
            _ => "other",
        };
        let wakes = std::fs::read_to_string(e.path().join("status"))
            .ok()
            .and_then(|st| {
                st.lines()
                    .find_map(|l| l.strip_prefix("voluntary_ctxt_switches:"))
                    .and_then(|v| v.trim().parse::<u64>().ok())
            })
            .unwrap_or(0);
        out.insert(tid, (group.to_string(), ns, wakes));
    }
    out
}

/// Samples per-thread CPU while a run goes on (threads that end before the run does are still
/// counted up to their last sample); returns (CPU seconds, wake-ups) per group.
fn cpu_sampler(stop: Arc<AtomicBool>, cpus: Vec<usize>) -> BTreeMap<String, (f64, f64)> {
    let _ = crate::rt::sched::pin_to_cpus(&cpus);
    let mut first: BTreeMap<u64, (String, u64, u64)> = thread_cpu_ns();
    let mut last = first.clone();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
        for (tid, v) in thread_cpu_ns() {
            first.entry(tid).or_insert_with(|| (v.0.clone(), 0, 0));
            last.insert(tid, v);
        }
    }
    let mut out = BTreeMap::new();
    for (tid, (group, t1, w1)) in last {
        let (t0, w0) = first.get(&tid).map_or((0, 0), |x| (x.1, x.2));
        let e = out.entry(group).or_insert((0.0, 0.0));
        e.0 += t1.saturating_sub(t0) as f64 * 1e-9;
        e.1 += w1.saturating_sub(w0) as f64;
    }
    out
}

fn bare_loop(stop: Arc<AtomicBool>, period_ns: u64, prio: i32) -> (DurationHistogram, u64, u64) {
    let _ = crate::rt::sched::try_fifo(prio);
    // Half a period away from the daemon's cycle (phase 0, `DeadlineGrid::aligned`): the baseline
    // shares the daemon's CPU and priority, and waking at the same instants one of the two would
    // wait for the other.
    let mut grid = DeadlineGrid::aligned(crate::rt::clock::now_ns(), period_ns, period_ns / 2);
    let mut h = DurationHistogram::default();
    let (mut late, mut skipped) = (0u64, 0u64);
    while !stop.load(Ordering::Relaxed) {
        crate::rt::clock::sleep_until_ns(grid.next_deadline_ns());
        let w = grid.on_wake(crate::rt::clock::now_ns());
        h.record(w.lateness_ns);
        if w.lateness_ns >= period_ns {
            late += 1;
        }
        skipped += w.skipped;
    }
    (h, late, skipped)
}

/// Publish → receive and cycle wake-up → receive latencies [ns] of the samples a client received.
fn subscriber(cfg: LiveConfig, stop: Arc<AtomicBool>, cpus: Vec<usize>) -> (Vec<u64>, Vec<u64>) {
    // A client stands for another process: it is not bound by the daemon's `--cpu`, only by the
    // CPUs the benchmark was started on.
    let _ = crate::rt::sched::pin_to_cpus(&cpus);
    // Clients start with the session and retry until the live service exists, as real ones do.
    let sub = loop {
        if stop.load(Ordering::Relaxed) {
            return (Vec::new(), Vec::new());
        }
        match LiveSubscriber::new(&cfg) {
            Ok(s) => break s,
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    };
    let mut lat = Vec::with_capacity(200_000);
    let mut age = Vec::with_capacity(200_000);
    while !stop.load(Ordering::Relaxed) {
        match sub.receive() {
            Ok(Some(s)) => {
                if s.cycle > 200 {
                    let now = monotonic_ns();
                    lat.push(now.saturating_sub(s.publish_time_ns));
                    age.push(now.saturating_sub(s.time_ns));
                }
            }
            Ok(None) => std::thread::yield_now(),
            Err(_) => break,
        }
    }
    (lat, age)
}

fn pct(v: &mut [u64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_unstable();
    let n = v.len();
    v[(((p * n as f64).ceil() as usize).max(1) - 1).min(n - 1)] as f64 * 1e-3
}

fn one(
    a: &PerfDaemonArgs,
    subs: usize,
    viewers: ViewerSetting,
    dir: &std::path::Path,
    initial_cpus: &[usize],
) -> Result<serde_json::Value> {
    let text = format!(
        r#"name = "perf"
duration_s = {}
ramp_s = 1.0
mode = "torque"
[excitation]
kind = "multisine"
components = [
  {{ freq_hz = 0.31, amplitude = 0.25, phase_rad = 0.0 }},
  {{ freq_hz = 1.13, amplitude = 0.125, phase_rad = -1.88 }},
  {{ freq_hz = 2.71, amplitude = 0.06, phase_rad = -6.28 }},
]
"#,
        a.seconds
    );
    let spec = ExperimentSpec::from_toml_str(&text, "<benchmark>")?;
    let prefix = format!("leg-perf-daemon-{}-{subs}", std::process::id());
    let devices = DeviceArgs {
        rig: None,
        sim: true,
        drive: Some(a.drive.parse()?),
        board: None,
        sim_mode: Some(crate::devices::SimMode::RealTime),
        seed: 1,
        no_noise: false,
        stall_limit_ms: Some(a.stall_limit_ms),
        no_live: false,
        live_prefix: Some(prefix.clone()),
        foxglove: match viewers {
            ViewerSetting::Off => None,
            ViewerSetting::On { .. } => Some(std::net::SocketAddr::from(([127, 0, 0, 1], 0))),
        },
        rt_priority: 80,
        estimator: "ukf".into(),
        params: None,
        cpu: a.cpu.clone(),
        cpu_latency_us: a.cpu_latency_us,
        sim_drive_velocity_unit: None,
        sim_drive_no_si_unit: false,
    };
    let mut opts = devices.template(spec, text)?;
    // Before the pinning, as legd does: the endpoint's threads keep the CPUs the process started with.
    opts.viewer = devices.start_viewer()?;
    opts.output = dir.join(format!("perf-{subs}-viewers-{viewers}.mcap"));
    opts.overwrite = a.overwrite;
    let period_ns = u64::from(opts.rig.watchdogs.period_us) * 1000;
    let pinned = devices.pin_cpus()?;
    let cpus = crate::rt::sched::current_cpus();
    let client_cpus = client_cpu_set(a.client_cpus, initial_cpus, &cpus);
    let rt = io_runtime(80)?;
    // The benchmark's own hold of the same limit, from before the bare loop starts until after it
    // stops, so that the baseline runs under it throughout (the session holds its own).
    let _limit = crate::rt::cpu_latency::SessionLatency::hold(opts.cpu_latency_us, &cpus);
    let stop = Arc::new(AtomicBool::new(false));
    let bare = {
        let stop = stop.clone();
        std::thread::Builder::new()
            .name("bare-loop".into())
            .spawn(move || bare_loop(stop, period_ns, 80))?
    };
    let live_cfg = LiveConfig::with_prefix(prefix);
    let ctl = SessionControl::default();
    let subs_h: Vec<_> = (0..subs)
        .map(|_| {
            let (c, s) = (live_cfg.clone(), stop.clone());
            std::thread::Builder::new().name("live-sub".into()).spawn({
                let cpus = client_cpus.clone();
                move || subscriber(c, s, cpus)
            })
        })
        .collect::<std::io::Result<_>>()?;
    let viewer_clients = match (viewers, &opts.viewer) {
        (ViewerSetting::On { reading, hung }, Some(endpoint)) => {
            let url = format!("ws://{}", endpoint.local_addr());
            let v = Viewers::spawn(&url, reading, hung, &client_cpus)?;
            // Every viewer connected before the session starts.
            if !endpoint.wait_for_clients(reading + hung, Duration::from_secs(10)) {
                return Err(anyhow!("the benchmark's viewers did not connect to {url}"));
            }
            Some(v)
        }
        _ => None,
    };
    let cpu_stop = Arc::new(AtomicBool::new(false));
    let sampler = {
        let s = cpu_stop.clone();
        let cpus = initial_cpus.to_vec();
        std::thread::spawn(move || cpu_sampler(s, cpus))
    };
    let poll0 = crate::rt::cpu_latency::idle_poll_time_us();
    let wall0 = std::time::Instant::now();
    let report: SessionReport = run_session(&opts, rt.handle(), &ctl)?;
    let wall = wall0.elapsed().as_secs_f64();
    // Idle polling per CPU over the session: what a held latency limit costs the machine.
    let idle_poll: BTreeMap<String, f64> = crate::rt::cpu_latency::idle_poll_time_us()
        .into_iter()
        .map(|(cpu, t1)| {
            let t0 = poll0.iter().find(|p| p.0 == cpu).map_or(t1, |p| p.1);
            (
                cpu.to_string(),
                t1.saturating_sub(t0) as f64 * 1e-6 / wall * 100.0,
            )
        })
        .collect();
    cpu_stop.store(true, Ordering::Relaxed);
    let cpu_s = sampler
        .join()
        .map_err(|_| anyhow!("CPU sampler panicked"))?;
    let rss_kib = leg_recorder::perf::rss_kib();
    stop.store(true, Ordering::Relaxed);
    let seen = viewer_clients
        .map(Viewers::finish)
        .transpose()?
        .unwrap_or_default();
    let endpoint = opts.viewer.take().map(|e| {
        let s = e.stats();
        json!({
            "published": s.published.load(Ordering::Relaxed),
            "tap_dropped": s.dropped.load(Ordering::Relaxed),
        })
    });
    let reading: Vec<&ViewerReport> = seen.iter().filter(|v| !v.hung).collect();
    let mut viewer_age: Vec<u64> = reading
        .iter()
        .flat_map(|v| v.age_ns.iter().copied())
        .collect();
    let per_viewer_rate = if reading.is_empty() {
        f64::NAN
    } else {
        reading.iter().map(|v| v.messages as f64).sum::<f64>() / reading.len() as f64 / wall
    };
    let hung_received: u64 = seen.iter().filter(|v| v.hung).map(|v| v.messages).sum();
    let (bare_h, bare_late, bare_skipped) =
        bare.join().map_err(|_| anyhow!("bare loop panicked"))?;
    let (mut lat, mut age) = (Vec::new(), Vec::new());
    for h in subs_h {
        let (l, a) = h.join().map_err(|_| anyhow!("subscriber panicked"))?;
        lat.extend(l);
        age.extend(a);
    }
    let cpu = |g: &str| cpu_s.get(g).map_or(0.0, |x| x.0) / wall * 100.0;
    let wakes = |g: &str| cpu_s.get(g).map_or(0.0, |x| x.1) / wall;
    // CPU per wake-up: what one wake-up of each thread costs here, against the bare loop's, which
    // does nothing but wake (the machine's floor for a 1 kHz thread).
    let per_wake = |g: &str| cpu_s.get(g).filter(|x| x.1 > 0.0).map(|x| x.0 / x.1 * 1e6);
    let daemon_cpu = cpu("leg-control") + cpu("leg-logger") + cpu("leg-recorder") + cpu("io");
    let o = &report.outcome;
    let cycles = o.cycles.max(1) as f64;
    // Frames: SYNC (0 bytes) + RPDO1 (4) from the host, TPDO1 (6) + TPDO2 (8) from the drive per
    // SYNC, heartbeat (1) every heartbeat period.
    let hb_per_cycle = period_ns as f64 / (f64::from(opts.rig.watchdogs.heartbeat_period_ms) * 1e6);
    let tx_per_cycle = report.frames_sent as f64 / cycles;
    let rx_per_cycle = 2.0 * report.drive_feedback_messages as f64 / cycles + hb_per_cycle;
    let per_cycle_bits = |i: usize| {
        let b = |n| {
            let (a, w) = can_frame_bits(n);
            if i == 0 { a as f64 } else { w as f64 }
        };
        (tx_per_cycle / 2.0) * (b(0) + b(4))
            + ((rx_per_cycle - hb_per_cycle) / 2.0) * (b(6) + b(8))
            + hb_per_cycle * b(1)
    };
    let load = |i| per_cycle_bits(i) / (period_ns as f64 * 1e-9) / 1e6 * 100.0;
    // Lateness is compared at p90 too (the issue's bar is on p50 and p90).
    let lateness = |h: &DurationHistogram| {
        let mut v = json!(h.summary_us());
        v["p90"] = json!(h.quantile_us(0.9));
        v
    };
    Ok(json!({
        "subscribers": subs,
        "viewers": {
            "setting": viewers.to_string(),
            "endpoint": endpoint,
            "messages_per_s_per_reading_viewer": per_viewer_rate,
            "age_ms": {"p50": pct(&mut viewer_age, 0.5) * 1e-3, "p99": pct(&mut viewer_age, 0.99) * 1e-3},
            "hung_viewers_received": hung_received,
        },
        "drive": a.drive,
        "pinned": pinned,
        "cpus": cpus,
        "client_cpus": client_cpus,
        "seconds": wall,
        "cycles": o.cycles,
        "fault": o.fault.map(|f| f.to_string()),
        "daemon_lateness_us": lateness(&o.stats.lateness),
        "daemon_missed": o.stats.late_cycles, "daemon_skipped": o.stats.skipped_cycles,
        "bare_lateness_us": lateness(&bare_h),
        "bare_missed": bare_late, "bare_skipped": bare_skipped, "bare_cycles": bare_h.count(),
        "work_us": o.stats.work.summary_us(),
        "filter_cost_us": report.filter_cost.as_ref().map(DurationHistogram::summary_us),
        "live_latency_us": {"n": lat.len(), "p50": pct(&mut lat, 0.5), "p99": pct(&mut lat, 0.99)},
        "live_age_us": {"p50": pct(&mut age, 0.5), "p99": pct(&mut age, 0.99)},
        "cpu_percent": {"daemon": daemon_cpu, "control": cpu("leg-control"),
            "logger": cpu("leg-logger"), "recorder": cpu("leg-recorder"), "io": cpu("io"), "sim": cpu("sim"),
            "bare_loop": cpu("bare-loop"), "subscribers": cpu("subscribers"),
            "endpoint": cpu("endpoint"), "viewers": cpu("viewers")},
        "wakeups_per_s": {"control": wakes("leg-control"), "io": wakes("io"),
            "logger": wakes("leg-logger"), "recorder": wakes("leg-recorder"), "sim": wakes("sim"),
            "bare_loop": wakes("bare-loop")},
        "cpu_us_per_wakeup": {"control": per_wake("leg-control"), "io": per_wake("io"),
            "logger": per_wake("leg-logger"), "recorder": per_wake("leg-recorder"), "sim": per_wake("sim"),
            "bare_loop": per_wake("bare-loop")},
        "daemon_cpu_over_bare_loop": (cpu("bare-loop") > 0.0).then(|| daemon_cpu / cpu("bare-loop")),
        "rss_mib": rss_kib as f64 / 1024.0,
        "cpu_latency_us_held": report.cpu_latency_us,
        "cpu_latency_cpus": report.cpu_latency_cpus,
        "idle_poll_percent_per_cpu": idle_poll,
        "can_frames_per_cycle": {"host_tx": tx_per_cycle, "drive_rx": rx_per_cycle},
        "bus_load_percent_1mbit": {"nominal": load(0), "worst_case_stuffing": load(1)},
        "recorder_dropped": report.recorder_dropped,
        "dropped_cycle_records": report.dropped_cycle_records,
    }))
}

/// Run `leg perf-daemon`.
pub fn run(a: &PerfDaemonArgs) -> Result<()> {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let tmp = tempfile::tempdir().context("temporary directory")?;
    let dir = a
        .output_dir
        .clone()
        .unwrap_or_else(|| tmp.path().to_owned());
    std::fs::create_dir_all(&dir)?;
    // The CPUs this process may use before `--cpu` narrows them (the clients keep these).
    let initial_cpus = crate::rt::sched::current_cpus();
    let mut all = Vec::new();
    for &n in &a.subscribers {
        for &v in &a.viewers {
            eprintln!(
                "perf-daemon: {} s with {n} live subscriber(s), Foxglove viewers {v} …",
                a.seconds
            );
            all.push(one(a, n, v, &dir, &initial_cpus)?);
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&all)?);
        return Ok(());
    }
    let f = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    for r in &all {
        let mut cpus = if r["pinned"].as_bool() == Some(true) {
            format!("pinned to CPU {}", r["cpus"])
        } else {
            format!("unpinned, on CPUs {}", r["cpus"])
        };
        if r["subscribers"].as_u64().unwrap_or(0) > 0 {
            cpus.push_str(&format!("; clients on CPUs {}", r["client_cpus"]));
        }
        println!(
            "== {} subscriber(s), Foxglove viewers {}, {:.1} s, {} cycles (drive {}, {cpus}){}",
            r["subscribers"],
            r["viewers"]["setting"].as_str().unwrap_or("?"),
            f(&r["seconds"]),
            r["cycles"],
            r["drive"].as_str().unwrap_or("?"),
            r["fault"]
                .as_str()
                .map_or(String::new(), |x| format!(", FAULT: {x}"))
        );
        for (name, key, missed) in [
            ("daemon", "daemon_lateness_us", "daemon_missed"),
            ("bare loop", "bare_lateness_us", "bare_missed"),
        ] {
            let l = &r[key];
            println!(
                "  lateness {name:<9} p50 {:>8.1} µs  p90 {:>8.1}  p99 {:>9.1}  p99.9 {:>9.1}  max {:>9.1} µs; {} missed (> 1 period late)",
                f(&l["p50"]),
                f(&l["p90"]),
                f(&l["p99"]),
                f(&l["p999"]),
                f(&l["max"]),
                r[missed]
            );
        }
        let w = &r["work_us"];
        println!(
            "  work (wake → RPDO)  p50 {:>8.1} µs  p99 {:>8.1}  p99.9 {:>9.1}  max {:>9.1} µs",
            f(&w["p50"]),
            f(&w["p99"]),
            f(&w["p999"]),
            f(&w["max"])
        );
        if let Some(fc) = r["filter_cost_us"].as_object() {
            println!(
                "  online UKF per cycle p50 {:>8.1} µs  p99 {:>8.1}  p99.9 {:>9.1}  max {:>9.1} µs",
                f(&fc["p50"]),
                f(&fc["p99"]),
                f(&fc["p999"]),
                f(&fc["max"])
            );
        }
        let l = &r["live_latency_us"];
        if r["subscribers"].as_u64() != Some(0) {
            let g = &r["live_age_us"];
            println!(
                "  live latency        p50 {:>8.1} µs  p99 {:>8.1} µs publish → receive; p50 {:.1} µs  p99 {:.1} µs cycle wake-up → receive ({} samples)",
                f(&l["p50"]),
                f(&l["p99"]),
                f(&g["p50"]),
                f(&g["p99"]),
                l["n"]
            );
        }
        let c = &r["cpu_percent"];
        let v = &r["viewers"];
        if !v["endpoint"].is_null() {
            println!(
                "  Foxglove endpoint   CPU {:.2} % of one core (publisher + server); {} messages published, {} records dropped by the tap; reading viewers got {:.0} msg/s each, data age p50 {:.2} ms  p99 {:.2} ms; hung viewers got {} messages; viewer clients CPU {:.1} %",
                f(&c["endpoint"]),
                v["endpoint"]["published"],
                v["endpoint"]["tap_dropped"],
                f(&v["messages_per_s_per_reading_viewer"]),
                f(&v["age_ms"]["p50"]),
                f(&v["age_ms"]["p99"]),
                v["hung_viewers_received"],
                f(&c["viewers"])
            );
        }
        println!(
            "  CPU % of one core: daemon {:.1} (control {:.1}, logger {:.1}, recorder {:.1}, I/O runtime {:.1}); simulated devices {:.1}; bare loop {:.1}; RSS {:.1} MiB",
            f(&c["daemon"]),
            f(&c["control"]),
            f(&c["logger"]),
            f(&c["recorder"]),
            f(&c["io"]),
            f(&c["sim"]),
            f(&c["bare_loop"]),
            f(&r["rss_mib"])
        );
        let held =
            r["cpu_latency_us_held"]
                .as_u64()
                .map_or("none held".to_string(), |us| match &r["cpu_latency_cpus"] {
                    serde_json::Value::Null => format!("{us} µs held on every CPU"),
                    cpus => format!("{us} µs held on CPUs {cpus}"),
                });
        let poll: Vec<String> = r["idle_poll_percent_per_cpu"]
            .as_object()
            .map(|m| {
                m.iter()
                    .map(|(cpu, v)| format!("CPU {cpu} {:.0} %", f(v)))
                    .collect()
            })
            .unwrap_or_default();
        println!(
            "  CPU wake-up latency limit: {held}; idle loop polling (of wall time): {}",
            if poll.is_empty() {
                "not reported by this kernel".to_string()
            } else {
                poll.join(", ")
            }
        );
        let wk = &r["wakeups_per_s"];
        println!(
            "  wake-ups per second: control {:.0}, I/O runtime {:.0}, logger {:.0}, recorder {:.0}; simulated devices {:.0}; bare loop {:.0}",
            f(&wk["control"]),
            f(&wk["io"]),
            f(&wk["logger"]),
            f(&wk["recorder"]),
            f(&wk["sim"]),
            f(&wk["bare_loop"])
        );
        let pw = &r["cpu_us_per_wakeup"];
        println!(
            "  CPU per wake-up: control {:.1} µs, I/O runtime {:.1}, logger {:.1}; simulated devices {:.1}; bare loop {:.1} µs (a wake-up that does nothing); daemon CPU = {:.1} × the bare loop's",
            f(&pw["control"]),
            f(&pw["io"]),
            f(&pw["logger"]),
            f(&pw["sim"]),
            f(&pw["bare_loop"]),
            f(&r["daemon_cpu_over_bare_loop"])
        );
        let fr = &r["can_frames_per_cycle"];
        let bl = &r["bus_load_percent_1mbit"];
        println!(
            "  CAN frames per cycle: {:.2} host → drive, {:.2} drive → host; bus load at 1 Mbit/s {:.1} % ({:.1} % with worst-case stuffing)",
            f(&fr["host_tx"]),
            f(&fr["drive_rx"]),
            f(&bl["nominal"]),
            f(&bl["worst_case_stuffing"])
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{ClientCpus, can_frame_bits, client_cpu_set};

    #[test]
    fn clients_leave_the_daemons_cpu_only_when_asked_and_possible() {
        assert_eq!(client_cpu_set(ClientCpus::All, &[0, 1], &[1]), vec![0, 1]);
        assert_eq!(client_cpu_set(ClientCpus::Others, &[0, 1], &[1]), vec![0]);
        assert_eq!(
            client_cpu_set(ClientCpus::Others, &[0, 1, 2, 3], &[0, 2]),
            vec![1, 3]
        );
        // Nothing left (one CPU, or the daemon unpinned on all of them): all.
        assert_eq!(client_cpu_set(ClientCpus::Others, &[0], &[0]), vec![0]);
        assert_eq!(
            client_cpu_set(ClientCpus::Others, &[0, 1], &[0, 1]),
            vec![0, 1]
        );
    }

    #[test]
    fn frame_bits_match_the_can_2_0a_format() {
        // SOF 1 + ID 11 + RTR 1 + IDE 1 + r0 1 + DLC 4 + data + CRC 15 + delimiters/ACK/EOF 10 + IFS 3.
        assert_eq!(can_frame_bits(0).0, 47);
        assert_eq!(can_frame_bits(8).0, 111);
        // Worst-case stuffing: one stuff bit per 4 bits after the first of the 34 + 8n stuffable.
        assert_eq!(can_frame_bits(8).1, 111 + 24);
        assert_eq!(can_frame_bits(0).1, 47 + 8);
    }
}
