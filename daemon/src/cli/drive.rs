//! `leg drive check`: commissioning of a CiA 402 drive over CAN.
//!
//! Reads the identity (0x1018) and rated torque (0x6076), writes max torque (0x6072) and cyclic
//! synchronous torque mode (0x6060 = 10), maps the PDOs by SDO the CiA 301 way, enables operation,
//! runs N SYNC cycles with a small constant torque while printing the feedback, then disables the
//! drive. Any fault (EMCY, heartbeat loss, refused transition, SDO abort, timeout, lost feedback)
//! commands quick stop and disable voltage and ends with a non-zero exit naming the cause.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, Subcommand};
use leg_drivers::can::{self, CanSpec};
use leg_drivers::canopen::NodeId;
use leg_drivers::canopen::master::{Master, MasterEvent};
use leg_drivers::canopen::nmt::NmtCommand;
use leg_drivers::cia402::drive::{Drive, DriveConfig};
use leg_drivers::cia402::{Command, State};
use leg_estimator::RigConfig;
use tokio::sync::broadcast;

/// Arguments of `leg drive`.
#[derive(Debug, Args)]
pub struct DriveArgs {
    /// What to do with the drive.
    #[command(subcommand)]
    pub command: DriveCommand,
}

/// `leg drive` subcommands.
#[derive(Debug, Subcommand)]
pub enum DriveCommand {
    /// Commission a drive: identity, PDO mapping, enable, N SYNC cycles with a small torque, disable.
    Check(CheckArgs),
}

/// Arguments of `leg drive check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// CAN link: `socketcan:can0`, `slcan:/dev/ttyACM0[@baud]` or `virtual:NAME`.
    #[arg(long)]
    pub can: String,
    /// CANopen node id of the drive (1…127).
    #[arg(long, default_value_t = 1)]
    pub node: u8,
    /// Number of SYNC cycles with torque.
    #[arg(long, default_value_t = 100)]
    pub cycles: u32,
    /// SYNC period in milliseconds.
    #[arg(long, default_value_t = 10)]
    pub period_ms: u64,
    /// Constant target torque in per mille of the rated torque (0x6071 units).
    #[arg(long, default_value_t = 20, allow_negative_numbers = true)]
    pub torque_permille: i16,
    /// Rig configuration (gear ratio, torque limit); defaults to the embedded rig.
    #[arg(long)]
    pub rig: Option<std::path::PathBuf>,
    /// Heartbeat period the drive is told to produce (0x1017), ms; loss is declared after 4 periods.
    #[arg(long, default_value_t = 50)]
    pub heartbeat_ms: u16,
}

/// Run `leg drive`.
pub fn run(args: &DriveArgs) -> Result<()> {
    match &args.command {
        DriveCommand::Check(a) => {
            let rt = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(2)
                .enable_all()
                .build()
                .context("starting the async runtime")?;
            rt.block_on(check(a))
        }
    }
}

fn event_fault(ev: &MasterEvent, node: NodeId) -> Option<String> {
    match ev {
        MasterEvent::Emergency { node: n, emcy, .. } if *n == node && !emcy.is_reset() => {
            Some(format!("drive {node} sent {emcy}"))
        }
        MasterEvent::HeartbeatLost(l) if l.node == node => Some(format!(
            "heartbeat of drive {node} lost: nothing for {:.0} ms",
            l.silent_for.as_secs_f64() * 1e3
        )),
        MasterEvent::LinkDown(why) => Some(format!("CAN link down: {why}")),
        _ => None,
    }
}

fn pending_fault(events: &mut broadcast::Receiver<MasterEvent>, node: NodeId) -> Option<String> {
    loop {
        match events.try_recv() {
            Ok(ev) => {
                if let Some(f) = event_fault(&ev, node) {
                    return Some(f);
                }
            }
            Err(broadcast::error::TryRecvError::Lagged(_)) => continue,
            Err(_) => return None,
        }
    }
}

async fn check(a: &CheckArgs) -> Result<()> {
    let spec: CanSpec = a.can.parse()?;
    let node = NodeId::new(a.node).map_err(|e| anyhow!("--node: {e}"))?;
    if a.period_ms == 0 {
        bail!("--period-ms must be at least 1");
    }
    let rig = RigConfig::load_or_default(a.rig.as_deref())?;
    let transport = can::open(&spec)
        .await
        .with_context(|| format!("opening {spec}"))?;
    let master = Master::try_new(transport, Duration::from_millis(500))
        .with_context(|| format!("starting the CANopen master on {spec}"))?;
    let mut events = master.subscribe();
    let mut cfg = DriveConfig::new(node);
    cfg.gear_ratio = rig.motor.gear_ratio;
    cfg.max_knee_torque_nm = rig.limits.knee_torque_nm;
    cfg.heartbeat_period_ms = a.heartbeat_ms.max(1);
    cfg.heartbeat_timeout = Duration::from_millis(4 * u64::from(cfg.heartbeat_period_ms));
    let mut drive = Drive::new(master.clone(), cfg);
    println!("drive check on {spec}, node {node}");

    let outcome = commission(a, &rig, &mut drive, &mut events).await;
    match outcome {
        Ok(()) => Ok(()),
        Err(cause) => {
            eprintln!("fault: {cause:#}");
            eprintln!("commanding quick stop and disable voltage");
            let end = drive.safe_stop().await;
            let _ = master
                .nmt(NmtCommand::EnterPreOperational, Some(node))
                .await;
            let end = end.map_or_else(
                || "unknown (statusword unreadable)".to_string(),
                |s| format!("\"{s}\""),
            );
            eprintln!("drive state after stop: {end}");
            Err(cause.context(format!("drive check failed; drive left in {end}")))
        }
    }
}

async fn commission(
    a: &CheckArgs,
    rig: &RigConfig,
    drive: &mut Drive,
    events: &mut broadcast::Receiver<MasterEvent>,
) -> Result<()> {
    let node = drive.config().node;
    let master = drive.master().clone();
    let id = drive.identity().await?;
    println!(
        "identity 0x1018: vendor {:#010x}, product {:#010x}, revision {:#010x}, serial {:#010x}",
        id.vendor_id, id.product_code, id.revision, id.serial
    );
    // The units the rig expects, against what the drive says of its own (0x60A9), before enabling.
    let profile = &rig.drive;
    println!(
        "drive profile (rig [drive]): velocity 0x606C in {}, position 0x6064 in optical increments, torque 0x6071/0x6077 in ‰ of 0x6076",
        profile.describe_velocity()
    );
    match crate::devices::drive_units::check_drive_units(&master, node, rig).await {
        Ok(found) => println!("drive units: {found}; agree with the rig"),
        Err(e) => bail!("{e}; the drive was not enabled"),
    }
    let rep = drive.start_up().await?;
    let scale = drive.scale();
    println!(
        "rated torque 0x6076 = {} mN·m ({:.3} N·m at the knee), max torque 0x6072 = {} ‰, mode 0x6060 = 10 (CST)",
        rep.rated_torque_mnm,
        scale.rated_knee_nm(),
        rep.max_torque_permille
    );
    let p = drive.pdos();
    println!(
        "PDOs mapped: RPDO1 {:#05x} (0x6040, 0x6071), TPDO1 {:#05x} (0x6041, 0x6064), TPDO2 {:#05x} (0x606C, 0x6077, 0x6078)",
        p.rpdo1.cob_id, p.tpdo1.cob_id, p.tpdo2.cob_id
    );
    if let Some(f) = pending_fault(events, node) {
        bail!(f);
    }
    drive.enable_operation().await?;
    println!("state: Operation enabled");

    let mut cyc = drive.cyclic();
    let permille = a
        .torque_permille
        .clamp(-(cyc.max_permille() as i16), cyc.max_permille() as i16);
    if permille != a.torque_permille {
        println!("torque clamped to the max torque: {permille} ‰");
    }
    let period = Duration::from_millis(a.period_ms);
    let feedback_timeout = (3 * period).max(Duration::from_millis(200));
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let print_every = (a.cycles / 20).max(1);
    let mut missing = 0u32;
    let mut first = None;
    let mut last = None;
    let mut velocity_sum = 0.0;
    let mut velocity_n = 0u32;
    for k in 0..a.cycles {
        tick.tick().await;
        if let Some(f) = pending_fault(events, node) {
            bail!("cycle {k}: {f}");
        }
        let t = Instant::now();
        cyc.send_rpdo(Command::EnableOperation.controlword(), permille)?;
        master.try_send(leg_drivers::canopen::sync::SyncProducer::frame())?;
        let Some(fb) = cyc.wait_feedback(t, feedback_timeout).await else {
            missing += 1;
            if missing >= 3 {
                bail!("cycle {k}: no TPDO1 feedback for {missing} consecutive SYNCs");
            }
            continue;
        };
        missing = 0;
        if fb.state != State::OperationEnabled {
            if let Some(f) = pending_fault(events, node) {
                bail!("cycle {k}: {f}");
            }
            bail!(
                "cycle {k}: drive left \"Operation enabled\", now \"{}\" (statusword {:#06x})",
                fb.state,
                fb.statusword
            );
        }
        if first.is_some() {
            velocity_sum += f64::from(fb.velocity);
            velocity_n += 1;
        }
        first.get_or_insert((fb, k));
        last = Some((fb, k));
        if k % print_every == 0 || k + 1 == a.cycles {
            println!(
                "cycle {k:>6}: statusword {:#06x}, position {:>9} counts, velocity {:>6}, torque {:>5} ‰ ({:+.3} N·m), current {}",
                fb.statusword,
                fb.position_counts,
                fb.velocity,
                fb.torque_permille,
                fb.torque_nm,
                fb.current
            );
        }
    }
    if let Some(f) = pending_fault(events, node) {
        bail!("after the cycles: {f}");
    }

    // Disable cleanly: zero torque, then disable operation, disable voltage, pre-operational.
    cyc.send_rpdo(Command::EnableOperation.controlword(), 0)?;
    master.try_send(leg_drivers::canopen::sync::SyncProducer::frame())?;
    tokio::time::sleep(period).await;
    drive.command(Command::DisableOperation).await?;
    drive.command(Command::DisableVoltage).await?;
    master
        .nmt(NmtCommand::EnterPreOperational, Some(node))
        .await?;
    master.unmonitor_heartbeat(node);
    if let (Some((f, k0)), Some((l, k1))) = (first, last) {
        velocity_verdict(rig, &f, k0, &l, k1, velocity_sum, velocity_n, a.period_ms)?;
        println!(
            "done: {} cycles, position {} → {} counts; drive disabled (\"Switch on disabled\")",
            a.cycles, f.position_counts, l.position_counts
        );
    } else {
        println!("done: {} cycles; drive disabled", a.cycles);
    }
    Ok(())
}

/// The drive's mean velocity (0x606C in the rig's unit) against the change of its position (0x6064)
/// between two feedback sets `k0` and `k1` SYNC periods into the run; an error on a disagreement
/// beyond the rig's `[drive]` tolerance.
#[allow(clippy::too_many_arguments)]
fn velocity_verdict(
    rig: &RigConfig,
    first: &leg_drivers::cia402::drive::Feedback,
    k0: u32,
    last: &leg_drivers::cia402::drive::Feedback,
    k1: u32,
    velocity_sum: f64,
    velocity_n: u32,
    period_ms: u64,
) -> Result<()> {
    let cal = leg_estimator::sensors::calibration::Calibration::from_config(rig);
    let per_unit = rig
        .drive
        .knee_rad_s_per_unit(rig.motor.gear_ratio, cal.optical_counts_per_rad);
    let span_s = f64::from(k1.saturating_sub(k0)) * period_ms as f64 * 1e-3;
    if velocity_n == 0 || span_s <= 0.0 {
        println!("velocity check: too few feedback sets");
        return Ok(());
    }
    let reported = velocity_sum / f64::from(velocity_n) * per_unit;
    let derived = (f64::from(last.position_counts) - f64::from(first.position_counts))
        / cal.optical_counts_per_rad
        / span_s;
    let allowed = (rig.drive.velocity_check_tolerance * reported.abs().max(derived.abs()))
        .max(rig.drive.velocity_check_floor_rad_s);
    let line = format!(
        "velocity check: 0x606C mean {reported:+.3} rad/s at the knee ({}), change of 0x6064 {derived:+.3} rad/s",
        rig.drive.describe_velocity()
    );
    if (reported - derived).abs() > allowed {
        bail!(
            "{line}: they disagree by more than {allowed:.3} rad/s; check [drive] velocity_unit against the drive"
        );
    }
    println!("{line}: agree within {allowed:.3} rad/s");
    Ok(())
}
