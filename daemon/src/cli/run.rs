//! `leg run`, `leg stop`, `leg status`: run an experiment on the bench, through the daemon or (with
//! `--sim` or a device option) in this process on the simulated bench, through the same session code.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Parser};
use leg_estimator::RigConfig;
use leg_recorder::output::check_new_recording;

use crate::devices::{BoardSetting, DeviceOptions, DriveSetting, SimMode};
use crate::experiment::ExperimentSpec;
use crate::live::LiveConfig;
use crate::safety::StopReason;
use crate::server::client::Client;
use crate::server::protocol::{DaemonState, Request, Response, SessionSummary};
use crate::server::{default_socket_path, timestamp};
use crate::session::inject::Injection;
use crate::session::{SessionControl, SessionOptions, run_session};

/// Device and session options shared by `leg run` (in-process) and `legd`.
#[derive(Debug, Clone, Args)]
pub struct DeviceArgs {
    /// Rig configuration; defaults to the embedded `configs/rig.toml`.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Simulate both devices (the embedded default bench).
    #[arg(long)]
    pub sim: bool,
    /// The drive: `sim`, `sim-virtual` or a CAN spec (`slcan:/dev/ttyACM0@115200`, `socketcan:can0`);
    /// overrides `devices.drive` of the rig.
    #[arg(long)]
    pub drive: Option<DriveSetting>,
    /// The sensor board: `sim` or a serial port; overrides `devices.board`.
    #[arg(long)]
    pub board: Option<BoardSetting>,
    /// Simulated plant timing: `lockstep` (one step per SYNC, reproducible) or `realtime`.
    #[arg(long)]
    pub sim_mode: Option<SimMode>,
    /// Seed of the simulated bench's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Simulated sensors without noise.
    #[arg(long)]
    pub no_noise: bool,
    /// Stall limit [ms] (default: `watchdogs.stall_limit_ms`, or `lockstep_stall_limit_ms` in
    /// lock-step simulation).
    #[arg(long)]
    pub stall_limit_ms: Option<u32>,
    /// Do not publish live state over iceoryx2.
    #[arg(long)]
    pub no_live: bool,
    /// iceoryx2 service prefix of the live state.
    #[arg(long)]
    pub live_prefix: Option<String>,
    /// Serve a live view to Foxglove (or Lichtblick) viewers on this WebSocket endpoint: `PORT`
    /// (on 127.0.0.1) or `HOST:PORT` (`0.0.0.0:8765`: every interface, with a warning). Off by
    /// default. Read-only and unauthenticated: see docs/foxglove.md.
    #[arg(long, value_name = "[HOST:]PORT", value_parser = crate::viewer::parse_endpoint)]
    pub foxglove: Option<std::net::SocketAddr>,
    /// SCHED_FIFO priority of the control thread (used when permitted).
    #[arg(long, default_value_t = 80)]
    pub rt_priority: i32,
    /// Online estimator of the pivot angle in the cycle: `ukf`, `ekf` or `off`.
    #[arg(long, default_value = "ukf")]
    pub estimator: String,
    /// Identified parameters for the estimator (`leg identify --json` report); default: the rig's
    /// nominal values, with a warning.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Pin the daemon's threads (control, I/O, logger, recorder, and the simulated bench when it
    /// runs in-process) to these CPUs, e.g. `--cpu 0` or `--cpu 2,3`; `auto` (the default): to the
    /// one CPU the process starts on; `all`: no pinning.
    #[arg(long, value_parser = parse_cpu_pin)]
    pub cpu: Option<CpuPin>,
    /// CPU wake-up latency limit held while a session runs, in µs, or `off` (used when
    /// permitted). Default 0: the session's CPUs poll instead of halting when idle, which makes every
    /// wake-up of the cycle's threads cheap, at the price of those CPUs spinning while the session
    /// runs. Held on the session's own CPUs when it is pinned (per-CPU resume-latency QoS), else on
    /// every CPU (`/dev/cpu_dma_latency`, as cyclictest does).
    #[arg(long, value_parser = parse_cpu_latency)]
    pub cpu_latency_us: Option<CpuLatency>,
    /// The simulated drive reports 0x606C in this unit instead of the rig's `[drive]` one (tests of
    /// the drive-profile checks).
    #[arg(long, hide = true)]
    pub sim_drive_velocity_unit: Option<SimVelocityUnit>,
    /// The simulated drive has no 0x60A9 (SI unit velocity), as many drives without the factor
    /// group (tests of the drive-profile checks).
    #[arg(long, hide = true)]
    pub sim_drive_no_si_unit: bool,
}

/// `--sim-drive-velocity-unit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SimVelocityUnit {
    /// Motor rpm.
    Rpm,
    /// Encoder increments per second.
    IncrementsPerS,
}

/// `--cpu`: which CPUs the daemon's threads may use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CpuPin {
    /// The one CPU the process runs on when it pins itself (the default).
    Auto,
    /// No pinning.
    All,
    /// These CPUs.
    List(Vec<usize>),
}

/// Parse `--cpu`: `auto`, `all`, or a comma-separated list of CPU numbers.
pub(crate) fn parse_cpu_pin(s: &str) -> Result<CpuPin, String> {
    match s {
        "auto" => Ok(CpuPin::Auto),
        "all" => Ok(CpuPin::All),
        _ => s
            .split(',')
            .map(|c| c.trim().parse::<usize>())
            .collect::<Result<Vec<_>, _>>()
            .map(CpuPin::List)
            .map_err(|_| {
                format!("expected CPU numbers (e.g. 0 or 2,3), `auto` or `all`, got {s:?}")
            }),
    }
}

/// `--cpu-latency-us`: a CPU wake-up latency limit to hold for a session, or none.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CpuLatency {
    /// No limit is asked for.
    Off,
    /// A limit of this many µs.
    Us(u32),
}

impl CpuLatency {
    /// The limit to hold [µs], if any.
    pub fn limit_us(self) -> Option<u32> {
        match self {
            Self::Off => None,
            Self::Us(us) => Some(us),
        }
    }
}

/// The limit held when `--cpu-latency-us` is not given.
pub const DEFAULT_CPU_LATENCY: CpuLatency = CpuLatency::Us(0);

pub(crate) fn parse_cpu_latency(s: &str) -> Result<CpuLatency, String> {
    match s {
        "off" | "none" => Ok(CpuLatency::Off),
        _ => s
            .parse::<u32>()
            .map(CpuLatency::Us)
            .map_err(|_| format!("expected a latency in µs (e.g. 0) or `off`, got {s:?}")),
    }
}

impl DeviceArgs {
    /// Apply `--cpu` to the calling thread. Call it before the runtime and the session threads are
    /// started: they inherit it, and `sched_setaffinity` changes only the calling thread. Without
    /// `--cpu` (`auto`) the process goes onto the CPU it is running on; if that cannot be done it
    /// stays unpinned with a warning, as for SCHED_FIFO. CPUs named explicitly that cannot be used
    /// are an error. Returns whether the process is pinned.
    pub fn pin_cpus(&self) -> Result<bool> {
        match self.cpu.as_ref().unwrap_or(&CpuPin::Auto) {
            CpuPin::All => Ok(false),
            CpuPin::Auto => {
                let pinned = crate::rt::sched::current_cpu()
                    .and_then(|c| crate::rt::sched::pin_to_cpus(&[c]).map(|()| c));
                if let Err(e) = &pinned {
                    tracing::warn!(
                        "--cpu auto: could not pin to the current CPU ({e}); running unpinned"
                    );
                }
                Ok(pinned.is_ok())
            }
            CpuPin::List(cpus) => crate::rt::sched::pin_to_cpus(cpus)
                .map(|()| true)
                .with_context(|| format!("pinning the daemon to CPU(s) {cpus:?} (--cpu)")),
        }
    }

    /// Whether any device option asks for an in-process session.
    pub fn in_process(&self) -> bool {
        self.sim || self.drive.is_some() || self.board.is_some()
    }

    /// The rig (with device overrides applied) and its text.
    pub fn rig(&self) -> Result<(RigConfig, Option<String>)> {
        let mut rig = RigConfig::load_or_default(self.rig.as_deref())?;
        let text = match &self.rig {
            Some(p) => Some(
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            ),
            None => None,
        };
        if self.sim {
            rig.devices.drive = DriveSetting::Sim;
            rig.devices.board = BoardSetting::Sim;
        }
        if let Some(d) = &self.drive {
            rig.devices.drive = d.clone();
        }
        if let Some(b) = &self.board {
            rig.devices.board = b.clone();
        }
        if let Some(m) = self.sim_mode {
            rig.devices.sim_mode = m;
        }
        Ok((rig, text))
    }

    /// Start the live endpoint of `--foxglove` (None without it), warning when it listens beyond
    /// this machine. Started before the threads are pinned, so its threads keep the CPUs the
    /// process started with.
    pub fn start_viewer(&self) -> Result<Option<Arc<crate::viewer::FoxgloveEndpoint>>> {
        let Some(addr) = self.foxglove else {
            return Ok(None);
        };
        let endpoint = crate::viewer::FoxgloveEndpoint::start(addr)?;
        let bound = endpoint.local_addr();
        if crate::viewer::address::reaches_beyond_machine(&bound) {
            tracing::warn!(
                "the Foxglove endpoint listens on {bound}, beyond this machine: anyone who reaches \
                 it sees the experiment (read-only, unauthenticated; docs/foxglove.md)"
            );
        }
        eprintln!("Foxglove live view on ws://{bound}");
        Ok(Some(Arc::new(endpoint)))
    }

    /// A session template (spec and output are filled in per run).
    pub fn template(&self, spec: ExperimentSpec, spec_text: String) -> Result<SessionOptions> {
        let (rig, rig_text) = self.rig()?;
        let mut devices = DeviceOptions::from_rig(&rig)?;
        devices.seed = self.seed;
        devices.noise = !self.no_noise;
        devices.sim_drive_velocity_unit = self.sim_drive_velocity_unit.map(|u| match u {
            SimVelocityUnit::Rpm => leg_estimator::config::VelocityUnit::Rpm,
            SimVelocityUnit::IncrementsPerS => leg_estimator::config::VelocityUnit::IncrementsPerS,
        });
        devices.sim_drive_si_unit = !self.sim_drive_no_si_unit;
        let live = (!self.no_live).then(|| match &self.live_prefix {
            Some(p) => LiveConfig::with_prefix(p.clone()),
            None => LiveConfig::default(),
        });
        Ok(SessionOptions {
            rig,
            rig_text,
            spec,
            spec_text,
            devices,
            output: PathBuf::new(),
            overwrite: false,
            live,
            viewer: None,
            injections: Vec::new(),
            stall_limit_ms: self.stall_limit_ms,
            rt_priority: self.rt_priority,
            cpu_latency_us: self
                .cpu_latency_us
                .unwrap_or(DEFAULT_CPU_LATENCY)
                .limit_us(),
            estimator: match self.estimator.as_str() {
                "off" | "none" => None,
                id => Some(crate::session::EstimatorOptions {
                    kind: leg_estimator::online::FilterKind::from_id(id).ok_or_else(|| {
                        anyhow!("--estimator must be ukf, ekf or off, got {id:?}")
                    })?,
                    sensors: leg_estimator::online::SensorSet::All,
                    params: self.params.clone(),
                }),
            },
        })
    }
}

/// Arguments of `leg run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Experiment file (TOML, see `configs/experiments/`).
    pub experiment: PathBuf,
    /// Output recording (default: `sessions/NAME-TIMESTAMP.mcap`). Through legd: a file name or a
    /// relative path below legd's `--output-dir` (absolute paths and `..` are refused).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Replace an existing output file; without it an existing one (the default timestamped name
    /// included) is refused before any device is opened.
    #[arg(long)]
    pub overwrite: bool,
    /// Identify the leg from the recording afterwards (using the experiment's segments).
    #[arg(long)]
    pub identify: bool,
    /// Print the final report as JSON instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// No progress bar: set from the global `-q` (see [`crate::logging::Verbosity`]).
    #[arg(skip)]
    pub quiet: bool,
    /// Inject a fault on the simulated bench: `KIND@SECONDS[:ARG]` with KIND board-close,
    /// board-garbage, heartbeat-stop, emcy (ARG: hex code), stall (ARG: ms), record-error (every
    /// later write of the recording fails). Repeatable.
    #[arg(long = "inject", hide = true)]
    pub inject: Vec<String>,
    /// Command socket of the daemon (without `--sim`).
    #[arg(long)]
    pub socket: Option<PathBuf>,
    /// Devices and session options (any of them runs the session in this process).
    #[command(flatten)]
    pub devices: DeviceArgs,
}

/// Arguments of `leg stop` and `leg status`.
#[derive(Debug, Args)]
pub struct ClientArgs {
    /// Command socket of the daemon.
    #[arg(long)]
    pub socket: Option<PathBuf>,
}

fn progress_bar(quiet: bool, duration_s: f64) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new((duration_s * 10.0).round() as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{bar:40}] {msg} ({elapsed} elapsed, {eta} left)",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    pb
}

/// Run `leg run`.
pub fn run(a: &RunArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.experiment)
        .with_context(|| format!("reading experiment {}", a.experiment.display()))?;
    let spec = ExperimentSpec::from_toml_str(&text, &a.experiment.display().to_string())?;
    let report = if a.devices.in_process() {
        run_in_process(a, spec, text)?
    } else {
        if !a.inject.is_empty() {
            bail!("--inject needs the in-process simulated bench (--sim)");
        }
        if a.devices.cpu.is_some() {
            bail!(
                "--cpu applies to a session in this process (--sim, --drive, --board) or to legd itself; start legd with --cpu"
            );
        }
        if a.devices.cpu_latency_us.is_some() {
            bail!(
                "--cpu-latency-us applies to a session in this process (--sim, --drive, --board) or to legd itself; start legd with --cpu-latency-us"
            );
        }
        run_via_daemon(a, &text)?
    };
    if a.json {
        println!(
            "{}",
            Response::Done(Box::new(report.clone()))
                .to_line()
                .trim_end()
        );
    } else {
        println!("{}", report.summary);
    }
    if let Some(e) = &report.recording_error {
        let tmp = report.recording_file();
        let ended = report
            .fault
            .as_ref()
            .map_or("experiment finished".to_string(), |f| {
                format!("experiment ended by a fault: {f}")
            });
        if report.recording_salvaged {
            bail!(
                "{ended}; the recording was cut short ({e}): {} holds what was flushed before the failure and the fault and stop events",
                report.output.display()
            );
        }
        bail!(
            "{ended}; the recording is incomplete ({e}): what was written is kept in {}, restore it with `{}`",
            tmp.display(),
            crate::session::recover_command(&report.output)
        );
    }
    if let Some(f) = &report.fault {
        bail!("experiment ended by a fault: {f} (recording finalized)");
    }
    if a.identify {
        identify(&report.output, &a.experiment)?;
    }
    Ok(())
}

fn identify(recording: &Path, experiment: &Path) -> Result<()> {
    #[derive(Parser)]
    struct W {
        #[command(flatten)]
        a: leg_analysis::identify::IdentifyArgs,
    }
    let spec = ExperimentSpec::load(experiment)?;
    let mut argv = vec!["identify".to_string(), recording.display().to_string()];
    if let Some([a, _]) = spec.segments.validation_s {
        argv.push("--split".into());
        argv.push(format!("{:.6}", (a / spec.duration_s).clamp(0.1, 0.9)));
    }
    let w = W::try_parse_from(argv).map_err(|e| anyhow!("identification arguments: {e}"))?;
    println!();
    println!("identification of {}:", recording.display());
    leg_analysis::identify::run(&w.a)
}

/// The I/O runtime: one worker, at SCHED_FIFO 20 below the control thread when permitted (it
/// delivers the cycle's data; behind ordinary processes it would starve it on a loaded machine).
/// One worker, not two: with two, tokio wakes the idle worker whenever the other starts a task, which
/// nearly doubled the runtime's wake-ups (5.8 k/s → 3.1 k/s measured with one) for nothing — no
/// task here blocks. (SDO time-outs once seen with one worker were client threads that had
/// inherited SCHED_FIFO from the session thread and starved the simulated drive; see
/// [`crate::rt::sched::set_normal_policy`].)
pub fn io_runtime(control_priority: i32) -> Result<tokio::runtime::Runtime> {
    let prio = (control_priority - 20).max(1);
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("leg-io")
        .on_thread_start(move || {
            let _ = crate::rt::sched::try_fifo(prio);
        })
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// iceoryx2 logs to stdout; keep it to errors unless `IOX2_LOG_LEVEL` says otherwise.
fn quiet_iceoryx2() {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

fn run_in_process(a: &RunArgs, spec: ExperimentSpec, text: String) -> Result<SessionSummary> {
    quiet_iceoryx2();
    let mut opts = a.devices.template(spec, text)?;
    opts.viewer = a.devices.start_viewer()?;
    opts.injections = a
        .inject
        .iter()
        .map(|s| s.parse::<Injection>().map_err(|e| anyhow!(e)))
        .collect::<Result<_>>()?;
    opts.output = a.output.clone().unwrap_or_else(|| {
        PathBuf::from("sessions").join(format!("{}-{}.mcap", opts.spec.name, timestamp()))
    });
    opts.overwrite = a.overwrite;
    // Before any device is opened or anything is started (the session checks it again).
    check_new_recording(&opts.output, opts.overwrite)?;
    if let Some(dir) = opts.output.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    a.devices.pin_cpus()?;
    let rt = io_runtime(a.devices.rt_priority)?;
    let ctl = SessionControl::default();
    {
        let stop = ctl.stop.clone();
        rt.spawn(async move {
            use tokio::signal::unix::{SignalKind, signal};
            let (Ok(mut term), Ok(mut int)) = (
                signal(SignalKind::terminate()),
                signal(SignalKind::interrupt()),
            ) else {
                return;
            };
            tokio::select! {
                _ = term.recv() => stop.request(StopReason::Terminate),
                _ = int.recv() => stop.request(StopReason::Interrupt),
            }
        });
    }
    eprintln!(
        "{}: {} s on {}; recording to {}",
        opts.spec.name,
        opts.spec.duration_s,
        opts.devices.describe(),
        opts.output.display()
    );
    let pb = progress_bar(a.quiet, opts.spec.duration_s);
    let handle = rt.handle().clone();
    let thread_ctl = ctl.clone();
    let session = std::thread::Builder::new()
        .name("leg-session".into())
        .spawn(move || run_session(&opts, &handle, &thread_ctl))
        .context("starting the session thread")?;
    while !session.is_finished() {
        use std::sync::atomic::Ordering::Relaxed;
        let t = ctl.counters.t_us.load(Relaxed) as f64 * 1e-6;
        let checked = ctl.counters.preflight_permille.load(Relaxed);
        pb.set_position((t * 10.0) as u64);
        if checked < 1000 {
            pb.set_message(format!("pre-flight {:.0} %", checked as f64 * 0.1));
        } else {
            pb.set_message(format!("t = {t:.1} s"));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    pb.finish_and_clear();
    let report = session
        .join()
        .map_err(|_| anyhow!("the session thread panicked"))??;
    Ok(SessionSummary::from(&report))
}

fn socket_path(socket: &Option<PathBuf>) -> PathBuf {
    socket.clone().unwrap_or_else(default_socket_path)
}

fn run_via_daemon(a: &RunArgs, text: &str) -> Result<SessionSummary> {
    let mut c = Client::connect(&socket_path(&a.socket))?;
    c.send(&Request::Run {
        experiment: text.to_string(),
        file: a.experiment.display().to_string(),
        // As given: legd places it below its output directory, or refuses it (absolute paths,
        // `..`, existing files; see docs/daemon.md).
        output: a.output.clone(),
        overwrite: a.overwrite,
    })?;
    let mut pb = None;
    loop {
        match c.receive()? {
            Response::Accepted { output, duration_s } => {
                eprintln!(
                    "legd accepted the experiment; recording to {}",
                    output.display()
                );
                pb = Some(progress_bar(a.quiet, duration_s));
            }
            Response::Progress { t_s } => {
                if let Some(pb) = &pb {
                    pb.set_position((t_s * 10.0) as u64);
                    pb.set_message(format!("t = {t_s:.1} s"));
                }
            }
            Response::Done(report) => {
                if let Some(pb) = &pb {
                    pb.finish_and_clear();
                }
                return Ok(*report);
            }
            Response::Error { message } => bail!("legd: {message}"),
            Response::Stopping | Response::Status(_) => {}
        }
    }
}

/// Run `leg stop`.
pub fn stop(a: &ClientArgs) -> Result<()> {
    match Client::one_shot(&socket_path(&a.socket), &Request::Stop)? {
        Response::Stopping => {
            println!(
                "stopping the running experiment (torque zero, quick stop, recording finalized)"
            );
            Ok(())
        }
        Response::Error { message } => bail!("legd: {message}"),
        other => bail!("legd: unexpected answer {other:?}"),
    }
}

/// Run `leg status`.
pub fn status(a: &ClientArgs) -> Result<()> {
    match Client::one_shot(&socket_path(&a.socket), &Request::Status)? {
        Response::Status(DaemonState::Idle) => println!("legd: idle"),
        Response::Status(DaemonState::Running {
            experiment,
            output,
            duration_s,
            t_s,
        }) => println!(
            "legd: running {experiment:?} (t = {t_s:.1} of {duration_s:.1} s), recording to {}",
            output.display()
        ),
        Response::Error { message } => bail!("legd: {message}"),
        other => bail!("legd: unexpected answer {other:?}"),
    }
    Ok(())
}

/// Run `legd` with these arguments (blocks until SIGINT/SIGTERM).
pub fn daemon(
    devices: &DeviceArgs,
    socket: Option<PathBuf>,
    output_dir: PathBuf,
    limits: crate::server::ClientLimits,
) -> Result<()> {
    quiet_iceoryx2();
    let placeholder = ExperimentSpec::from_toml_str(
        include_str!("../../../configs/experiments/multisine-torque.toml"),
        "<embedded experiment>",
    )?;
    let mut template = devices.template(placeholder, String::new())?;
    template.viewer = devices.start_viewer()?;
    devices.pin_cpus()?;
    let rt = io_runtime(devices.rt_priority)?;
    let path = socket.unwrap_or_else(default_socket_path);
    std::fs::create_dir_all(&output_dir)
        .with_context(|| format!("creating {}", output_dir.display()))?;
    rt.block_on(async move {
        let listener = crate::server::bind(&path).await?;
        let mut daemon = crate::server::Daemon::new(template.clone(), output_dir);
        daemon.limits = limits;
        let daemon = Arc::new(daemon);
        eprintln!(
            "legd: listening on {} ({}); live state {}; Foxglove {}",
            path.display(),
            template.devices.describe(),
            template
                .live
                .as_ref()
                .map_or("off".to_string(), |l| format!(
                    "on iceoryx2 prefix {:?}",
                    l.prefix
                )),
            template
                .viewer
                .as_ref()
                .map_or("off".to_string(), |v| format!("on ws://{}", v.local_addr()))
        );
        crate::server::run_daemon(listener, &path, daemon).await?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::{CpuLatency, CpuPin, parse_cpu_latency, parse_cpu_pin};

    #[test]
    fn a_cpu_choice_is_auto_all_or_a_list() {
        assert_eq!(parse_cpu_pin("auto"), Ok(CpuPin::Auto));
        assert_eq!(parse_cpu_pin("all"), Ok(CpuPin::All));
        assert_eq!(parse_cpu_pin("0"), Ok(CpuPin::List(vec![0])));
        assert_eq!(parse_cpu_pin("2,3"), Ok(CpuPin::List(vec![2, 3])));
        for bad in ["", "x", "1,", "-1", "0;1"] {
            let e = parse_cpu_pin(bad).unwrap_err();
            assert!(e.contains(&format!("{bad:?}")), "{e}");
        }
    }

    #[test]
    fn a_cpu_latency_is_microseconds_or_off() {
        assert_eq!(parse_cpu_latency("0"), Ok(CpuLatency::Us(0)));
        assert_eq!(parse_cpu_latency("25"), Ok(CpuLatency::Us(25)));
        assert_eq!(parse_cpu_latency("off"), Ok(CpuLatency::Off));
        assert_eq!(parse_cpu_latency("none"), Ok(CpuLatency::Off));
        assert_eq!(CpuLatency::Off.limit_us(), None);
        assert_eq!(CpuLatency::Us(7).limit_us(), Some(7));
        for bad in ["", "-1", "1.5", "fast"] {
            let e = parse_cpu_latency(bad).unwrap_err();
            assert!(e.contains(&format!("{bad:?}")), "{e}");
        }
    }
}
